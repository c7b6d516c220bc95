"""Track a recording: the hardware's file in, joint angles out, compared with the truth.

Simulates one trial of the paper's reaching task (what the three modules would send),
writes it as a recording CSV, reads it back like a real one, tracks it with the EKF and
the RTS smoother, writes the angles CSV (what ``olearm track`` writes) and prints the
error against the simulation's ground truth.

Run: ``python examples/track_a_recording.py`` (writes ``trial.csv``, ``trial.json`` and
``trial_angles.csv`` in the current folder).
"""

from __future__ import annotations

import numpy as np

from olearm.estimation import track
from olearm.recording import read_recording, write_recording
from olearm.simulation import simulate_protocol


def main() -> None:
    sim = simulate_protocol(n_subjects=1, n_trials=1)[0][0]
    write_recording(sim.recording, "trial.csv")
    recording = read_recording("trial.csv")
    print(f"read trial.csv: {len(recording)} replies, {recording.duration_s:.1f} s")

    # The simulation knows the subject's true calibration; with real data this comes
    # from the subject's calibration session (None: nominal values).
    calibration = sim.truth.calibration
    truth = sim.truth.traj
    print(f"{'joint':<20}{'ekf':>8}{'smoother':>10}   RMSE [deg]")
    estimates = {
        m: track(recording, calibration=calibration, method=m) for m in ("ekf", "smoother")
    }
    for k, joint in enumerate(truth.joint_names):
        cells = ""
        for est in estimates.values():
            n = min(est.t.size, truth.t.size)
            err = np.rad2deg(est.q[:n, k] - truth.q[:n, k])
            cells += f"{np.sqrt(np.mean(err**2)):>9.2f} "
        print(f"{joint:<20}{cells}")
    estimates["smoother"].to_csv("trial_angles.csv")
    print("wrote trial_angles.csv (view it with: olearm view trial_angles.csv)")


if __name__ == "__main__":
    main()
