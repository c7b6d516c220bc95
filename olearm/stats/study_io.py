"""Studies: joint-angle time series by subject and trial, and their loaders.

A :class:`~olearm.stats.study_model.Study` (re-exported here) holds, per subject, a list of trials,
each an ``(n_samples, n_joints)`` array of joint angles in radians. Two directory layouts load
into it:

* the UE_ADL database (Mia Huang, San Francisco State University,
  github.com/MiaH-kin/UE_ADLdatabase, MIT licence): ``ROOT/ADLnnn/ADLnnn<task>R<r>angles.csv``,
  degrees, no time column, see :func:`load_ue_adl`;
* olearm estimates: ``DIR/<subject>/<trial>.csv`` with a header of joint names, optionally a
  ``t`` column in seconds, see :func:`load_estimates`.

:mod:`olearm.stats.study` (which re-exports all of this) computes the §V report.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from olearm.arm.spec import JOINT_NAMES
from olearm.errors import FormatError, OlearmError, UnknownNameError
from olearm.estimation.angles import read_angles_csv
from olearm.stats.study_model import Study

__all__ = [
    "UE_ADL_COLUMNS",
    "UE_ADL_RATE_HZ",
    "UE_ADL_TASKS",
    "load_estimates",
    "load_study",
    "load_ue_adl",
]

FloatArray = NDArray[np.float64]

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


_SUBJECT_RE = re.compile(r"ADL\d{3}")
_UE_ADL_FILE_RE = re.compile(r"ADL\d{3}[A-Z]R\d+angles\.csv")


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


def _read_estimate_file(path: Path) -> tuple[list[str], FloatArray, FloatArray | None]:
    table = read_angles_csv(path)
    if table.q.shape[0] < 2:
        raise FormatError("a trial needs at least 2 data rows, got 1", source=str(path))
    return list(table.joint_names), table.q, table.t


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
