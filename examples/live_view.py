"""Live view while tracking: the tracker's on_step callback feeds a meshcat viewer.

Starts a meshcat server, tracks a simulated trial step by step and draws the arm at
most 30 times a second; this is what ``olearm track --view`` and ``olearm live --view``
do. The URL to open is printed first. By default the recording is tracked as fast as
possible (a second or so); ``--pace`` follows the recording's own clock, and
``--hold S`` keeps the page up S seconds afterwards.

Run: ``python examples/live_view.py [--pace] [--hold 30]``.
"""

from __future__ import annotations

import argparse
import time

from olearm.arm import ArmModel
from olearm.estimation import track_measurements
from olearm.simulation import simulate_protocol
from olearm.viz import LiveViewer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pace", action="store_true", help="follow the recording's clock")
    parser.add_argument("--hold", type=float, default=0.0, help="keep serving S seconds")
    args = parser.parse_args()

    sim = simulate_protocol(n_subjects=1, n_trials=1)[0][0]
    calibration = sim.truth.calibration
    arm = ArmModel.default(calibration.side, lengths=calibration.lengths)
    measurements = calibration.apply(sim.recording)

    with LiveViewer(arm, max_rate_hz=30, pace=args.pace) as viewer:
        print(f"open {viewer.url}", flush=True)
        estimate = track_measurements(
            measurements, arm, "ekf", on_step=viewer.step_callback(measurements.t)
        )
        print(f"tracked {estimate.t.size} steps, drew {viewer.drawn} of them")
        time.sleep(args.hold)


if __name__ == "__main__":
    main()
