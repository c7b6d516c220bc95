"""A real motion clip in the olearm convention (:class:`MocapTrial`) and its .npz storage.

The shipped UE_ADL clips live in ``olearm/data/ue_adl`` (see :mod:`olearm.mocap.ue_adl`, which
makes them from the raw Vicon files, and docs/ue_adl.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from olearm.arm.spec import SEGMENTS
from olearm.errors import UnknownNameError

__all__ = ["MocapTrial", "available_trials", "load_trial", "load_trial_file", "save_trial"]

FloatArray = NDArray[np.float64]

_DATA = "data/ue_adl"
_ARRAYS = ("t", "q", "qd", "qdd", "gh_centre", "ik_residual_deg")
_PER_SEGMENT = {"R": "R_thorax_segment", "p": "p_thorax_sensor", "a": "a_thorax_sensor"}


@dataclass(frozen=True, eq=False)
class MocapTrial:
    """One trial of real arm motion in the olearm convention (right arm, thorax frame).

    Attributes:
        name: trial name, e.g. 'ADL001DR1'.
        rate_hz: sampling rate (Hz).
        t: ``(n,)`` time (s) from the trial's first frame.
        q: ``(n, nq)`` fitted joint angles (rad), :data:`~olearm.arm.spec.JOINT_NAMES` order.
        qd: ``(n, nq)`` joint rates (rad/s) of the low-passed ``q``.
        qdd: ``(n, nq)`` joint accelerations (rad/s^2) of the low-passed ``q``.
        R_thorax_segment: 'upper_arm', 'forearm', 'hand' -> ``(n, 3, 3)`` measured
            (unfiltered) orientations.
        p_thorax_sensor: segment -> ``(n, 3)`` measured sensor-point positions (m),
            unfiltered, including the real GH motion.
        a_thorax_sensor: segment -> ``(n, 3)`` their accelerations (m/s^2, gravity not
            included) from the low-passed positions.
        gh_centre: ``(n, 3)`` measured GH centre (m); zero mean by choice of origin.
        lengths: 'upper_arm', 'forearm' (from landmarks, m), 'upper_arm_adlinfo',
            'forearm_adlinfo', 'height' (ADLinfo.xlsx, m; NaN if unknown).
        ik_residual_deg: ``(n, 3)`` per-segment orientation misfit of ``q`` (deg).
        cutoff_hz: low-pass cutoff used for the derivatives (Hz).
        carrying_angle: the subject's carrying angle used by the IK (rad), fitted over all
            the subject's trials (:func:`olearm.mocap.ue_adl.subject_carrying_angle`).
        rest: ``(n,)`` the hand still on the table before and after the task
            (:func:`olearm.mocap.rest.detect_rest`); all False if unknown.
    """

    name: str
    rate_hz: float
    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    R_thorax_segment: Mapping[str, FloatArray]
    p_thorax_sensor: Mapping[str, FloatArray]
    a_thorax_sensor: Mapping[str, FloatArray]
    gh_centre: FloatArray
    lengths: Mapping[str, float]
    ik_residual_deg: FloatArray
    cutoff_hz: float
    carrying_angle: float = 0.0
    rest: NDArray[np.bool_] | None = None

    def __post_init__(self) -> None:
        if self.rest is None:
            object.__setattr__(self, "rest", np.zeros(np.asarray(self.t).shape[0], bool))


def save_trial(trial: MocapTrial, path: str | Path, dtype: type = np.float32) -> None:
    """Write a trial to a compressed .npz (arrays cast to ``dtype``, time kept float64)."""
    arrs = {k: getattr(trial, k).astype(dtype) for k in _ARRAYS[1:]}
    for prefix, field in _PER_SEGMENT.items():
        arrs |= {f"{prefix}_{s}": getattr(trial, field)[s].astype(dtype) for s in SEGMENTS}
    scalars = np.array([trial.rate_hz, trial.cutoff_hz, trial.carrying_angle])
    meta = {"name": np.array(trial.name), "scalars": scalars}
    meta |= {"lengths_keys": np.array(list(trial.lengths)), "t": trial.t}
    meta |= {"rest": np.asarray(trial.rest, bool)}
    np.savez_compressed(path, lengths=np.array(list(trial.lengths.values())), **meta, **arrs)  # type: ignore[arg-type]


def load_trial_file(path: str | Path) -> MocapTrial:
    """Read a trial .npz written by :func:`save_trial`; rotations re-orthonormalised."""
    return _load_npz(Path(path))


def _load_npz(path: Any) -> MocapTrial:
    with path.open("rb") as fh, np.load(fh) as z:
        f = {k: z[k] for k in z.files}
    g = {k: np.asarray(v, np.float64) for k, v in f.items() if v.dtype.kind == "f"}
    seg: dict[str, Any] = {
        fld: {s: g[f"{p}_{s}"] for s in SEGMENTS} for p, fld in _PER_SEGMENT.items()
    }
    for s, r in seg["R_thorax_segment"].items():
        u, _, vt = np.linalg.svd(r)
        seg["R_thorax_segment"][s] = u @ vt
    lengths = dict(zip(f["lengths_keys"].tolist(), g["lengths"].tolist(), strict=True))
    rate, cutoff, carry = g["scalars"].tolist()
    arrays: dict[str, Any] = {k: g[k] for k in _ARRAYS}
    rest = f["rest"].astype(bool) if "rest" in f else None
    return MocapTrial(
        str(f["name"]), rate, lengths=lengths, cutoff_hz=cutoff, carrying_angle=carry,
        rest=rest, **arrays, **seg,
    )  # fmt: skip


def available_trials() -> tuple[str, ...]:
    """Names of the trials shipped in ``olearm/data/ue_adl``."""
    folder = resources.files("olearm").joinpath(_DATA)
    return tuple(sorted(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".npz")))


def load_trial(name: str) -> MocapTrial:
    """Load a shipped trial (e.g. 'ADL001DR1'); rotations are re-orthonormalised.

    Raises:
        UnknownNameError: no such shipped trial.
    """
    known = available_trials()
    if name not in known:
        raise UnknownNameError("trial", name, known)
    return _load_npz(resources.files("olearm").joinpath(_DATA, f"{name}.npz"))
