"""Run the benchmarks whose figures the README and the issue notes report; write JSON.

    python benchmarks/run.py [--quick] [--only NAME ...] [--out benchmarks/results]

Each result file is ``{"name", "command", "commit", "utc", "result"}``, where ``result`` is
the JSON ``olearm bench`` printed. ``--quick`` runs the smoke-sized variants (seconds).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_THOROUGH = ["bench", "--json", "--calibration", "--session", "thorough"]
RUNS: dict[str, list[str]] = {
    "bench": ["bench", "--json"],
    "bench_seed1": ["bench", "--json", "--methods", "ekf,smoother,paper", "--seed", "1"],
    "bench_seed2": ["bench", "--json", "--methods", "ekf,smoother,paper", "--seed", "2"],
    "speed": ["bench", "--json", "--methods", "ekf,smoother,ekf_naive", "--no-fitted"],
    "fixed_lag_seed1": ["bench", "--json", "--methods", "fixed_lag", "--no-fitted", "--seed", "1"],
    "fixed_lag_seed2": ["bench", "--json", "--methods", "fixed_lag", "--no-fitted", "--seed", "2"],
    "ue_adl_loso": ["bench", "--json", "--ue-adl-loso"],
    "faults": ["bench", "--json", "--faults"],
    "still_arm": ["bench", "--json", "--still-arm"],
    "calibration_default": ["bench", "--json", "--calibration", "--subjects", "40"],
    "calibration_thorough": [*_THOROUGH, "--subjects", "40"],
    "calibration_thorough_40_79": [*_THOROUGH, "--subjects", "40", "--first-subject", "40"],
    "calibration_thorough_80_159": [*_THOROUGH, "--subjects", "80", "--first-subject", "80"],
    "calibration_thorough_160_239": [*_THOROUGH, "--subjects", "80", "--first-subject", "160"],
}
QUICK: dict[str, list[str]] = {
    "bench": ["bench", "--json", "--quick", "--methods", "ekf,paper", "--no-fitted"],
    "calibration_default": ["bench", "--json", "--calibration", "--subjects", "1"],
}


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        )
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke-sized runs")
    ap.add_argument("--only", nargs="*", help="run only these names")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    runs = QUICK if args.quick else RUNS
    names = args.only or list(runs)
    unknown = sorted(set(names) - set(runs))
    if unknown:
        print(f"unknown run(s) {unknown}; known: {sorted(runs)}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    from olearm._files import atomic_write_text

    for name in names:
        cmd = [sys.executable, "-m", "olearm", *runs[name]]
        print(f"{name}: olearm {' '.join(runs[name])}", flush=True)
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return proc.returncode
        record = {
            "name": name,
            "command": "olearm " + " ".join(runs[name]),
            "commit": _commit(),
            "utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "result": json.loads(proc.stdout),
        }
        atomic_write_text(args.out / f"{name}.json", json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
