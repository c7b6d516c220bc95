"""Every script in examples/ runs to completion on its own (a subprocess, a temporary cwd)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))

# What some examples must leave in their working folder (others must just succeed).
EXPECTED_FILES = {
    "track_a_recording.py": ["trial.csv", "trial.json", "trial_angles.csv"],
    "view_motion.py": ["motion.html"],
    "plot_paper_figures.py": [
        "figures/fig7_joint_angles.png",
        "figures/estimate_vs_truth.png",
        "figures/fig8_trial_averages.png",
        "figures/fig9_range_sd.png",
        "figures/rom.png",
    ],
}
EXPECTED_OUTPUT = {"live_view.py": "open http://127.0.0.1:"}


@pytest.fixture(scope="module")
def mpl_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """matplotlib's config and cache, kept out of the home folder (shared per worker)."""
    return tmp_path_factory.mktemp("mplconfig")


def test_there_are_examples() -> None:
    assert {p.name for p in EXAMPLES} >= set(EXPECTED_FILES) | set(EXPECTED_OUTPUT)


@pytest.mark.slow
@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script: Path, tmp_path: Path, mpl_dir: Path) -> None:
    env = dict(os.environ, MPLBACKEND="Agg", MPLCONFIGDIR=str(mpl_dir), PYTHONHASHSEED="0")
    proc = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, (
        f"{script.name} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    )
    for rel in EXPECTED_FILES.get(script.name, []):
        assert (tmp_path / rel).stat().st_size > 0, f"{script.name} did not write {rel}"
    assert EXPECTED_OUTPUT.get(script.name, "") in proc.stdout
