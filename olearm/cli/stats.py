"""``olearm stats``: the command-line front end of :mod:`olearm.stats.study`."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence

from olearm.cli.common import standalone

__all__ = ["DESCRIPTION", "HELP", "NAME", "configure", "main", "run"]

NAME = "stats"
HELP = "the paper's statistics on a study folder"
DESCRIPTION = (
    "Repeatability (Fig. 9), reliability (Table II ICC) and range of motion of a study folder "
    "(UE_ADL root or DIR/<subject>/<trial>.csv estimates)."
)


def configure(p: argparse.ArgumentParser) -> None:
    """Add the command's arguments."""
    from olearm.stats.core import PAIRINGS
    from olearm.stats.intraclass import ICC_FORMS
    from olearm.stats.normalise import DEFAULT_N_POINTS
    from olearm.stats.study import DEFAULT_ICC_FORM

    p.add_argument("dir", metavar="DIR", help="study folder")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.add_argument("--task", default="D", help="UE_ADL task letter: D, C, F or A (default D)")
    p.add_argument("--seed", type=int, default=0, help="seed of the ICC draws (default 0)")
    p.add_argument(
        "--form",
        default=DEFAULT_ICC_FORM,
        choices=ICC_FORMS,
        metavar="FORM",
        help=f"ICC form: {', '.join(ICC_FORMS)} (default {DEFAULT_ICC_FORM})",
    )
    p.add_argument("--points", type=int, default=DEFAULT_N_POINTS, help="samples per trial")
    p.add_argument("--repeats", type=int, default=20, help="ICC draws per joint (default 20)")
    p.add_argument(
        "--pairing",
        default="between",
        choices=PAIRINGS,
        help="ICC trial pairs: between 2 subjects (paper, default) or within 1 subject",
    )
    p.add_argument("--rate", type=float, default=None, help="sample rate override, Hz")
    p.add_argument(
        "--reference", default=None, help="folder of reference angles (same layout) for validity"
    )


def run(args: argparse.Namespace) -> int:
    """Run the command; returns the exit status."""
    from olearm.stats.study import format_report, format_validity, report, validity
    from olearm.stats.study_io import load_study

    study = load_study(args.dir, task=args.task, sample_rate_hz=args.rate)
    d = report(
        study,
        args.seed,
        n_points=args.points,
        n_repeats=args.repeats,
        form=args.form,
        pairing=args.pairing,
    )
    if args.reference:
        ref = load_study(args.reference, task=args.task, sample_rate_hz=args.rate)
        d["validity"] = validity(study, ref)
    text = json.dumps(d, indent=2) if args.json else format_report(d)
    if not args.json and "validity" in d:
        text += "\n" + format_validity(d["validity"])
    print(text, end="\n" if args.json else "")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``olearm stats DIR [--json] [--task D] [--seed N] [--form F] [--points N] ...``.

    Args:
        argv: arguments without the program name; None reads ``sys.argv[1:]``.

    Returns:
        0 on success, 2 on an :class:`~olearm.errors.OlearmError` (message on stderr) or a
        usage error.
    """
    return standalone(NAME, DESCRIPTION, configure, run, argv)
