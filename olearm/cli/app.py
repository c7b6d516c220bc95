"""The ``olearm`` command line."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from olearm.errors import OlearmError

if TYPE_CHECKING:
    from olearm.calibration.subject import SubjectCalibration

__all__ = ["main"]


def _table(results: dict[str, dict[str, dict[str, object]]], joint_names: Sequence[str]) -> str:
    head = f"{'dataset':<16}{'method':<10}" + "".join(f"{j[:10]:>11}" for j in joint_names)
    head += f"{'mean':>8}{'dyn.mean':>10}{'steps/s':>10}"
    lines = [head, "-" * len(head)]
    for ds, methods in results.items():
        for m, r in methods.items():
            rm = r["rmse_deg"]
            assert isinstance(rm, dict)
            cells = "".join(f"{rm[j]:>11.2f}" for j in joint_names)
            lines.append(
                f"{ds:<16}{m:<10}{cells}{r['rmse_deg_mean']:>8.2f}"
                f"{r['rmse_deg_dynamic_mean']:>10.2f}{r['steps_per_s']:>10.0f}"
            )
    return "\n".join(lines)


def _cmd_demo(args: argparse.Namespace) -> int:
    from olearm.arm.spec import JOINT_NAMES
    from olearm.bench.tracking import score, ue_adl_simulations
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
    results = {
        name: {m: score(s, m) for m in ("ekf", "smoother", "paper")} for name, s in sims.items()
    }
    print()
    print(_table(results, JOINT_NAMES))
    if args.out:
        from olearm.arm.model import ArmModel
        from olearm.estimation.tracking import track_measurements
        from olearm.viz import write_demo_outputs

        items = []
        for name, s in sims.items():
            sim = s[0]
            cal = sim.truth.calibration
            arm = ArmModel.default(cal.side, lengths=cal.lengths)
            meas = cal.apply(sim.recording)
            ests = {m: track_measurements(meas, arm, m) for m in ("ekf", "smoother", "paper")}
            items.append((name, sim, ests))
        paths = write_demo_outputs(args.out, items)
        print(f"\nwrote {len(paths)} files to {args.out}:")
        for path in paths:
            print(f"  {path}")
    print("\n'paper' is the paper's eq. 4 + eqs. 6-11 method; 'dyn.mean' is the RMSE while the")
    print("hand moves faster than 0.2 m/s. Data: UE_ADLdatabase by Mia Huang (MIT licence).")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from olearm._files import atomic_write_text
    from olearm.recording.codec import write_recording
    from olearm.simulation.synth import simulate_protocol

    if args.source == "study":
        return _simulate_study(args)
    if args.source == "protocol":
        sims = simulate_protocol(args.subject, args.trial, seed=args.seed)
        sim = sims[args.subject - 1][args.trial - 1]
    else:
        from olearm.bench.tracking import ue_adl_simulations

        sim = ue_adl_simulations(seed=args.seed, names=[args.clip])[0]
    out = Path(args.output)
    write_recording(sim.recording, out)
    tr = sim.truth.traj
    header = "t," + ",".join(f"{j}_deg" for j in tr.joint_names)
    rows = np.column_stack([tr.t, np.rad2deg(tr.q)])
    lines = [header] + [",".join(f"{v:.6f}" for v in r) for r in rows]
    truth_path = out.with_name(out.stem + ".truth.csv")
    atomic_write_text(truth_path, "\n".join(lines) + "\n")
    print(f"wrote {out} ({len(sim.recording)} replies), {out.with_suffix('.json')}, {truth_path}")
    return 0


def _simulate_study(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from olearm._files import atomic_write_text
    from olearm.estimation.tracking import track
    from olearm.simulation.synth import simulate_protocol

    out = Path(args.output)
    study = simulate_protocol(args.subjects, args.trials, seed=args.seed)
    methods = args.methods.split(",")
    flat = [s for row in study for s in row]
    for sim in tqdm(flat, desc="tracking", unit="trial", disable=args.quiet):
        subject, trial = sim.truth.subject, sim.truth.trial
        for m in methods:
            est = track(sim.recording, calibration=sim.truth.calibration, method=m)
            est.to_csv(out / m / subject / f"{trial}.csv")
        tr = sim.truth.traj
        header = "t," + ",".join(f"{j}_deg" for j in tr.joint_names)
        rows = np.column_stack([tr.t, np.rad2deg(tr.q)])
        text = header + "\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in rows) + "\n"
        atomic_write_text(out / "truth" / subject / f"{trial}.csv", text)
    print(
        f"wrote {len(flat)} trials x {methods} under {out} and their truth in {out / 'truth'}; "
        f"now e.g.: olearm stats {out / methods[0]} --reference {out / 'truth'}"
    )
    return 0


def _cmd_track(args: argparse.Namespace) -> int:
    from olearm.estimation.tracking import track
    from olearm.recording.codec import read_recording

    out = Path(args.output)
    for target in (out, *((Path(args.mot),) if args.mot else ())):
        if target.is_dir():
            raise OlearmError(f"output {target} is a directory; give a file name")
        if target.exists() and target.resolve() == Path(args.recording).resolve():
            raise OlearmError(f"output {target} is the input recording; give another name")
    rec = read_recording(args.recording, allow_truncated=args.allow_truncated)
    cal = _load_calibration(args.calibration)
    steps = max(len(st) for st in rec.streams.values())  # ~ polling cycles, without binning
    if args.view:
        from olearm.estimation.tracking import prepare, track_measurements
        from olearm.viz import LiveViewer

        arm, meas, colliding = prepare(rec, calibration=cal)
        with LiveViewer(arm, pace=True) as viewer:
            print(f"viewer: {viewer.url}")
            est = track_measurements(meas, arm, args.method, on_step=viewer.step_callback(meas.t))
        est.counts["colliding_replies"] = colliding
    else:
        est = track(
            rec,
            calibration=cal,
            method=args.method,
            progress=steps > 2000 and not args.quiet,
        )
    est.to_csv(out)
    msg = f"wrote {out}: {est.t.size} steps, method {args.method}"
    if args.mot:
        est.to_mot(args.mot)
        msg += f", and {args.mot}"
    kinds = ("gated", "saturated", "implausible", "colliding")
    gated = {k: v for k, v in est.counts.items() if k.startswith(kinds) and v}
    if gated:
        msg += f"; {gated}"
    print(msg)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from olearm.arm.spec import JOINT_NAMES
    from olearm.bench.tracking import BENCH_METHODS, run_bench

    if args.calibration:
        from olearm.bench import calibration as calibration_bench

        n = args.subjects or (2 if args.quick else 20)
        res = calibration_bench.run(
            n,
            args.session,
            progress=not args.json,
            subject_ids=range(args.first_subject, args.first_subject + n),
        )
    else:
        methods = tuple(args.methods.split(",")) if args.methods else BENCH_METHODS
        res = run_bench(
            quick=args.quick,
            progress=not args.json,
            methods=methods,
            fitted=not args.no_fitted,
            seed=args.seed,
        )
    text = json.dumps(res, indent=2)
    if args.output:
        from olearm._files import atomic_write_text

        atomic_write_text(args.output, text + "\n")
    if args.json:
        print(text)
    elif args.calibration:
        print(_calibration_table(res["calibration"]))  # type: ignore[arg-type]
    else:
        ds = res["datasets"]
        assert isinstance(ds, dict)
        print(_table({k: v["methods"] for k, v in ds.items()}, JOINT_NAMES))
    return 0


def _calibration_table(c: dict[str, Any]) -> str:
    lines = [
        f"session {c['session']!r}: {c['holds']} holds, {c['session_duration_s']:.0f} s; "
        f"{c['subjects']} subjects; fit {c['fit_time_s_mean']:.2f} s each",
        f"{'OLE joint':<16} {'held-out RMS':>12} {'worst':>7} {'<=1 deg':>8}"
        f" | between gestures: {'worst':>7} {'<=1 deg':>8}",
    ]
    for j, o in c["ole"].items():
        lines.append(
            f"{j:<16} {o['held_out_rms_deg_pooled']:>11.2f}° "
            f"{o['held_out_rms_deg_worst_subject']:>6.2f}° {o['subjects_within_1deg']:>8}"
            f" | {'':>18}{o['between_gestures_rms_deg_worst_subject']:>6.2f}°"
            f" {o['between_gestures_subjects_within_1deg']:>8}"
        )
    lines.append(f"{'module':<16} {'mount mean':>12} {'max':>7} {'<=1 deg':>8} {'bias max':>9}")
    for f, a in c["accel"].items():
        lines.append(
            f"{f:<16} {a['mounting_error_deg_mean']:>11.2f}° {a['mounting_error_deg_max']:>6.2f}° "
            f"{a['subjects_mounting_within_1deg']:>8} {a['bias_error_mg_max']:>6.1f} mg"
        )
    return "\n".join(lines)


def _load_calibration(path: str | None) -> SubjectCalibration | None:
    if not path:
        return None
    from olearm.calibration.subject import load_calibration

    return load_calibration(path)


def _cmd_calibrate(argv: list[str]) -> int:
    from olearm.cli.calibrate import main as calibrate_main

    return calibrate_main(argv)


def _cmd_stats(argv: list[str]) -> int:
    from olearm.cli.stats import main as stats_main

    return stats_main(argv)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="olearm", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="simulate, track with every method, print the accuracy table")
    d.add_argument("--seed", type=int, default=2009)
    d.add_argument("--out", help="also write the animated HTML and the figures into this folder")
    d.set_defaults(func=_cmd_demo)
    s = sub.add_parser("simulate", help="write a simulated recording (and its truth)")
    s.add_argument(
        "source",
        choices=["protocol", "ue_adl", "study"],
        help="one protocol trial, one real clip, or the whole §V study tracked into a folder",
    )
    s.add_argument("-o", "--output", required=True, help="recording CSV (study: folder) to write")
    s.add_argument("--subjects", type=int, default=5, help="study: subjects")
    s.add_argument("--trials", type=int, default=10, help="study: trials per subject")
    s.add_argument("--methods", default="ekf,smoother,paper", help="study: methods to track with")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--subject", type=int, default=1, help="protocol subject (1-based)")
    s.add_argument("--trial", type=int, default=1, help="protocol trial (1-based)")
    s.add_argument("--clip", default="ADL001DR1", help="ue_adl clip name")
    s.add_argument("--seed", type=int, default=2009)
    s.set_defaults(func=_cmd_simulate)
    t = sub.add_parser("track", help="recording CSV -> joint angles CSV")
    t.add_argument("recording")
    t.add_argument("-o", "--output", required=True, help="angles CSV to write")
    t.add_argument(
        "--method", default="ekf", choices=["ekf", "smoother", "fixed_lag", "paper", "ekf_naive"]
    )
    t.add_argument("--calibration", help="subject calibration JSON (olearm calibrate)")
    t.add_argument("--mot", help="also write an OpenSim .mot file")
    t.add_argument("--allow-truncated", action="store_true", help="drop a truncated last line")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.add_argument("--view", action="store_true", help="show the arm in meshcat as it is tracked")
    t.set_defaults(func=_cmd_track)
    b = sub.add_parser("bench", help="accuracy and speed benchmark")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--quick", action="store_true", help="tiny datasets (smoke test)")
    b.add_argument("-o", "--output", help="also write the JSON here")
    b.add_argument(
        "--methods", help="comma-separated subset of ekf,smoother,fixed_lag,paper,ekf_naive"
    )
    b.add_argument(
        "--no-fitted", action="store_true", help="skip tracking with fitted calibrations"
    )
    b.add_argument(
        "--seed", type=int, help="re-seed the simulated data (default: the reported seeds)"
    )
    b.add_argument(
        "--calibration",
        action="store_true",
        help="score calibration fits against simulated subjects instead of tracking",
    )
    b.add_argument("--subjects", type=int, help="subjects of --calibration (default 20)")
    b.add_argument(
        "--first-subject",
        type=int,
        default=0,
        help="--calibration: first subject id (ids first .. first + subjects - 1)",
    )
    b.add_argument(
        "--session", default="default", help="session plan of --calibration: default, thorough"
    )
    b.set_defaults(func=_cmd_bench)
    from olearm.cli.live import add_live_parser

    add_live_parser(sub)
    sub.add_parser("stats", help="the paper's statistics on a study folder", add_help=False)
    sub.add_parser("calibrate", help="fit a subject calibration from a session", add_help=False)
    sub.add_parser("view", help="show angles (CSV) in meshcat, or export HTML", add_help=False)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``olearm`` command."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list and args_list[0] == "bench":
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
    try:
        if args_list and args_list[0] == "stats":
            return _cmd_stats(args_list[1:])
        if args_list and args_list[0] == "calibrate":
            return _cmd_calibrate(args_list[1:])
        if args_list and args_list[0] == "view":
            from olearm.cli.view import main_view

            return main_view(args_list[1:])
        args = _parser().parse_args(args_list)
        return int(args.func(args))
    except OlearmError as exc:
        print(f"olearm: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
