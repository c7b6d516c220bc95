"""The study data model: joint-angle trials by subject, validated and read-only (loaders in
:mod:`olearm.stats.study_io`, which re-exports :class:`Study`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from olearm.errors import OlearmError, ShapeError
from olearm.stats.normalise import DEFAULT_N_POINTS, stack_trials

__all__ = ["Study"]

FloatArray = NDArray[np.float64]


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
