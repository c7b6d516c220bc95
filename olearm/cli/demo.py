"""``olearm demo``: simulate the paper's task and a real drinking clip, track each with every
method and print the accuracy table (``--out DIR``: the animated HTML and figures too)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from olearm.cli.common import standalone

__all__ = ["DESCRIPTION", "HELP", "NAME", "configure", "main", "run"]

NAME = "demo"
HELP = "simulate, track with every method, print the accuracy table"
DESCRIPTION = __doc__ or HELP
_METHODS = ("ekf", "smoother", "paper")


def configure(p: argparse.ArgumentParser) -> None:
    """Add the command's arguments."""
    p.add_argument("--seed", type=int, default=2009)
    p.add_argument("--out", help="also write the animated HTML and the figures into this folder")


def run(args: argparse.Namespace) -> int:
    """Run the command; returns the exit status."""
    from olearm.arm.spec import JOINT_NAMES
    from olearm.bench.tracking import format_table, score, ue_adl_simulations
    from olearm.simulation.synth import simulate_protocol

    print("olearm demo: simulate the paper's reaching task and a real drinking clip,")
    print("track each with every method, and compare with ground truth (RMSE, degrees).\n")
    sims = {
        "paper_protocol": simulate_protocol(1, 1, seed=args.seed)[0],
        "ue_adl": ue_adl_simulations(names=["ADL001DR1"]),
    }
    for name, s in sims.items():
        rec = s[0].recording
        print(
            f"{name}: {s[0].truth.trial or s[0].truth.subject}, {rec.duration_s:.1f} s, "
            f"{len(rec)} replies from 3 nodes at {rec.meta.rate_hz:g} Hz"
        )
    results = {name: {m: score(s, m) for m in _METHODS} for name, s in sims.items()}
    print()
    print(format_table(results, JOINT_NAMES))
    if args.out:
        from olearm.arm.model import ArmModel
        from olearm.estimation.tracking import track_measurements
        from olearm.viz.demo import write_demo_outputs

        items = []
        for name, s in sims.items():
            sim = s[0]
            cal = sim.truth.calibration
            arm = ArmModel.default(cal.side, lengths=cal.lengths)
            meas = cal.apply(sim.recording)
            ests = {m: track_measurements(meas, arm, m) for m in _METHODS}
            items.append((name, sim, ests))
        paths = write_demo_outputs(args.out, items)
        print(f"\nwrote {len(paths)} files to {args.out}:")
        for path in paths:
            print(f"  {path}")
    print("\n'paper' is the paper's eq. 4 + eqs. 6-11 method; 'dyn.mean' is the RMSE while the")
    print("hand moves faster than 0.2 m/s. Data: UE_ADLdatabase by Mia Huang (MIT licence).")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``olearm demo`` as a program of its own."""
    return standalone(NAME, DESCRIPTION, configure, run, argv)
