"""The paper's §V report of a study (Table II, Fig. 9, ROM, validity) and ``olearm stats``.

A :class:`Study` holds, per subject, a list of trials, each an ``(n_samples, n_joints)`` array
of joint angles in radians. Two directory layouts load into it:

* the UE_ADL database (Mia Huang, San Francisco State University,
  github.com/MiaH-kin/UE_ADLdatabase, MIT licence): ``ROOT/ADLnnn/ADLnnn<task>R<r>angles.csv``,
  degrees, no time column, see :func:`load_ue_adl`;
* olearm estimates: ``DIR/<subject>/<trial>.csv`` with a header of joint names, optionally a
  ``t`` column in seconds, see :func:`load_estimates`.

:func:`report` computes the paper's Table II (ICC), Fig. 9 (repeatability) and ranges of
motion; :func:`format_report` prints them in degrees; ``olearm stats`` is
:func:`olearm.cli.stats.main` (re-exported here as :func:`main`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from olearm.errors import OlearmError
from olearm.stats.core import agreement, range_of_motion, reliability, repeatability
from olearm.stats.normalise import DEFAULT_N_POINTS
from olearm.stats.study_io import (
    UE_ADL_TASKS,
)
from olearm.stats.study_model import Study

__all__ = [
    "DEFAULT_ICC_FORM",
    "format_report",
    "format_validity",
    "report",
    "validity",
]

FloatArray = NDArray[np.float64]

DEFAULT_ICC_FORM = "2,1"
"""ICC form of the report (absolute agreement; see :func:`olearm.stats.reliability`)."""
_PAIR_TEXT = {"between": "2 random subjects", "within": "1 random subject"}


def _deg(x: Any) -> Any:
    return np.rad2deg(x)


def _icc_section(
    study: Study, blocks: list[FloatArray], form: str, n_repeats: int, seed: int, pairing: str
) -> dict[str, Any]:
    rel = reliability(blocks, n_repeats=n_repeats, form=form, seed=seed, pairing=pairing)
    per_joint = {}
    for k, joint in enumerate(study.joint_names):
        picks = [
            [
                [study.subjects[a], study.trial_names[a][ta]],
                [study.subjects[b], study.trial_names[b][tb]],
            ]
            for (a, ta), (b, tb) in rel.picks[k].tolist()
        ]
        per_joint[joint] = {
            "mean": float(rel.mean[k]),
            "sd": float(rel.sd[k]),
            "values": [float(v) for v in rel.values[k]],
            "picks": picks,
        }
    return {
        "form": form,
        "pairing": pairing,
        "n_repeats": n_repeats,
        "seed": seed,
        "per_joint": per_joint,
        "average": {"mean": rel.overall_mean, "sd": rel.overall_sd},
    }


def _repeatability_section(study: Study, blocks: list[FloatArray]) -> dict[str, Any]:
    rep = repeatability(blocks)
    joints = study.joint_names
    per_subject = {}
    for s, subject in enumerate(study.subjects):
        per_subject[subject] = {
            "range_deg": float(_deg(rep.subject_range[s])),
            "sd_deg": float(_deg(rep.subject_sd[s])),
            "per_joint": {
                j: {
                    "mean_deg": float(_deg(rep.trial_means[s, :, k].mean())),
                    "range_deg": float(_deg(rep.ranges[s, k])),
                    "sd_deg": float(_deg(rep.sds[s, k])),
                }
                for k, j in enumerate(joints)
            },
        }
    return {
        "sd_ddof": rep.ddof,
        "per_subject": per_subject,
        "per_joint": {
            j: {
                "range_deg": float(_deg(rep.joint_range[k])),
                "sd_deg": float(_deg(rep.joint_sd[k])),
            }
            for k, j in enumerate(joints)
        },
        "average_range_deg": float(_deg(rep.average_range)),
        "average_sd_deg": float(_deg(rep.average_sd)),
    }


def _rom_section(study: Study) -> dict[str, Any]:
    per_trial = {
        subject: {
            name: dict(zip(study.joint_names, _deg(range_of_motion(x)).tolist(), strict=True))
            for name, x in zip(study.trial_names[s], study.trials[s], strict=True)
        }
        for s, subject in enumerate(study.subjects)
    }
    all_rom = _deg(np.stack([range_of_motion(x) for tr in study.trials for x in tr]))
    ddof = 1 if all_rom.shape[0] > 1 else 0
    per_joint = {
        j: {
            "mean_deg": float(all_rom[:, k].mean()),
            "sd_deg": float(all_rom[:, k].std(ddof=ddof)),
            "min_deg": float(all_rom[:, k].min()),
            "max_deg": float(all_rom[:, k].max()),
        }
        for k, j in enumerate(study.joint_names)
    }
    return {"per_joint": per_joint, "per_trial_deg": per_trial}


def report(
    study: Study,
    seed: int = 0,
    *,
    n_points: int = DEFAULT_N_POINTS,
    n_repeats: int = 20,
    form: str = DEFAULT_ICC_FORM,
    pairing: str = "between",
) -> dict[str, Any]:
    """The paper's §V statistics of a study, as a JSON-ready dict (angles in degrees).

    Keys: ``source``, ``layout``, ``task``, ``task_name``, ``subjects``, ``n_trials``,
    ``joints``, ``sample_rate_hz``, ``n_points``; ``icc`` (Table II: per joint mean, SD, the
    ``n_repeats`` values and the (subject, trial) pairs drawn; ``average``); ``repeatability``
    (Fig. 9: per subject range and SD averaged over joints, per joint values, averages; all
    ``*_deg``); ``rom`` (range of motion of each raw trial and per-joint mean, SD, min, max
    over all trials, ``*_deg``).

    Args:
        study: the study; every subject needs the same number (>= 2) of trials and at least
            two subjects are needed.
        seed: seed of the ICC draws.
        n_points: samples per time-normalised trial.
        n_repeats: ICC draws per joint.
        form: ICC form (default :data:`DEFAULT_ICC_FORM`).
        pairing: "between" subjects (the paper) or "within" a subject, see
            :func:`olearm.stats.reliability`.

    Returns:
        the report dict.

    Raises:
        OlearmError: unequal trial counts, fewer than 2 subjects, undefined ICC, bad arguments.
    """
    blocks = study.blocks(n_points)
    return {
        "source": study.source,
        "layout": study.layout,
        "task": study.task,
        "task_name": UE_ADL_TASKS.get(study.task or ""),
        "subjects": list(study.subjects),
        "n_trials": list(study.n_trials),
        "joints": list(study.joint_names),
        "sample_rate_hz": study.sample_rate_hz,
        "n_points": n_points,
        "icc": _icc_section(study, blocks, form, n_repeats, seed, pairing),
        "repeatability": _repeatability_section(study, blocks),
        "rom": _rom_section(study),
    }


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    cells = [list(header), *[list(r) for r in rows]]
    widths = [max(len(r[c]) for r in cells) for c in range(len(header))]
    lines = []
    for r in cells:
        first = r[0].ljust(widths[0])
        rest = [v.rjust(w) for v, w in zip(r[1:], widths[1:], strict=True)]
        lines.append("  ".join([first, *rest]).rstrip())
    lines.insert(1, "-" * len(lines[0]))
    return lines


def _title(d: dict[str, Any]) -> str:
    what = d["layout"]
    if d.get("task"):
        what += f", task {d['task']} ({d['task_name']})"
    counts = sorted(set(d["n_trials"]))
    trials = f"{counts[0]} trials each" if len(counts) == 1 else f"trials {counts}"
    rate = d["sample_rate_hz"]
    rate_s = f"{rate:g} Hz" if rate is not None else "rate unknown"
    return (
        f"Study {d['source']} ({what}): {len(d['subjects'])} subjects, {trials}, "
        f"{len(d['joints'])} joints, {rate_s}; trials time-normalised to {d['n_points']} points"
    )


def validity(study: Study, reference: Study) -> dict[str, Any]:
    """Agreement of a study's angles with a reference study of the same trials.

    Trials are matched by subject and trial name and must have the same number of samples
    (e.g. olearm estimates against the simulator's truth, or against optical mocap resampled
    to the estimate's times). Statistics pool all samples of all trials, per joint.

    Args:
        study: the estimates.
        reference: the reference (same joints, subjects, trials, lengths).

    Returns:
        ``{"joints": [...], "<joint>": {"r", "rmse_deg", "bias_deg", "loa_low_deg",
        "loa_high_deg"}, "n_samples": int}``.

    Raises:
        OlearmError: trials or joints that do not match.
    """
    ref_joints = list(reference.joint_names)
    missing = [j for j in study.joint_names if j not in ref_joints]
    if missing:
        raise OlearmError(f"reference lacks joints {missing}")
    ref_index = {
        (s, n): trial
        for s, names, trials in zip(
            reference.subjects, reference.trial_names, reference.trials, strict=True
        )
        for n, trial in zip(names, trials, strict=True)
    }
    est_rows, ref_rows = [], []
    for s, names, trials in zip(study.subjects, study.trial_names, study.trials, strict=True):
        for n, trial in zip(names, trials, strict=True):
            ref = ref_index.get((s, n))
            if ref is None:
                raise OlearmError(f"reference has no trial {s}/{n}")
            if ref.shape[0] != trial.shape[0]:
                raise OlearmError(
                    f"trial {s}/{n}: {trial.shape[0]} samples but the reference has {ref.shape[0]}"
                )
            est_rows.append(trial)
            ref_rows.append(ref[:, [ref_joints.index(j) for j in study.joint_names]])
    ag = agreement(np.concatenate(est_rows), np.concatenate(ref_rows))
    out: dict[str, Any] = {"joints": list(study.joint_names), "n_samples": int(ag.n_samples)}
    for k, j in enumerate(study.joint_names):
        out[j] = {
            "r": float(ag.r[k]),
            "rmse_deg": float(_deg(ag.rmse[k])),
            "bias_deg": float(_deg(ag.bias[k])),
            "loa_low_deg": float(_deg(ag.loa_low[k])),
            "loa_high_deg": float(_deg(ag.loa_high[k])),
        }
    return out


def format_validity(v: dict[str, Any]) -> str:
    """Text table of a :func:`validity` dict."""
    lines = ["Validity against the reference (all samples pooled)", ""]
    lines.append(f"{'joint':<20}{'r':>8}{'RMSE':>9}{'bias':>9}{'LoA low':>9}{'LoA high':>9}")
    for j in v["joints"]:
        e = v[j]
        lines.append(
            f"{j:<20}{e['r']:>8.3f}{e['rmse_deg']:>9.2f}{e['bias_deg']:>9.2f}"
            f"{e['loa_low_deg']:>9.2f}{e['loa_high_deg']:>9.2f}"
        )
    lines.append("(degrees; LoA: Bland-Altman 95 % limits of agreement)")
    return "\n".join(lines) + "\n"


def format_report(d: dict[str, Any]) -> str:
    """Text tables of a :func:`report` dict (angles in degrees, ICC dimensionless).

    Args:
        d: the dict returned by :func:`report` (or parsed from its JSON).

    Returns:
        multi-line text: Table II analogue, Fig. 9 analogue, repeatability per joint, ROM.
    """
    icc_d, rep, rom = d["icc"], d["repeatability"], d["rom"]
    out = [_title(d), ""]
    out.append(
        f"Table II analogue: ICC({icc_d['form']}) of 2 random trials of "
        f"{_PAIR_TEXT[icc_d.get('pairing', 'between')]}, "
        f"{icc_d['n_repeats']} draws per joint (seed {icc_d['seed']}); mean and SD over draws"
    )
    rows = [[j, f"{v['mean']:.3f}", f"{v['sd']:.3f}"] for j, v in icc_d["per_joint"].items()]
    rows.append(["average", f"{icc_d['average']['mean']:.3f}", f"{icc_d['average']['sd']:.3f}"])
    out += _table(["joint", "ICC mean", "ICC SD"], rows)
    out += ["", "Fig. 9 analogue: range and SD of the trial means, mean over joints (deg)"]
    rows = [
        [s, f"{v['range_deg']:.3f}", f"{v['sd_deg']:.3f}"] for s, v in rep["per_subject"].items()
    ]
    rows.append(["average", f"{rep['average_range_deg']:.3f}", f"{rep['average_sd_deg']:.3f}"])
    out += _table(["subject", "range", "SD"], rows)
    out += ["", "Repeatability per joint, mean over subjects (deg)"]
    rows = [[j, f"{v['range_deg']:.3f}", f"{v['sd_deg']:.3f}"] for j, v in rep["per_joint"].items()]
    out += _table(["joint", "range", "SD"], rows)
    out += ["", "Range of motion per trial, over all trials (deg)"]
    rows = [
        [
            j,
            f"{v['mean_deg']:.1f}",
            f"{v['sd_deg']:.1f}",
            f"{v['min_deg']:.1f}",
            f"{v['max_deg']:.1f}",
        ]
        for j, v in rom["per_joint"].items()
    ]
    out += _table(["joint", "mean", "SD", "min", "max"], rows)
    return "\n".join(out) + "\n"
