"""The calibration benchmark: its scoring against the truth and its JSON/CLI contract."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from olearm.bench import calibration as calibration_bench
from olearm.calibration.plans import DEFAULT_SESSION, POSES, SESSIONS, THOROUGH_SESSION
from olearm.cli.app import main
from olearm.errors import OlearmError
from olearm.simulation.synth import sample_subject


def test_session_plans_use_library_poses() -> None:
    assert set(SESSIONS) == {"default", "thorough"}
    for poses, hold_s, move_s in SESSIONS.values():
        assert set(poses) <= set(POSES) and hold_s > 0 and move_s > 0
    assert len(THOROUGH_SESSION) == 199 and len(DEFAULT_SESSION) == 80


def test_scoring_of_a_perfect_fit_is_zero() -> None:
    true, _ = sample_subject(np.random.default_rng(3))
    for f in true.accel:
        R = calibration_bench.effective_mounting(true, f)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
    for j in true.ole:
        assert np.abs(calibration_bench.held_out_ole_error_deg(true, true, j)).max() < 1e-6
        inner = calibration_bench.held_out_ole_error_deg(true, true, j, between=True)
        assert 0 < inner.size < 400 and np.abs(inner).max() < 1e-6


def test_effective_mounting_folds_in_the_rotation_of_the_cross_axis_matrix() -> None:
    true, _ = sample_subject(np.random.default_rng(4))
    a = true.accel["forearm_sensor"]
    R_eff = calibration_bench.effective_mounting(true, "forearm_sensor")
    G = a.errors.gain @ a.R_model_sensor.T  # = P R_effᵀ with P symmetric positive definite
    P = G @ R_eff
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(P) > 0)
    gap = Rotation.from_matrix(R_eff.T @ a.R_model_sensor).magnitude()
    assert np.rad2deg(gap) < 2.0  # the misalignment is small


@pytest.mark.slow
def test_run_scores_one_subject_against_its_truth(tmp_path: Path) -> None:
    res = calibration_bench.run(subject_ids=[1], workers=1)["calibration"]
    out = tmp_path / "one.json"  # the CLI picks the same subject by its id
    assert main(["bench", "--calibration", "--subjects", "1", "--first-subject", "1", "--json",
                 "-o", str(out)]) == 0  # fmt: skip
    assert json.loads(out.read_text())["calibration"]["accel"] == res["accel"]
    assert res["session"] == "default" and res["holds"] == 80 and res["subjects"] == 1
    assert 300 < res["session_duration_s"] < 315
    for o in res["ole"].values():
        assert 0 < o["held_out_rms_deg_pooled"] < 1.5
        assert 0 < o["between_gestures_rms_deg_worst_subject"] < 1.5
        # with one subject the count is that subject's own verdict on its own score
        within = o["between_gestures_rms_deg_worst_subject"] <= 1.0
        assert o["between_gestures_subjects_within_1deg"] == int(within)
    for a in res["accel"].values():
        assert 0 < a["mounting_error_deg_max"] < 3.0 and a["bias_error_mg_max"] < 10
        assert len(a["mounting_error_rms_per_sensor_axis_deg"]) == 3
        assert all(s > 0 for s in a["mounting_predicted_sd_rms_per_sensor_axis_deg"])
    with pytest.raises(OlearmError, match="unknown session plan"):
        calibration_bench.run(1, "quick")
    with pytest.raises(OlearmError, match="at least one subject"):
        calibration_bench.run(subject_ids=[])
    with pytest.raises(OlearmError, match="subject ids must be >= 0"):
        calibration_bench.run(subject_ids=[-1])
    assert main(["bench", "--calibration", "--subjects", "1", "--first-subject", "-2"]) == 2


@pytest.mark.slow
def test_cli_bench_calibration(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cal.json"
    assert main(["bench", "--calibration", "--subjects", "2", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "session 'default': 80 holds" in text and "hand_sensor" in text
    d = json.loads(out.read_text())["calibration"]
    assert d["subjects"] == 2 and set(d["accel"]) == {
        "upper_arm_sensor",
        "forearm_sensor",
        "hand_sensor",
    }
    assert main(["bench", "--calibration", "--session", "nope"]) == 2
