"""View a tracked motion: an animated 3-D page with the truth as a ghost arm.

Tracks one simulated trial of the reaching task and writes ``motion.html``: the
estimated arm (skin colour, blue sensor modules), the true arm as a translucent green
ghost, and at each module the measured specific force (orange) and gravity (green)
as arrows. The file is self-contained: open it in any browser, no server needed.

Run: ``python examples/view_motion.py`` (``--serve`` also starts a meshcat server and
keeps it up for ``--seconds`` seconds; open the printed URL).
"""

from __future__ import annotations

import argparse
import time

from olearm.arm import ArmModel
from olearm.estimation import track_measurements
from olearm.simulation import simulate_protocol
from olearm.viz import play


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--serve", action="store_true", help="also serve it with meshcat")
    parser.add_argument("--seconds", type=float, default=60.0, help="how long to serve [s]")
    args = parser.parse_args()

    sim = simulate_protocol(n_subjects=1, n_trials=1)[0][0]
    calibration = sim.truth.calibration
    arm = ArmModel.default(calibration.side, lengths=calibration.lengths)
    measurements = calibration.apply(sim.recording)
    estimate = track_measurements(measurements, arm, "smoother")

    viewer = play(
        estimate,
        sim.truth,
        arm=arm,
        specific_force=measurements,
        gravity=True,
        html="motion.html",
        server=args.serve,
    )
    print(f"wrote motion.html: {viewer.duration_s:.1f} s of motion, open it in a browser")
    if args.serve:
        with viewer:
            print(f"meshcat: open {viewer.url} (serving for {args.seconds:g} s)")
            time.sleep(args.seconds)


if __name__ == "__main__":
    main()
