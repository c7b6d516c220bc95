"""``olearm live``: poll the sensor network (or the simulated one) and track as it comes."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from olearm.errors import OlearmError

if TYPE_CHECKING:
    from olearm.calibration.subject import SubjectCalibration

__all__ = ["add_live_parser", "cmd_live"]


def _load(path: str | None) -> SubjectCalibration | None:
    if not path:
        return None
    from olearm.calibration.subject import load_calibration

    return load_calibration(path)


def add_live_parser(sub: Any) -> None:
    """Add the ``live`` subcommand to an argparse subparsers object."""
    lv = sub.add_parser("live", help="track live from the sensor network")
    lv.add_argument("--port", help="serial device of the RF station, e.g. /dev/ttyUSB0")
    lv.add_argument("--simulate", action="store_true", help="use the simulated network")
    lv.add_argument("--calibration", help="subject calibration JSON")
    lv.add_argument("--rate", type=float, default=100.0, help="polling rate per node [Hz]")
    lv.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    lv.add_argument("-o", "--output", help="recording CSV to write (angles go to .angles.csv)")
    lv.add_argument("--view", action="store_true", help="show the arm in meshcat while it moves")
    lv.add_argument("--seed", type=int, default=2009)
    lv.add_argument(
        "--lag-s",
        type=float,
        default=0.0,
        help="show each cycle this much later, fixed-lag smoothed (e.g. 0.1) [s]",
    )
    lv.set_defaults(func=cmd_live)


def cmd_live(args: argparse.Namespace) -> int:
    """Run ``olearm live`` with parsed arguments; returns the exit status."""
    import numpy as np

    from olearm.live.run import run_live

    counts = None
    if args.simulate:
        from olearm.simulation.synth import simulate_protocol

        sim = simulate_protocol(1, 1, seed=args.seed)[0][0]
        al = sim.recording.aligned()
        counts = {
            n: np.column_stack(
                [np.nan_to_num(al.encoder[:, n - 1]), np.nan_to_num(al.accel[:, n - 1])]
            )
            for n in (1, 2, 3)
        }
        cal = _load(args.calibration) or sim.truth.calibration
    else:
        if not args.port:
            raise OlearmError("give --port (the RF station's serial device) or --simulate")
        if not args.calibration:
            raise OlearmError("live tracking of real hardware needs --calibration subject.json")
        loaded = _load(args.calibration)
        assert loaded is not None
        cal = loaded
    viewer = None
    if args.view:
        from olearm.arm.model import ArmModel
        from olearm.viz import LiveViewer

        viewer = LiveViewer(ArmModel.default(cal.side, lengths=cal.lengths))
        print(f"viewer: {viewer.url}")
    angles = Path(args.output).with_suffix(".angles.csv") if args.output else None

    def viewer_callback(est: object) -> None:
        if viewer is not None:
            viewer.update(est.q)  # type: ignore[attr-defined]

    print(
        "olearm live: polling 3 nodes at",
        args.rate,
        "Hz",
        "(simulated network)" if args.simulate else f"on {args.port}",
    )
    try:
        res = run_live(
            calibration=cal,
            port=args.port,
            simulate=args.simulate,
            rate_hz=args.rate,
            duration_s=args.duration,
            recording_path=args.output,
            angles_path=angles,
            on_estimate=viewer_callback,
            sim_counts=counts,
            lag_s=args.lag_s,
        )
    finally:
        if viewer is not None:
            viewer.close()
    link = res["link"]
    assert isinstance(link, dict)
    lat = res["latency_ms_node_sample_to_estimate"] or res["latency_ms_receipt_to_estimate"]
    print(f"{res['cycles']} cycles, {res['replies']} replies; latency [ms] {lat}")
    print(
        f"link: reconnects {link.get('reconnects')}, rejected frames {link.get('rejected_total')}"
    )
    if args.output:
        print(f"wrote {args.output} (+ .json sidecar) and {angles}")
    return 0
