"""Calibrate a simulated subject end to end: session files -> ``olearm calibrate`` -> track.

Usage::

    python examples/calibrate_subject.py [OUTDIR]

Writes, for one simulated subject (height 1.72 m): ``OUTDIR/session.csv`` (a calibration
session recording, with its ``.json`` sidecar), ``OUTDIR/poses.csv`` (its pose holds and
goniometer readings) and ``OUTDIR/trial.csv`` (the paper's reaching task, same subject).
Then fits ``OUTDIR/subject.json`` with the ``olearm calibrate`` command line, tracks the
trial with the nominal, the fitted and the true calibration, and prints the RMSE of each
against the truth. OUTDIR defaults to a temporary folder. Takes a few seconds.
"""

from __future__ import annotations

import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from olearm.arm import SegmentLengths
from olearm.calibration import SubjectCalibration, write_poses
from olearm.cli.calibrate import main as calibrate_main
from olearm.estimation import track
from olearm.recording import read_recording, write_recording
from olearm.simulation import paper_protocol, sample_subject, simulate_session, simulate_trajectory

HEIGHT_M = 1.72
LABELS = ("plane", "elev", "rot", "elbow", "pron", "wflex", "wdev")


def run(outdir: Path) -> int:
    """Write the files, calibrate, track; returns the exit status."""
    outdir.mkdir(parents=True, exist_ok=True)
    true, _ = sample_subject(
        np.random.default_rng(42), lengths=SegmentLengths.from_height(HEIGHT_M)
    )
    rec, holds, _ = simulate_session(true, seed=43)
    write_recording(rec, outdir / "session.csv")
    write_poses(holds, outdir / "poses.csv")
    trial = simulate_trajectory(paper_protocol(0, 0), calibration=true, seed=44)
    write_recording(trial.recording, outdir / "trial.csv")
    print(f"wrote {outdir / 'session.csv'} ({rec.duration_s:.0f} s, {len(holds)} holds), "
          f"{outdir / 'poses.csv'}, {outdir / 'trial.csv'}\n")  # fmt: skip

    args = [str(outdir / "session.csv"), "--poses", str(outdir / "poses.csv")]
    args += ["-o", str(outdir / "subject.json"), "--height-m", str(HEIGHT_M)]
    print("$ olearm calibrate " + " ".join(args))
    status = calibrate_main(args)
    if status == 2:
        return status

    fitted = SubjectCalibration.load(outdir / "subject.json")
    recording = read_recording(outdir / "trial.csv")
    truth = trial.truth.traj
    print("\ntracking the reaching task (EKF), RMSE against the truth [deg]:")
    print("  (plane/elev/rot: shoulder; pron: forearm; wflex/wdev: wrist)")
    for name, cal in (("nominal", None), ("fitted", fitted), ("true", true)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # OLE samples beyond the calibrated range
            est = track(recording, calibration=cal)
        n = min(est.t.size, truth.t.size)
        rmse = np.sqrt(np.mean(np.rad2deg(est.q[:n] - truth.q[:n]) ** 2, axis=0))
        cells = " ".join(f"{j} {v:5.2f}" for j, v in zip(LABELS, rmse, strict=True))
        print(f"  {name:<8} mean {rmse.mean():6.2f} | {cells}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 1:
        sys.exit(run(Path(sys.argv[1])))
    with tempfile.TemporaryDirectory() as tmp:
        sys.exit(run(Path(tmp)))
