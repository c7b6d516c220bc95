"""benchmarks/run.py: writes one JSON record per run; refuses unknown run names."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, str(ROOT / "benchmarks" / "run.py"), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_quick_run_writes_a_record(tmp_path: Path) -> None:
    proc = _run("--quick", "--only", "calibration_default", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    rec = json.loads((tmp_path / "calibration_default.json").read_text())
    assert rec["name"] == "calibration_default" and rec["command"].startswith("olearm bench")
    assert rec["result"]["calibration"]["subjects"] == 1 and rec["commit"]
    assert _run("--only", "nope", "--out", str(tmp_path)).returncode == 2


def test_stored_results_are_records_of_the_reported_runs() -> None:
    folder = ROOT / "benchmarks" / "results"
    names = {p.stem for p in folder.glob("*.json")}
    assert {"bench", "bench_seed1", "bench_seed2", "speed"} <= names
    bench = json.loads((folder / "bench.json").read_text())["result"]
    ekf = bench["datasets"]["ue_adl"]["methods"]["ekf"]
    assert set(ekf) >= {"rmse_deg", "rmse_deg_mean", "rmse_deg_dynamic_mean", "steps_per_s"}


def test_the_readme_quotes_the_stored_real_motion_run() -> None:
    """Every number of the README's leave-one-subject-out table is the stored run's."""
    import re

    rec = json.loads((ROOT / "benchmarks" / "results" / "ue_adl_loso.json").read_text())
    loso = rec["result"]["ue_adl_loso"]
    assert loso["trials"] == 120 and len(loso["subjects"]) == 6
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("**Real motion of unseen subjects.**") :]
    joints = loso["methods"]["ekf"]["pooled"]["rmse_deg"]
    for method, label in (
        ("ekf", "ekf"),
        ("fixed_lag", r"fixed_lag \(0\.1 s\)"),
        ("smoother", "smoother"),
    ):
        row = re.search(rf"^\| {label} \|(.*)$", section, re.M)
        assert row is not None, method
        cells = [c.strip().strip("*") for c in row.group(1).split("|")]
        pooled = loso["methods"][method]["pooled"]
        quoted = [float(c) for c in cells[:8]]
        stored = [pooled["rmse_deg"][j] for j in joints] + [pooled["rmse_deg_mean"]]
        assert quoted == [round(v, 2) for v in stored], method
    for s in loso["subjects"]:
        row = re.search(rf"^\| {s} \| ([0-9.]+) \| ([0-9.]+) \| ([0-9.]+) \|", section, re.M)
        assert row is not None, s
        got = [float(v) for v in row.groups()]
        want = [
            loso["methods"][m]["per_subject"][s]["rmse_deg_mean"]
            for m in ("ekf", "fixed_lag", "smoother")
        ]
        assert got == [round(v, 2) for v in want], s
