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
