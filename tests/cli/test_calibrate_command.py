"""End to end from files: session CSV + poses CSV -> olearm calibrate -> JSON -> track."""

from __future__ import annotations

import runpy
import warnings
from pathlib import Path

import numpy as np
import pytest

from olearm.calibration.session import read_poses, write_poses
from olearm.calibration.subject import SubjectCalibration, load_calibration_report
from olearm.cli.calibrate import main
from olearm.estimation.tracking import track
from olearm.recording.files import write_recording
from olearm.simulation.calibration_session import simulate_session
from olearm.simulation.synth import sample_subject, simulate_trajectory
from olearm.simulation.trajectory import paper_protocol

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "calibrate_subject.py"


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SubjectCalibration]:
    d = tmp_path_factory.mktemp("calib")
    true, _ = sample_subject(np.random.default_rng(77))
    rec, holds, _ = simulate_session(true, seed=78)
    write_recording(rec, d / "session.csv")
    write_poses(holds, d / "poses.csv")
    return d, true


def _args(d: Path, poses: str = "poses.csv", out: str = "subject.json") -> list[str]:
    return [str(d / "session.csv"), "--poses", str(d / poses), "-o", str(d / out)]


@pytest.mark.slow
def test_calibrate_then_track_matches_the_true_calibration(
    files: tuple[Path, SubjectCalibration], capsys: pytest.CaptureFixture[str]
) -> None:
    d, true = files
    up, fore = true.lengths.upper_arm, true.lengths.forearm
    status = main([*_args(d), "--upper-arm-m", str(up), "--forearm-m", str(fore)])
    assert true.lengths.carrying_angle == 0.0  # the simulated subject has none
    out = capsys.readouterr().out
    assert status == 0, out
    assert "quality: ok" in out and "wrote" in out
    cal = SubjectCalibration.load(d / "subject.json")
    assert cal.lengths.upper_arm == up and cal.provenance["segment_lengths"] == "measured"
    assert len(cal.provenance["session_sha256"]) == 64
    assert load_calibration_report(d / "subject.json")["ok"] is True  # type: ignore[index]
    carried = [*_args(d, out="carried.json"), "--carrying-angle-deg", "9"]
    carried += ["--goniometer-sd-deg", "2.5"]
    assert main(carried) in (0, 1)  # the subject has no carrying angle: the fit may warn
    back = SubjectCalibration.load(d / "carried.json")
    assert np.rad2deg(back.lengths.carrying_angle) == pytest.approx(9.0)
    assert back.provenance["goniometer_sd_deg"] == "2.5"
    assert main([*_args(d, out="fitted.json"), "--fit-carrying-angle"]) == 0
    fitted = SubjectCalibration.load(d / "fitted.json")
    assert abs(np.rad2deg(fitted.lengths.carrying_angle)) < 1.5  # the truth is 0
    assert "fitted from the session" in fitted.provenance["carrying_angle"]

    trial = simulate_trajectory(paper_protocol(1, 0), calibration=true, seed=5)
    rmse = {}
    for name, c in (("fitted", cal), ("true", true)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # OLE beyond the calibrated range
            est = track(trial.recording, calibration=c)
        n = min(est.t.size, trial.truth.traj.t.size)
        err = np.rad2deg(est.q[:n] - trial.truth.traj.q[:n])
        rmse[name] = float(np.sqrt(np.mean(err**2, axis=0)).mean())
    assert rmse["fitted"] <= rmse["true"] + 0.5, rmse


def test_failed_quality_check_writes_and_exits_1(
    files: tuple[Path, SubjectCalibration], capsys: pytest.CaptureFixture[str]
) -> None:
    d, _ = files
    holds = read_poses(d / "poses.csv")
    k = next(i for i, h in enumerate(holds) if h.pose == "palm_up")
    holds[k] = type(holds[k])(holds[k].t_start, holds[k].t_end, "wrist_flexion_0")
    write_poses(holds, d / "bad_poses.csv")
    status = main([*_args(d, "bad_poses.csv", "bad.json"), "--height-m", "1.7"])
    out = capsys.readouterr().out
    assert status == 1 and "quality: NOT ok" in out and f"hold {k + 1}" in out
    assert (d / "bad.json").exists()


@pytest.mark.parametrize(
    ("poses_text", "extra", "words"),
    [
        (None, ["--upper-arm-m", "0.3"], ["both upper_arm_m and forearm_m"]),
        ("t_start,t_end,pose\n0,2,arm_hanging\n3,5,palm_upp\n", [], ["line 3", "palm_upp"]),
        ("t_start,t_end,pose\n0,2,arm_hanging\n", [], ["required pose", "palm_up"]),
        (None, ["--height-m", "175"], ["height_m"]),
        (None, ["--goniometer-sd-deg", "0"], ["goniometer_sd_deg must be a finite number > 0"]),
    ],
)
def test_errors_go_to_stderr_with_status_2(
    files: tuple[Path, SubjectCalibration],
    capsys: pytest.CaptureFixture[str],
    poses_text: str | None,
    extra: list[str],
    words: list[str],
) -> None:
    d, _ = files
    name = "poses.csv"
    if poses_text is not None:
        name = "err_poses.csv"
        (d / name).write_text(poses_text)
    status = main([*_args(d, name, "err.json"), *extra])
    err = capsys.readouterr().err
    assert status == 2
    assert err.startswith("olearm calibrate: error:")
    for w in words:
        assert w in err
    assert not (d / "err.json").exists()


def test_usage_errors_and_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["session.csv"]) == 2  # --poses and -o missing
    assert "--poses" in capsys.readouterr().err
    assert main(["--help"]) == 0
    assert "olearm calibrate" in capsys.readouterr().out


@pytest.mark.slow
def test_example_script_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ns = runpy.run_path(str(EXAMPLE), run_name="example")
    assert ns["run"](tmp_path) == 0
    out = capsys.readouterr().out
    assert "quality: ok" in out and "fitted" in out
    assert {"session.csv", "session.json", "poses.csv", "trial.csv", "subject.json"} <= {
        p.name for p in tmp_path.iterdir()
    }
