"""Tests of olearm.stats.study: loaders, the report and the ``olearm stats`` command."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from olearm.arm.spec import JOINT_NAMES
from olearm.cli.stats import main
from olearm.errors import FormatError, OlearmError, ShapeError, UnknownNameError
from olearm.stats.core import reliability, repeatability
from olearm.stats.study import format_report, report
from olearm.stats.study_io import UE_ADL_COLUMNS, load_estimates, load_study, load_ue_adl
from olearm.stats.study_model import Study

DATA = Path(__file__).parents[1] / "data" / "ue_adl_small"
UPSTREAM_HEADER = [
    "Finger Velocity",
    "Scap_X",
    "Scap_Y",
    "Scap_Z",
    *UE_ADL_COLUMNS,
]


def _write_csv(path: Path, header: list[str], rows: np.ndarray | list[list[str]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        for row in rows:
            w.writerow([v if isinstance(v, str) else repr(float(v)) for v in row])


def _raw(subject: str, rep: int) -> np.ndarray:
    return np.loadtxt(DATA / subject / f"{subject}DR{rep}angles.csv", delimiter=",", skiprows=1)


# ---------------------------------------------------------------- UE_ADL loader


def test_load_ue_adl_small_copy() -> None:
    study = load_ue_adl(DATA, "D", sample_rate_hz=20)
    assert study.subjects == ("ADL001", "ADL002", "ADL003")
    assert study.n_trials == (5, 5, 5)
    assert study.trial_names[0] == ("DR1", "DR2", "DR3", "DR4", "DR5")
    assert study.joint_names == JOINT_NAMES
    assert (study.layout, study.task, study.sample_rate_hz) == ("ue_adl", "D", 20)
    np.testing.assert_allclose(study.trials[1][2], np.deg2rad(_raw("ADL002", 3)), rtol=1e-15)
    assert not study.trials[0][0].flags.writeable


def test_load_ue_adl_upstream_columns_and_order(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    values = {}
    for rep in (1, 2, 10):
        full = rng.normal(0, 30, size=(40, len(UPSTREAM_HEADER)))
        values[rep] = full[:, 4:]
        _write_csv(tmp_path / "ADL007" / f"ADL007FR{rep}angles.csv", UPSTREAM_HEADER, full)
    _write_csv(tmp_path / "ADL007" / "ADL007DR1angles.csv", UPSTREAM_HEADER, np.ones((5, 11)))
    (tmp_path / "ADL007" / "ADL007FR1.csv").write_text("raw marker file, ignored\n")
    study = load_ue_adl(tmp_path, "f")
    assert study.trial_names == (("FR1", "FR2", "FR10"),)
    assert study.sample_rate_hz == 100.0
    for j, rep in enumerate((1, 2, 10)):
        np.testing.assert_allclose(study.trials[0][j], np.deg2rad(values[rep]), rtol=1e-15)


def test_load_study_detects_ue_adl() -> None:
    study = load_study(DATA)
    assert study.layout == "ue_adl" and study.sample_rate_hz == 100.0
    assert load_study(DATA, sample_rate_hz=20).sample_rate_hz == 20


def test_load_ue_adl_errors(tmp_path: Path) -> None:
    with pytest.raises(UnknownNameError, match="unknown task 'X'"):
        load_ue_adl(DATA, "X")
    with pytest.raises(OlearmError, match="no trials of task C"):
        load_ue_adl(DATA, "C")
    with pytest.raises(OlearmError, match="no ADLnnn subject folders"):
        load_ue_adl(tmp_path)
    with pytest.raises(OlearmError, match="not a directory"):
        load_ue_adl(tmp_path / "missing")
    bad = tmp_path / "ADL001" / "ADL001DR1angles.csv"
    _write_csv(bad, UPSTREAM_HEADER[:-1], np.ones((3, 10)))
    with pytest.raises(FormatError, match="missing column"):
        load_ue_adl(tmp_path)
    rows = [["1.0"] * 11, ["1.0"] * 10 + [""], ["1.0"] * 11]
    _write_csv(bad, UPSTREAM_HEADER, rows)
    with pytest.raises(FormatError, match="line 3 field 'wrist radial-ulnar deviation'"):
        load_ue_adl(tmp_path)
    _write_csv(bad, UPSTREAM_HEADER, [["1.0"] * 11, ["1.0"] * 9])
    with pytest.raises(FormatError, match="line 3: 9 fields"):
        load_ue_adl(tmp_path)
    _write_csv(bad, UPSTREAM_HEADER, [["nan"] * 11, ["1.0"] * 11])
    with pytest.raises(FormatError, match="missing value 'nan'"):
        load_ue_adl(tmp_path)


# ---------------------------------------------------------------- estimates loader


def _ramp_study(root: Path, offsets_deg: np.ndarray, lengths: np.ndarray, rate: float = 50.0):
    header = ["t", *(f"{j}_deg" for j in JOINT_NAMES)]
    amplitude = np.linspace(10.0, 70.0, len(JOINT_NAMES))
    for s in range(offsets_deg.shape[0]):
        for j in range(offsets_deg.shape[1]):
            n = int(lengths[s, j])
            u = np.linspace(0.0, 1.0, n)
            angles = u[:, None] * amplitude + offsets_deg[s, j]
            t = 3.0 + np.arange(n) / rate
            _write_csv(root / f"S{s}" / f"trial{j + 1}.csv", header, np.column_stack([t, angles]))
    return amplitude


def test_load_estimates_deg_columns_and_time(tmp_path: Path) -> None:
    offsets = np.zeros((2, 2, len(JOINT_NAMES)))
    amplitude = _ramp_study(tmp_path, offsets, np.array([[30, 41], [25, 60]]))
    study = load_study(tmp_path, task="C")
    assert study.layout == "estimates" and study.task is None
    assert study.subjects == ("S0", "S1") and study.trial_names[0] == ("trial1", "trial2")
    assert study.joint_names == JOINT_NAMES
    assert study.sample_rate_hz == pytest.approx(50.0, rel=1e-12)
    np.testing.assert_allclose(study.trials[1][1][-1], np.deg2rad(amplitude), rtol=1e-12)
    assert study.times is not None
    assert study.times[0][1][0] == pytest.approx(3.0)


def test_load_estimates_units_order_and_natural_sort(tmp_path: Path) -> None:
    x = np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.7]])
    _write_csv(tmp_path / "a" / "trial10.csv", ["elbow", "wrist"], x)
    trial2 = np.column_stack([np.rad2deg(x[:, 1]), x[:, 0]])
    _write_csv(tmp_path / "a" / "trial2.csv", ["wrist_deg", "elbow_rad"], trial2)
    (tmp_path / "notes").mkdir()
    study = load_estimates(tmp_path)
    assert study.trial_names == (("trial2", "trial10"),)
    assert study.joint_names == ("wrist", "elbow")
    assert study.sample_rate_hz is None and study.times is None
    for trial in study.trials[0]:
        np.testing.assert_allclose(trial, x[:, ::-1], rtol=1e-15)


def test_load_estimates_errors(tmp_path: Path) -> None:
    with pytest.raises(OlearmError, match=r"no <subject>/<trial>\.csv"):
        load_estimates(tmp_path)
    _write_csv(tmp_path / "a" / "1.csv", ["t", "elbow_deg"], [[0.0, 1.0], [0.1, 2.0]])
    _write_csv(tmp_path / "b" / "1.csv", ["t", "wrist_deg"], [[0.0, 1.0], [0.1, 2.0]])
    with pytest.raises(FormatError, match="differ from"):
        load_estimates(tmp_path)
    _write_csv(tmp_path / "b" / "1.csv", ["t", "elbow_deg"], [[0.0, 1.0], [0.0, 2.0]])
    with pytest.raises(FormatError, match="strictly increasing"):
        load_estimates(tmp_path)
    _write_csv(tmp_path / "b" / "1.csv", ["t", "elbow_deg", "elbow"], [[0.0, 1.0, 1.0]] * 2)
    with pytest.raises(FormatError, match="duplicate joint column 'elbow'"):
        load_estimates(tmp_path)
    _write_csv(tmp_path / "b" / "1.csv", ["t", "elbow_deg"], [])
    with pytest.raises(FormatError, match="no data rows"):
        load_estimates(tmp_path)
    _write_csv(tmp_path / "b" / "1.csv", ["t", "elbow_deg"], [[0.0, 1.0]])
    with pytest.raises(FormatError, match="at least 2 data rows"):
        load_estimates(tmp_path)
    _write_csv(tmp_path / "b" / "1.csv", ["t", "elbow_deg"], [["0.0", "abc"], ["0.1", "1"]])
    with pytest.raises(FormatError, match="line 2 field 'elbow_deg': not a number"):
        load_estimates(tmp_path)
    _write_csv(tmp_path / "b" / "1.csv", ["t"], [["0.0"], ["0.1"]])
    with pytest.raises(FormatError, match="no joint columns"):
        load_estimates(tmp_path)


# ---------------------------------------------------------------- Study


def test_study_validation() -> None:
    good = np.zeros((4, 2))
    with pytest.raises(OlearmError, match="no subjects"):
        Study((), (), (), ("a", "b"))
    with pytest.raises(OlearmError, match="duplicate"):
        Study(("s", "s"), (("t",), ("t",)), ((good,), (good,)), ("a", "b"))
    with pytest.raises(ShapeError, match=r"\(n_samples >= 2, 2\)"):
        Study(("s",), (("t",),), ((np.zeros((4, 3)),),), ("a", "b"))
    with pytest.raises(OlearmError, match="2 trials, 1 names"):
        Study(("s",), (("t",),), ((good, good),), ("a", "b"))
    with pytest.raises(OlearmError, match="non-finite"):
        Study(("s",), (("t",),), ((np.full((4, 2), np.nan),),), ("a", "b"))
    with pytest.raises(OlearmError, match="no trials"):
        Study(("s",), ((),), ((),), ("a", "b"))
    study = Study(("s",), (("t",),), ((good,),), ("a", "b"))
    assert study.blocks(10)[0].shape == (1, 10, 2)


# ---------------------------------------------------------------- report


@pytest.fixture(scope="module")
def small() -> Study:
    return load_ue_adl(DATA, "D", sample_rate_hz=20)


def test_report_agrees_with_stats(small: Study) -> None:
    d = report(small, seed=1)
    blocks = small.blocks(1000)
    rep = repeatability(blocks)
    rel = reliability(blocks, form="2,1", seed=1)
    r = d["repeatability"]
    assert r["average_range_deg"] == pytest.approx(np.rad2deg(rep.average_range), rel=1e-12)
    assert r["average_sd_deg"] == pytest.approx(np.rad2deg(rep.average_sd), rel=1e-12)
    assert r["per_subject"]["ADL002"]["range_deg"] == pytest.approx(
        np.rad2deg(rep.subject_range[1]), rel=1e-12
    )
    icc_d = d["icc"]
    assert icc_d["form"] == "2,1" and icc_d["pairing"] == "between"
    assert icc_d["average"]["mean"] == pytest.approx(rel.overall_mean, rel=1e-12)
    assert icc_d["per_joint"]["elbow_flexion"]["values"] == pytest.approx(rel.values[3].tolist())
    (sa, ta), (sb, tb) = icc_d["per_joint"]["elbow_flexion"]["picks"][0]
    (a, i), (b, j) = rel.picks[3, 0]
    assert (sa, ta, sb, tb) == (small.subjects[a], f"DR{i + 1}", small.subjects[b], f"DR{j + 1}")
    rom = d["rom"]["per_trial_deg"]["ADL003"]["DR4"]["wrist_flexion"]
    assert rom == pytest.approx(np.ptp(_raw("ADL003", 4)[:, 5]), rel=1e-12)
    assert d["joints"] == list(JOINT_NAMES) and d["n_trials"] == [5, 5, 5]
    assert json.loads(json.dumps(d)) == d


def test_report_seeded(small: Study) -> None:
    a, b, c = report(small, seed=2), report(small, seed=2), report(small, seed=3)
    assert a == b
    assert a["icc"] != c["icc"]
    assert a["repeatability"] == c["repeatability"]


def test_report_synthetic_known_offsets(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    offsets = rng.normal(0.0, 0.7, size=(4, 6, len(JOINT_NAMES)))
    amplitude = _ramp_study(tmp_path, offsets, rng.integers(40, 200, size=(4, 6)))
    d = report(load_study(tmp_path), seed=0, n_points=500, n_repeats=5)
    r = d["repeatability"]
    assert r["average_range_deg"] == pytest.approx(np.ptp(offsets, axis=1).mean(), abs=1e-9)
    assert r["average_sd_deg"] == pytest.approx(offsets.std(axis=1, ddof=1).mean(), abs=1e-9)
    for k, joint in enumerate(JOINT_NAMES):
        assert d["rom"]["per_joint"][joint]["mean_deg"] == pytest.approx(amplitude[k], abs=1e-9)
        assert r["per_subject"]["S2"]["per_joint"][joint]["sd_deg"] == pytest.approx(
            offsets[2, :, k].std(ddof=1), abs=1e-9
        )
        assert 0.9 < d["icc"]["per_joint"][joint]["mean"] <= 1.0
    assert d["icc"]["n_repeats"] == 5 and d["n_points"] == 500


def test_report_errors(tmp_path: Path) -> None:
    offsets = np.zeros((2, 3, len(JOINT_NAMES)))
    _ramp_study(tmp_path, offsets, np.full((2, 3), 20))
    (tmp_path / "S1" / "trial3.csv").unlink()
    with pytest.raises(OlearmError, match=r"unequal trial counts per subject \[3, 2\]"):
        report(load_study(tmp_path))
    one = load_ue_adl(DATA)
    one = Study(one.subjects[:1], one.trial_names[:1], one.trials[:1], one.joint_names)
    with pytest.raises(OlearmError, match="2 different subjects, got 1"):
        report(one)
    with pytest.raises(UnknownNameError, match="ICC form"):
        report(load_ue_adl(DATA), form="C,1")


def test_format_report(small: Study) -> None:
    text = format_report(report(small, seed=0))
    assert "Table II analogue: ICC(2,1) of 2 random trials of 2 random subjects" in text
    assert "Fig. 9 analogue" in text and "Range of motion" in text
    assert "task D (drinking)" in text and "20 Hz" in text
    for name in (*JOINT_NAMES, "ADL001", "ADL003", "average"):
        assert name in text


# ---------------------------------------------------------------- olearm stats


def test_main_prints_tables(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(DATA), "--rate", "20", "--seed", "4", "--repeats", "3"]) == 0
    out = capsys.readouterr().out
    assert "3 draws per joint (seed 4)" in out


def test_main_json_equals_report(capsys: pytest.CaptureFixture[str], small: Study) -> None:
    assert main([str(DATA), "--json", "--rate", "20", "--seed", "7", "--form", "3,1"]) == 0
    got = json.loads(capsys.readouterr().out)
    want = json.loads(json.dumps(report(small, seed=7, form="3,1")))
    assert got == want


def test_main_within_pairing(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(DATA), "--pairing", "within", "--repeats", "4"]) == 0
    assert "2 random trials of 1 random subject" in capsys.readouterr().out


def test_main_errors(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("olearm stats: error: ") and "no <subject>/<trial>.csv" in err
    assert main([str(DATA), "--task", "Q"]) == 2
    assert "unknown task 'Q'" in capsys.readouterr().err
    assert main([str(DATA), "--form", "9,9"]) == 2
    assert "invalid choice" in capsys.readouterr().err
