"""The paper's figures from a simulated repeatability study (Nguyen et al. 2009, §V).

Simulates ``--subjects`` subjects doing ``--trials`` trials of the reaching task,
tracks every trial with the EKF and draws:

* ``fig7_joint_angles.png``: subject 1's data block, trials back to back (Fig. 7);
* ``estimate_vs_truth.png``: subject 1, trial 1 by the RTS smoother with its ±2σ band,
  the EKF (and with ``--with-paper`` the paper's own method) as thin lines, against the
  truth;
* ``fig8_trial_averages.png`` and ``fig9_range_sd.png``: per-subject trial averages and
  their range and SD, on the paper's four channels (Figs. 8 and 9);
* ``rom.png``: range of motion per joint of subject 1, trial 1.

Run: ``python examples/plot_paper_figures.py [--out DIR] [--subjects 5 --trials 10]
[--with-paper]`` (the paper's study is 5 x 10; the default is a quick 3 x 2).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from olearm.arm import ArmModel
from olearm.estimation import track_measurements
from olearm.simulation import simulate_protocol
from olearm.viz.plots import (
    PAPER_JOINTS,
    plot_estimate_vs_truth,
    plot_joint_angles,
    plot_range_sd,
    plot_rom,
    plot_trial_averages,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="figures", help="folder for the PNG files")
    parser.add_argument("--subjects", type=int, default=3)
    parser.add_argument("--trials", type=int, default=2)
    parser.add_argument("--with-paper", action="store_true", help="add the paper's method")
    args = parser.parse_args()
    out = Path(args.out)

    study = simulate_protocol(args.subjects, args.trials)
    blocks = []  # blocks[subject][trial]: the EKF estimate of each trial
    for row in study:
        calibration = row[0].truth.calibration  # one calibration session per subject
        arm = ArmModel.default(calibration.side, lengths=calibration.lengths)
        blocks.append([track_measurements(calibration.apply(s.recording), arm, "ekf") for s in row])

    first = study[0][0]
    calibration = first.truth.calibration
    arm = ArmModel.default(calibration.side, lengths=calibration.lengths)
    measurements = calibration.apply(first.recording)
    smoother = track_measurements(measurements, arm, "smoother")
    methods = {"smoother": smoother, "ekf": blocks[0][0]}
    if args.with_paper:
        methods["paper"] = track_measurements(measurements, arm, "paper")

    plot_joint_angles(
        blocks[0],
        joints=PAPER_JOINTS,
        title=f"Subject 1: {args.trials} trials of the reaching task (EKF)",
        save=out / "fig7_joint_angles.png",
    )
    plot_estimate_vs_truth(
        smoother,
        first.truth,
        others=list(methods.values())[1:],
        title=f"Subject 1, trial 1: smoother ±2σ and {', '.join(list(methods)[1:])} vs truth",
        save=out / "estimate_vs_truth.png",
    )
    subjects = [f"S{s + 1}" for s in range(args.subjects)]
    paper_channels = {"joint_names": PAPER_JOINTS, "subjects": subjects}
    plot_trial_averages(blocks, save=out / "fig8_trial_averages.png", **paper_channels)
    if args.trials >= 2:
        plot_range_sd(blocks, save=out / "fig9_range_sd.png", **paper_channels)
    plot_rom(
        {"truth": first.truth, **methods},
        title="Subject 1, trial 1: range of motion",
        save=out / "rom.png",
    )
    for p in sorted(out.glob("*.png")):
        print(f"wrote {p}")


if __name__ == "__main__":
    main()
