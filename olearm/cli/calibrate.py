"""``olearm calibrate``: fit a subject's calibration from a session recording and its poses.

Usage::

    olearm calibrate session.csv --poses poses.csv -o subject.json [--height-m H]
                     [--upper-arm-m L --forearm-m L [--hand-m L]] [--carrying-angle-deg C]

Prints the quality report and writes the calibration JSON (with the report inside). Exit
status: 0 written and every quality check passed; 1 written but some check failed (see the
warnings); 2 nothing written (bad arguments, unreadable files, unusable session).
"""

from __future__ import annotations

import argparse
import hashlib
import json
from collections.abc import Sequence
from pathlib import Path

from olearm.cli.common import standalone
from olearm.errors import OlearmError

__all__ = ["DESCRIPTION", "HELP", "NAME", "configure", "main", "run"]

NAME = "calibrate"
HELP = "fit a subject calibration from a session"
DESCRIPTION = (
    "Fit a subject's calibration (OLE tables, accelerometer bias/scale, mounting rotations) "
    "from a calibration session; see docs/calibration.md."
)


def configure(p: argparse.ArgumentParser) -> None:
    """Add the command's arguments."""
    from olearm.calibration.fit import ACCEL_MODELS
    from olearm.calibration.ole import OLE_FITS

    p.add_argument("session", help="session recording CSV (its .json sidecar is read too)")
    p.add_argument("--poses", required=True, help="poses CSV: t_start,t_end,pose[,joint,angle_deg]")
    p.add_argument("-o", "--output", required=True, help="calibration JSON to write")
    p.add_argument("--height-m", type=float, help="standing height [m]")
    p.add_argument("--upper-arm-m", type=float, help="measured upper-arm length [m]")
    p.add_argument("--forearm-m", type=float, help="measured forearm length [m]")
    p.add_argument("--hand-m", type=float, help="measured hand length [m]")
    carry = p.add_mutually_exclusive_group()
    carry.add_argument(
        "--carrying-angle-deg", type=float, default=0.0, help="measured carrying angle [deg]"
    )
    carry.add_argument(
        "--fit-carrying-angle", action="store_true", help="fit the carrying angle from the session"
    )
    p.add_argument("--ole-fit", choices=OLE_FITS, default="poly", help="OLE table fit (poly)")
    p.add_argument("--ole-degree", type=int, default=3, help="polynomial degree (3)")
    p.add_argument("--accel-model", choices=ACCEL_MODELS, default="symmetric")
    p.add_argument(
        "--pose-sd-deg", type=float, default=3.0, help="assumed pose accuracy of the subject [deg]"
    )
    p.add_argument(
        "--goniometer-sd-deg", type=float, default=1.0, help="assumed goniometer accuracy [deg]"
    )
    p.add_argument("--allow-truncated", action="store_true", help="drop a truncated last line")
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def _sha256(path: str) -> str:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return ""


def run(args: argparse.Namespace) -> int:
    """Run the command; returns the exit status (1: written, but a quality check failed)."""
    from olearm.calibration.fit import calibrate, segment_lengths
    from olearm.calibration.session import read_session
    from olearm.calibration.subject import save_calibration

    if args.hand_m is not None and args.upper_arm_m is None:
        raise OlearmError("--hand-m needs --upper-arm-m and --forearm-m")
    lengths, how = segment_lengths(
        args.height_m, args.upper_arm_m, args.forearm_m, args.hand_m, args.carrying_angle_deg
    )
    session = read_session(args.session, args.poses, allow_truncated=args.allow_truncated)
    cal, report = calibrate(
        session,
        lengths=None if how == "default" and not lengths.carrying_angle else lengths,
        ole_fit=args.ole_fit,
        ole_degree=args.ole_degree,
        accel_model=args.accel_model,
        pose_sd_deg=args.pose_sd_deg,
        goniometer_sd_deg=args.goniometer_sd_deg,
        fit_carrying_angle=args.fit_carrying_angle,
        provenance={
            "segment_lengths": how,
            "session_sha256": _sha256(args.session),
            "poses_sha256": _sha256(args.poses),
        },
    )
    save_calibration(cal, args.output, report)
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print(report.format())
        print(f"wrote {args.output}")
    return 0 if report.ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``olearm calibrate``.

    Args:
        argv: arguments after ``calibrate``; ``sys.argv[1:]`` if None.

    Returns:
        Exit status: 0 ok, 1 written with failed quality checks, 2 error.
    """
    return standalone(NAME, DESCRIPTION, configure, run, argv)


if __name__ == "__main__":
    import sys

    sys.exit(main())
