"""Motion: joint angles over time, the one input type of the viewer and the plots.

Everything that carries joint angles over time converts to a :class:`Motion` with
:func:`as_motion`: an :class:`~olearm.estimation.Estimate`, a
:class:`~olearm.simulation.trajectory.JointTrajectory`, a simulation's
:class:`~olearm.simulation.synth.Truth` or the whole :class:`~olearm.simulation.synth.Simulation`.
:func:`read_motion_csv` reads the angle CSVs that ``olearm track`` (``Estimate.to_csv``)
and ``olearm simulate`` (``*.truth.csv``) write. Angles are radians inside, degrees in
the files.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from olearm.errors import FormatError, OlearmError, ShapeError, UnknownNameError
from olearm.estimation.angles import read_angles_csv

__all__ = ["Motion", "as_motion", "read_motion_csv"]


@dataclass(frozen=True)
class Motion:
    """Joint angles sampled over time.

    Attributes:
        t: sample times [s], (n,), strictly increasing.
        q: joint angles [rad], (n, nj).
        joint_names: names of the nj joints, in the column order of ``q``.
        q_sd: standard deviations of ``q`` [rad], (n, nj), NaN where unknown; or None.
        label: what the motion is ("ekf", "truth", a file name, ...).

    Raises:
        ShapeError: ``t``, ``q`` or ``q_sd`` have inconsistent shapes.
        OlearmError: no samples, non-finite times or angles, times not increasing,
            repeated joint names.
    """

    t: np.ndarray
    q: np.ndarray
    joint_names: tuple[str, ...]
    q_sd: np.ndarray | None = None
    label: str = ""

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        q = np.asarray(self.q, dtype=float)
        names = tuple(str(j) for j in self.joint_names)
        what = f"motion '{self.label}'" if self.label else "motion"
        if t.ndim != 1 or t.size == 0:
            raise ShapeError(f"{what} t", "(n,) with n >= 1", t.shape)
        if q.shape != (t.size, len(names)):
            raise ShapeError(f"{what} q", f"({t.size}, {len(names)})", q.shape)
        if len(set(names)) != len(names):
            raise OlearmError(f"{what}: repeated joint names in {names}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise OlearmError(f"{what}: times must be finite and strictly increasing")
        bad = ~np.isfinite(q)
        if bad.any():
            cols = sorted({names[k] for k in np.flatnonzero(bad.any(axis=0))})
            raise OlearmError(f"{what}: {int(bad.sum())} non-finite angle(s) in joints {cols}")
        sd = None
        if self.q_sd is not None:
            sd = np.asarray(self.q_sd, dtype=float)
            if sd.shape != q.shape:
                raise ShapeError(f"{what} q_sd", str(q.shape), sd.shape)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "joint_names", names)
        object.__setattr__(self, "q_sd", sd)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample [s]."""
        return float(self.t[-1] - self.t[0])

    @property
    def has_sd(self) -> bool:
        """Whether any standard deviation is known."""
        return self.q_sd is not None and bool(np.isfinite(self.q_sd).any())

    def select(self, joints: Sequence[str]) -> Motion:
        """The motion of some joints, in the given order.

        Args:
            joints: joint names.

        Returns:
            A motion with exactly these joints.

        Raises:
            UnknownNameError: a joint this motion does not have.
        """
        idx = []
        for j in joints:
            if j not in self.joint_names:
                raise UnknownNameError("joint", j, self.joint_names)
            idx.append(self.joint_names.index(j))
        sd = None if self.q_sd is None else self.q_sd[:, idx]
        return Motion(self.t, self.q[:, idx], tuple(joints), sd, self.label)

    def for_joints(self, joints: Sequence[str]) -> Motion:
        """Reorder to a model's joints, requiring exactly that set.

        Args:
            joints: the model's joint names (e.g. ``ArmModel.joint_names``).

        Returns:
            The motion with columns in the order of ``joints``.

        Raises:
            UnknownNameError: the motion has a joint the model does not know.
            OlearmError: the motion lacks some of the model's joints.
        """
        for j in self.joint_names:
            if j not in joints:
                raise UnknownNameError("joint", j, list(joints))
        missing = [j for j in joints if j not in self.joint_names]
        if missing:
            what = f"motion '{self.label}'" if self.label else "motion"
            raise OlearmError(f"{what} lacks joints {missing} of the model")
        return self.select(joints)

    def at(self, t: np.ndarray) -> np.ndarray:
        """Angles linearly interpolated at times t, held constant outside the samples.

        Args:
            t: query times [s], (m,).

        Returns:
            Angles [rad], (m, nj).
        """
        tq = np.asarray(t, dtype=float)
        if self.t.size == 1:
            return np.repeat(self.q, tq.size, axis=0)
        return np.column_stack(
            [np.interp(tq, self.t, self.q[:, k]) for k in range(self.q.shape[1])]
        )


def as_motion(obj: object, label: str | None = None) -> Motion:
    """Convert anything that carries joint angles over time to a :class:`Motion`.

    Args:
        obj: a Motion, an Estimate (``t``, ``q``, ``q_sd``, ``joint_names``, ``method``),
            a JointTrajectory (``t``, ``q``, ``joint_names``), a Truth (``traj``) or a
            Simulation (``truth.traj``).
        label: label of the result; by default the estimate's method, "truth" for a
            trajectory.

    Returns:
        The motion.

    Raises:
        OlearmError: obj is none of these, or its arrays are inconsistent.
    """
    if isinstance(obj, Motion):
        return obj if label is None else Motion(obj.t, obj.q, obj.joint_names, obj.q_sd, label)
    truth = getattr(obj, "truth", None)
    if truth is not None and hasattr(truth, "traj"):
        obj = truth
    traj = getattr(obj, "traj", None)
    if traj is not None and hasattr(traj, "q"):
        obj = traj
    if not all(hasattr(obj, a) for a in ("t", "q", "joint_names")):
        raise OlearmError(
            f"cannot use a {type(obj).__name__} as joint motion: need t, q and joint_names "
            "(an Estimate, JointTrajectory, Truth, Simulation or Motion)"
        )
    method = getattr(obj, "method", None)
    default = str(method) if method is not None else "truth"
    return Motion(
        np.asarray(obj.t),  # type: ignore[attr-defined]
        np.asarray(obj.q),  # type: ignore[attr-defined]
        tuple(obj.joint_names),  # type: ignore[attr-defined]
        None if getattr(obj, "q_sd", None) is None else np.asarray(obj.q_sd),  # type: ignore[attr-defined]
        default if label is None else label,
    )


def read_motion_csv(path: str | Path, label: str | None = None) -> Motion:
    """Read a joint-angle CSV (:mod:`olearm.estimation.angles`): what ``Estimate.to_csv``
    writes and the ``*.truth.csv`` of ``olearm simulate``.

    Args:
        path: the CSV file.
        label: label of the motion; the file name by default.

    Returns:
        The motion, angles in radians.

    Raises:
        FormatError: a malformed file (see :func:`~olearm.estimation.angles.read_angles_csv`)
            or one without a ``t`` column.
        OlearmError: arrays the motion refuses.
    """
    table = read_angles_csv(path)
    p = Path(path)
    if table.t is None:
        raise FormatError("the first column must be 't' (seconds)", source=str(p), line=1)
    try:
        return Motion(
            table.t, table.q, table.joint_names, table.q_sd, p.name if label is None else label
        )
    except OlearmError as exc:
        raise OlearmError(f"{p}: {exc}") from exc
