"""Studies: joint-angle time series by subject and trial, their loaders and the §V report.

A :class:`Study` holds, per subject, a list of trials, each an ``(n_samples, n_joints)`` array
of joint angles in radians. Two directory layouts load into it:

* the UE_ADL database (Mia Huang, San Francisco State University,
  github.com/MiaH-kin/UE_ADLdatabase, MIT licence): ``ROOT/ADLnnn/ADLnnn<task>R<r>angles.csv``,
  degrees, no time column, see :func:`load_ue_adl`;
* olearm estimates: ``DIR/<subject>/<trial>.csv`` with a header of joint names, optionally a
  ``t`` column in seconds, see :func:`load_estimates`.

:func:`report` computes the paper's Table II (ICC), Fig. 9 (repeatability) and ranges of
motion; :func:`format_report` prints them in degrees and :func:`main` is ``olearm stats``.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from olearm.arm_urdf import JOINT_NAMES as ARM_JOINT_NAMES
from olearm.errors import FormatError, OlearmError, ShapeError, UnknownNameError
from olearm.stats import (
    DEFAULT_N_POINTS,
    ICC_FORMS,
    PAIRINGS,
    agreement,
    range_of_motion,
    reliability,
    repeatability,
    stack_trials,
)

__all__ = [
    "DEFAULT_ICC_FORM",
    "JOINT_NAMES",
    "UE_ADL_COLUMNS",
    "UE_ADL_RATE_HZ",
    "UE_ADL_TASKS",
    "Study",
    "format_report",
    "format_validity",
    "load_estimates",
    "load_study",
    "load_ue_adl",
    "main",
    "report",
    "validity",
]

FloatArray = NDArray[np.float64]

JOINT_NAMES = ARM_JOINT_NAMES
"""olearm's seven arm joints, in kinematic order."""

UE_ADL_COLUMNS = {
    "Shoulder horiz abd-adduction": "shoulder_plane",
    "Shoulder flexion-extension": "shoulder_elevation",
    "Shoulder internal-external rotation": "shoulder_rotation",
    "elbow flexion-extension": "elbow_flexion",
    "forearm pronation-supination": "forearm_pronation",
    "wrist flexion-extension": "wrist_flexion",
    "wrist radial-ulnar deviation": "wrist_deviation",
}
"""UE_ADL angle-file columns and the olearm joint each is named after.

The upstream Euler sequences and signs are undocumented and differ from olearm's kinematic
model, so this is an approximate correspondence for naming only, not a conversion.
"""

UE_ADL_TASKS = {
    "D": "drinking",
    "C": "combing hair",
    "F": "reaching forward",
    "A": "reaching across",
}
"""UE_ADL task letters."""

UE_ADL_RATE_HZ = 100.0
"""Sample rate of the upstream UE_ADL angle files, Hz."""

DEFAULT_ICC_FORM = "2,1"
"""ICC form of the report (absolute agreement; see :func:`olearm.stats.reliability`)."""

_SUBJECT_RE = re.compile(r"ADL\d{3}")
_UE_ADL_FILE_RE = re.compile(r"ADL\d{3}[A-Z]R\d+angles\.csv")
_UNIT_SUFFIXES = {"_deg": True, "_rad": False}
_PAIR_TEXT = {"between": "2 random subjects", "within": "1 random subject"}


def _frozen(x: ArrayLike) -> FloatArray:
    arr = np.array(x, dtype=np.float64)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Study:
    """Joint-angle time series organised by subject and trial.

    Attributes:
        subjects: subject identifiers, unique.
        trial_names: per subject, the names of its trials.
        trials: per subject, its trials, each ``(n_samples, n_joints)`` joint angles in rad
            (read-only arrays). Trials may differ in length.
        joint_names: names of the ``n_joints`` columns.
        sample_rate_hz: nominal sample rate in Hz, or None if unknown.
        times: None, or per subject and trial the ``(n_samples,)`` sample times in s (an
            entry may be None when that trial has no time column).
        layout: where the study came from: "ue_adl", "estimates" or "custom".
        task: UE_ADL task letter, or None.
        source: path the study was loaded from, or "".
    """

    subjects: tuple[str, ...]
    trial_names: tuple[tuple[str, ...], ...]
    trials: tuple[tuple[FloatArray, ...], ...]
    joint_names: tuple[str, ...]
    sample_rate_hz: float | None = None
    times: tuple[tuple[FloatArray | None, ...], ...] | None = None
    layout: str = "custom"
    task: str | None = None
    source: str = ""

    def __post_init__(self) -> None:
        subjects = tuple(str(s) for s in self.subjects)
        if not subjects:
            raise OlearmError("study: no subjects")
        if len(set(subjects)) != len(subjects):
            raise OlearmError(f"study: duplicate subject names in {list(subjects)}")
        if len(self.trials) != len(subjects) or len(self.trial_names) != len(subjects):
            raise OlearmError(
                f"study: {len(subjects)} subjects but {len(self.trials)} trial lists and "
                f"{len(self.trial_names)} trial-name lists"
            )
        joints = tuple(str(j) for j in self.joint_names)
        trials = tuple(
            self._subject_trials(s, tr, len(joints))
            for s, tr in zip(subjects, self.trials, strict=True)
        )
        names = tuple(tuple(str(n) for n in tn) for tn in self.trial_names)
        for s, tr, tn in zip(subjects, trials, names, strict=True):
            if len(tn) != len(tr):
                raise OlearmError(f"study: subject {s} has {len(tr)} trials, {len(tn)} names")
        if self.sample_rate_hz is not None and not self.sample_rate_hz > 0:
            raise OlearmError(f"study: sample_rate_hz must be > 0, got {self.sample_rate_hz}")
        object.__setattr__(self, "subjects", subjects)
        object.__setattr__(self, "joint_names", joints)
        object.__setattr__(self, "trials", trials)
        object.__setattr__(self, "trial_names", names)
        object.__setattr__(self, "times", self._checked_times(trials))

    @staticmethod
    def _subject_trials(
        subject: str, trials: Sequence[ArrayLike], n_joints: int
    ) -> tuple[FloatArray, ...]:
        if len(trials) == 0:
            raise OlearmError(f"study: subject {subject} has no trials")
        out = []
        for j, x in enumerate(trials):
            arr = _frozen(x)
            if arr.ndim != 2 or arr.shape[1] != n_joints or arr.shape[0] < 2:
                raise ShapeError(
                    f"study trial {subject}[{j}]", f"(n_samples >= 2, {n_joints})", arr.shape
                )
            if not np.all(np.isfinite(arr)):
                raise OlearmError(f"study trial {subject}[{j}]: non-finite values")
            out.append(arr)
        return tuple(out)

    def _checked_times(
        self, trials: tuple[tuple[FloatArray, ...], ...]
    ) -> tuple[tuple[FloatArray | None, ...], ...] | None:
        if self.times is None:
            return None
        if len(self.times) != len(trials):
            raise OlearmError("study: times must have one entry per subject")
        out = []
        for s, (tt, tr) in enumerate(zip(self.times, trials, strict=True)):
            if len(tt) != len(tr):
                raise OlearmError(f"study: times of subject {self.subjects[s]} do not match")
            row: list[FloatArray | None] = []
            for t, x in zip(tt, tr, strict=True):
                if t is None:
                    row.append(None)
                    continue
                ta = _frozen(t)
                if ta.shape != (x.shape[0],):
                    raise ShapeError("study times", f"({x.shape[0]},)", ta.shape)
                row.append(ta)
            out.append(tuple(row))
        return tuple(out)

    @property
    def n_subjects(self) -> int:
        """Number of subjects."""
        return len(self.subjects)

    @property
    def n_joints(self) -> int:
        """Number of joints (columns of every trial)."""
        return len(self.joint_names)

    @property
    def n_trials(self) -> tuple[int, ...]:
        """Number of trials of each subject."""
        return tuple(len(t) for t in self.trials)

    def blocks(self, n_points: int = DEFAULT_N_POINTS) -> list[FloatArray]:
        """Time-normalised blocks, one per subject, for :mod:`olearm.stats`.

        Args:
            n_points: samples per normalised trial.

        Returns:
            per subject an ``(n_trials, n_points, n_joints)`` array in rad.
        """
        out = []
        for s, trials in enumerate(self.trials):
            times = None if self.times is None else self.times[s]
            out.append(stack_trials(trials, n_points, times))
        return out


def _read_table(path: Path) -> tuple[list[str], list[tuple[int, list[str]]]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(f"cannot read ({exc})", source=str(path)) from exc
    rows = [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines())) if r]
    if not rows:
        raise FormatError("empty file", source=str(path))
    header = [h.strip() for h in rows[0][1]]
    body = rows[1:]
    if not body:
        raise FormatError("no data rows after the header", source=str(path))
    if len(body) < 2:
        raise FormatError("a trial needs at least 2 data rows, got 1", source=str(path))
    for line, row in body:
        if len(row) != len(header):
            raise FormatError(
                f"{len(row)} fields, the header has {len(header)}", source=str(path), line=line
            )
    return header, body


def _columns(
    path: Path, header: list[str], body: list[tuple[int, list[str]]], idx: Sequence[int]
) -> FloatArray:
    out = np.empty((len(body), len(idx)))
    for r, (line, row) in enumerate(body):
        for c, j in enumerate(idx):
            try:
                out[r, c] = float(row[j])
            except ValueError:
                raise FormatError(
                    f"not a number: {row[j]!r}", source=str(path), line=line, field=header[j]
                ) from None
            if not np.isfinite(out[r, c]):
                raise FormatError(
                    f"missing value {row[j]!r}", source=str(path), line=line, field=header[j]
                )
    return out


def _natural_key(name: str) -> list[Any]:
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", name)]


def _check_dir(root: str | Path) -> Path:
    path = Path(root)
    if not path.is_dir():
        raise OlearmError(f"{path}: not a directory")
    return path


def _ue_adl_subjects(root: Path) -> list[Path]:
    return sorted(d for d in root.iterdir() if d.is_dir() and _SUBJECT_RE.fullmatch(d.name))


def load_ue_adl(root: str | Path, task: str = "D", sample_rate_hz: float = UE_ADL_RATE_HZ) -> Study:
    """Load the UE_ADL authors' joint-angle files of one task.

    Reads ``ROOT/ADLnnn/ADLnnn<task>R<r>angles.csv`` for every subject folder ``ADLnnn``
    and every repetition ``r`` found (ordered by ``r``). Only the seven joint columns of
    :data:`UE_ADL_COLUMNS` are used (not finger velocity or scapula); the files' degrees
    are converted to radians. Works on the full upstream files and on the decimated copy in
    ``tests/data/ue_adl_small`` (20 Hz: pass ``sample_rate_hz=20``).

    Args:
        root: folder holding the ``ADLnnn`` subject folders.
        task: "D" drinking, "C" combing hair, "F" reaching forward, "A" reaching across.
        sample_rate_hz: sample rate of the files (100 Hz upstream; not in the files).

    Returns:
        :class:`Study` with ``layout="ue_adl"`` and :data:`JOINT_NAMES`.

    Raises:
        UnknownNameError: unknown task.
        OlearmError: no subject folders, a subject without trials of the task.
        FormatError: a file lacks a joint column, has ragged rows or missing values.
    """
    path = _check_dir(root)
    key = task.upper()
    if key not in UE_ADL_TASKS:
        raise UnknownNameError("task", task, tuple(UE_ADL_TASKS))
    subject_dirs = _ue_adl_subjects(path)
    if not subject_dirs:
        raise OlearmError(f"{path}: no ADLnnn subject folders")
    subjects, names, trials = [], [], []
    for d in subject_dirs:
        pattern = re.compile(rf"{d.name}{key}R(\d+)angles\.csv")
        found = sorted(
            (int(m.group(1)), f) for f in d.iterdir() if (m := pattern.fullmatch(f.name))
        )
        if not found:
            raise OlearmError(f"{d}: no trials of task {key} ({d.name}{key}R<r>angles.csv)")
        subjects.append(d.name)
        names.append([f"{key}R{r}" for r, _ in found])
        trials.append([np.deg2rad(_read_ue_adl_file(f)) for _, f in found])
    return Study(
        subjects=tuple(subjects),
        trial_names=tuple(tuple(n) for n in names),
        trials=tuple(tuple(t) for t in trials),
        joint_names=JOINT_NAMES,
        sample_rate_hz=sample_rate_hz,
        layout="ue_adl",
        task=key,
        source=str(path),
    )


def _read_ue_adl_file(path: Path) -> FloatArray:
    header, body = _read_table(path)
    missing = [c for c in UE_ADL_COLUMNS if c not in header]
    if missing:
        raise FormatError(f"missing column(s) {missing}", source=str(path))
    return _columns(path, header, body, [header.index(c) for c in UE_ADL_COLUMNS])


def _estimate_columns(path: Path, header: list[str]) -> tuple[list[str], list[bool], int | None]:
    joints: list[str] = []
    in_deg: list[bool] = []
    t_col = None
    for name in header:
        if name == "t":
            t_col = header.index(name)
            continue
        base, deg = name, False
        for suffix, is_deg in _UNIT_SUFFIXES.items():
            if name.endswith(suffix) and len(name) > len(suffix):
                base, deg = name[: -len(suffix)], is_deg
        if not base or base in joints:
            raise FormatError(f"empty or duplicate joint column {name!r}", source=str(path))
        joints.append(base)
        in_deg.append(deg)
    if not joints:
        raise FormatError("no joint columns", source=str(path))
    return joints, in_deg, t_col


def _read_estimate_file(path: Path) -> tuple[list[str], FloatArray, FloatArray | None]:
    header, body = _read_table(path)
    joints, in_deg, t_col = _estimate_columns(path, header)
    idx = [i for i, h in enumerate(header) if i != t_col]
    keep = [k for k, j in enumerate(joints) if not j.endswith("_sd")]
    values = _columns(path, header, body, [idx[k] for k in keep])
    joints = [joints[k] for k in keep]
    in_deg = [in_deg[k] for k in keep]
    values[:, in_deg] = np.deg2rad(values[:, in_deg])
    if t_col is None:
        return joints, values, None
    t = _columns(path, header, body, [t_col])[:, 0]
    if np.any(np.diff(t) <= 0):
        raise FormatError("times must be strictly increasing", source=str(path), field="t")
    return joints, values, t


def load_estimates(root: str | Path, sample_rate_hz: float | None = None) -> Study:
    """Load joint-angle estimates laid out as ``DIR/<subject>/<trial>.csv``.

    Each CSV has a header row. A column ``t`` holds sample times in s (optional); every other
    column is a joint: ``<joint>_deg`` in degrees, ``<joint>_rad`` or ``<joint>`` in radians;
    uncertainty columns ``<joint>_sd_deg`` / ``<joint>_sd_rad`` are ignored. This reads
    olearm's estimate export (``t,shoulder_plane_deg,...,shoulder_plane_sd_deg,...``).
    Subjects are the sub-folders holding at least one ``.csv`` (others are ignored), sorted by
    name; trials are their ``.csv`` files in natural order (``trial2`` before ``trial10``).
    Every trial must have the same joints (column order may differ).

    Args:
        root: the estimates folder.
        sample_rate_hz: nominal sample rate in Hz; None takes the median over trials of
            ``(n - 1) / (t[-1] - t[0])`` when trials have ``t`` columns, else leaves it unknown.

    Returns:
        :class:`Study` with ``layout="estimates"``.

    Raises:
        OlearmError: no subject folders with CSV files.
        FormatError: bad headers, missing values, unequal joint sets, decreasing ``t``.
    """
    path = _check_dir(root)
    subject_dirs = sorted(
        d
        for d in path.iterdir()
        if d.is_dir() and not d.name.startswith(".") and any(d.glob("*.csv"))
    )
    if not subject_dirs:
        raise OlearmError(f"{path}: no <subject>/<trial>.csv folders (and no ADLnnn folders)")
    joints: list[str] | None = None
    subjects, names, trials, times = [], [], [], []
    rates = []
    for d in subject_dirs:
        files = sorted(d.glob("*.csv"), key=lambda f: _natural_key(f.name))
        s_trials, s_times = [], []
        for f in files:
            cols, values, t = _read_estimate_file(f)
            if joints is None:
                joints = cols
            elif set(cols) != set(joints):
                raise FormatError(
                    f"joints {sorted(cols)} differ from {sorted(joints)} of the first trial",
                    source=str(f),
                )
            s_trials.append(values[:, [cols.index(j) for j in joints]])
            s_times.append(t)
            if t is not None:
                rates.append((len(t) - 1) / (t[-1] - t[0]))
        subjects.append(d.name)
        names.append(tuple(f.stem for f in files))
        trials.append(tuple(s_trials))
        times.append(tuple(s_times))
    if sample_rate_hz is None and rates:
        sample_rate_hz = float(np.median(rates))
    return Study(
        subjects=tuple(subjects),
        trial_names=tuple(names),
        trials=tuple(trials),
        joint_names=tuple(joints or ()),
        sample_rate_hz=sample_rate_hz,
        times=tuple(times) if rates else None,
        layout="estimates",
        source=str(path),
    )


def _is_ue_adl(path: Path) -> bool:
    return any(
        any(_UE_ADL_FILE_RE.fullmatch(f.name) for f in d.iterdir()) for d in _ue_adl_subjects(path)
    )


def load_study(path: str | Path, task: str = "D", sample_rate_hz: float | None = None) -> Study:
    """Load a study folder, detecting its layout.

    A folder with ``ADLnnn`` sub-folders holding ``ADLnnn<task>R<r>angles.csv`` files is read
    by :func:`load_ue_adl`; anything else by :func:`load_estimates` (``task`` is then ignored).

    Args:
        path: study folder.
        task: UE_ADL task letter (UE_ADL layout only).
        sample_rate_hz: sample rate override in Hz; None uses the layout's default.

    Returns:
        the loaded :class:`Study`.

    Raises:
        OlearmError: see the two loaders.
    """
    root = _check_dir(path)
    if _is_ue_adl(root):
        rate = UE_ADL_RATE_HZ if sample_rate_hz is None else sample_rate_hz
        return load_ue_adl(root, task, rate)
    return load_estimates(root, sample_rate_hz)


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


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="olearm stats",
        description="Repeatability (Fig. 9), reliability (Table II ICC) and range of motion "
        "of a study folder (UE_ADL root or DIR/<subject>/<trial>.csv estimates).",
    )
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
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``olearm stats DIR [--json] [--task D] [--seed N] [--form F] [--points N] ...``.

    Args:
        argv: arguments without the program name; None reads ``sys.argv[1:]``.

    Returns:
        0 on success, 2 on an :class:`~olearm.errors.OlearmError` (message on stderr) or a
        usage error.
    """
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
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
    except OlearmError as exc:
        print(f"olearm stats: error: {exc}", file=sys.stderr)
        return 2
    text = json.dumps(d, indent=2) if args.json else format_report(d)
    if not args.json and "validity" in d:
        text += "\n" + format_validity(d["validity"])
    print(text, end="\n" if args.json else "")
    return 0
