"""The olearm arm convention written with scipy rotations, and IK onto it.

Built from the arm spec (:data:`olearm.arm.spec.JOINTS`: axes, limits, which joint ends which
segment) but independent of the Pinocchio model on purpose (a test checks that the two
agree). For the default arm the chain is (intrinsic rotations, thorax frame x anterior,
y left, z up)::

    R_thorax_humerus  = Rz(q0) R_-x(q1) Rz(q2)
    R_humerus_forearm = R_-y(q3) R_-x(c) Rz(q4)      c: carrying angle (0 by default)
    R_forearm_hand    = Rx(q5) Ry(q6)

:func:`fit_carrying_angle` finds a subject's c from measured orientations.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from olearm.arm.rotations import left_jacobian_inverse
from olearm.arm.spec import JOINT_NAMES, JOINTS, SEGMENT_END_JOINT, SEGMENTS, SENSOR_PLACEMENTS
from olearm.arm.urdf import CARRYING_ANGLE_JOINT
from olearm.errors import OlearmError, ShapeError

__all__ = [
    "CARRY_AT",
    "CHAIN_AXES",
    "EULER_CHAIN",
    "JOINT_LIMITS_DEG",
    "NQ",
    "SEGMENT_ENDS",
    "fit_carrying_angle",
    "fit_joint_angles",
    "segment_rotations",
    "sensor_points",
]

FloatArray = NDArray[np.float64]

JOINT_LIMITS_DEG = np.rad2deg(np.array([[j.lower, j.upper] for j in JOINTS]))
"""Joint limits [deg], (nq, 2), :data:`~olearm.arm.spec.JOINT_NAMES` order."""
NQ = len(JOINTS)
"""Joints in the chain."""
CHAIN_AXES = np.array([j.axis for j in JOINTS], float)
"""Each joint's axis (right arm), (nq, 3)."""
SEGMENT_ENDS = tuple(SEGMENT_END_JOINT[s] + 1 for s in SEGMENTS)
"""Per segment, how many joints of the chain turn it."""
CARRY_AT = JOINT_NAMES.index(CARRYING_ANGLE_JOINT)
"""The joint before which the carrying angle's fixed rotation sits."""
EULER_CHAIN: bool = CHAIN_AXES.tolist() == [
    [0, 0, 1], [-1, 0, 0], [0, 0, 1], [0, -1, 0], [0, 0, 1], [1, 0, 0], [0, 1, 0]
] and SEGMENT_ENDS == (3, 5, 7)  # fmt: skip
"""Whether the chain is the one the Euler split of the first frame's start is written for
(another chain starts its first frame at zero)."""


def segment_rotations(q: ArrayLike, carrying_angle: float = 0.0) -> dict[str, FloatArray]:
    """Model segment orientations ``R_thorax_segment`` for joint angles ``q`` (rad).

    Args:
        q: ``(nq,)`` or ``(n, nq)`` joint angles in :data:`~olearm.arm.spec.JOINT_NAMES`
            order (rad).
        carrying_angle: the elbow's carrying angle (rad).

    Returns:
        'upper_arm', 'forearm', 'hand' -> ``(3, 3)`` or ``(n, 3, 3)`` rotation matrices.
    """
    qa = np.asarray(q, dtype=np.float64)
    if qa.shape[-1:] != (NQ,) or qa.ndim > 2:
        raise ShapeError("q", f"({NQ},) or (n, {NQ})", qa.shape)
    q2 = np.atleast_2d(qa)
    carry = Rotation.from_rotvec([-carrying_angle, 0.0, 0.0])
    R = Rotation.identity(q2.shape[0])
    out = {}
    for k in range(NQ):
        if k == CARRY_AT:
            R = R * carry
        R = R * Rotation.from_rotvec(CHAIN_AXES[k][None, :] * q2[:, k : k + 1])
        for s, end in zip(SEGMENTS, SEGMENT_ENDS, strict=True):
            if end == k + 1:
                out[s] = R
    return {k: (v.as_matrix()[0] if qa.ndim == 1 else v.as_matrix()) for k, v in out.items()}


def sensor_points(upper_arm_m: float, forearm_m: float) -> dict[str, FloatArray]:
    """Tracker module positions (m) in their segment frames, for segment lengths (m).

    The placements of :data:`~olearm.arm.spec.SENSOR_PLACEMENTS` (right arm); a placement
    given as a fraction of its segment scales the upper arm and forearm lengths given here.
    """
    lengths = {"upper_arm": upper_arm_m, "forearm": forearm_m}
    out = {}
    for sp in SENSOR_PLACEMENTS:
        along = sp.along * lengths[sp.segment] if sp.along_is_fraction else sp.along
        out[sp.parent] = np.array([0.0, -sp.outward, -along])
    return out


def _chain(q: FloatArray, carrying_angle: float = 0.0) -> FloatArray:
    """Cumulative rotations ``A[k]`` before joint ``k`` (``A[nq]`` = hand), ``(nq + 1, 3, 3)``."""
    step = Rotation.from_rotvec(CHAIN_AXES * q[:, None]).as_matrix()
    step[CARRY_AT] = Rotation.from_rotvec([-carrying_angle, 0.0, 0.0]).as_matrix() @ step[CARRY_AT]
    acc = np.empty((NQ + 1, 3, 3))
    acc[0] = np.eye(3)
    for k in range(NQ):
        acc[k + 1] = acc[k] @ step[k]
    return acc


def _first_guess(meas: FloatArray) -> FloatArray:
    """Start of the first frame's fit: an Euler split for the default chain, else zeros."""
    return _euler_guess(meas) if EULER_CHAIN else np.zeros(NQ)


def _euler_guess(meas: FloatArray) -> FloatArray:
    a, b, c = Rotation.from_matrix(meas[0]).as_euler("ZXZ")
    shoulder = np.angle(np.exp(1j * np.array([a + np.pi, b, c + np.pi])))
    el = Rotation.from_matrix(meas[0].T @ meas[1]).as_euler("YZX")
    wr = Rotation.from_matrix(meas[1].T @ meas[2]).as_euler("XYZ")
    return np.concatenate([shoulder, [-el[0], el[1]], wr[:2]])


def _solve(
    meas: FloatArray, x0: FloatArray, lo: FloatArray, hi: FloatArray, carry: float
) -> FloatArray:
    def fun(q: FloatArray) -> FloatArray:
        acc = _chain(q, carry)
        err = np.einsum("sji,sjk->sik", acc[list(SEGMENT_ENDS)], meas)
        return np.asarray(Rotation.from_matrix(err).as_rotvec().reshape(-1))

    def jac(q: FloatArray) -> FloatArray:
        acc = _chain(q, carry)
        r = fun(q).reshape(3, 3)
        out = np.zeros((3 * len(SEGMENT_ENDS), NQ))
        for s, end in enumerate(SEGMENT_ENDS):
            ji = left_jacobian_inverse(r[s])
            for k in range(end):
                out[3 * s : 3 * s + 3, k] = -ji @ (acc[end].T @ (acc[k] @ CHAIN_AXES[k]))
        return out

    start = np.clip(x0, lo + 1e-9, hi - 1e-9)
    res = least_squares(fun, start, jac=jac, bounds=(lo, hi), xtol=1e-12, ftol=1e-12, gtol=1e-12)
    return np.asarray(res.x)


def fit_joint_angles(
    R_thorax_segment: Mapping[str, ArrayLike],
    q_init: ArrayLike | None = None,
    carrying_angle: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """Joint angles per frame by bounded least squares on the three segment orientations.

    Per frame the residual is the rotation vector of ``R_model(q)^T R_measured`` for each
    segment (9 residuals); the fit is warm-started from the previous frame (the first frame
    and the first after a gap start from an Euler decomposition) and bounded by
    :data:`JOINT_LIMITS_DEG`.

    Args:
        R_thorax_segment: 'upper_arm', 'forearm', 'hand' -> ``(n, 3, 3)`` measured
            orientations; frames with NaN give NaN.
        q_init: optional ``(nq,)`` start for the first frame (rad).
        carrying_angle: the subject's carrying angle (rad).

    Returns:
        ``q (n, nq)`` (rad) and the per-segment orientation residual ``(n, 3)`` (deg).

    Raises:
        OlearmError: a segment is missing.
        ShapeError: wrong array shapes.
    """
    missing = [s for s in SEGMENTS if s not in R_thorax_segment]
    if missing:
        raise OlearmError(f"R_thorax_segment lacks {missing}")
    arrs = [np.asarray(R_thorax_segment[s], np.float64) for s in SEGMENTS]
    for s, r in zip(SEGMENTS, arrs, strict=True):
        if r.ndim != 3 or r.shape[1:] != (3, 3) or r.shape[0] != arrs[0].shape[0]:
            raise ShapeError(f"R_thorax_segment['{s}']", f"({arrs[0].shape[0]}, 3, 3)", r.shape)
    if q_init is not None and np.shape(q_init) != (NQ,):
        raise ShapeError("q_init", f"({NQ},)", np.shape(q_init))
    meas = np.stack(arrs, axis=1)
    lo, hi = np.deg2rad(JOINT_LIMITS_DEG).T
    n = meas.shape[0]
    q = np.full((n, NQ), np.nan)
    resid = np.full((n, 3), np.nan)
    prev = None if q_init is None else np.asarray(q_init, np.float64)
    for i in range(n):
        if np.isnan(meas[i]).any():
            prev = None
            continue
        x0 = _first_guess(meas[i]) if prev is None else prev
        q[i] = _solve(meas[i], x0, lo, hi, carrying_angle)
        prev = q[i]
        model = _chain(q[i], carrying_angle)[list(SEGMENT_ENDS)]
        err = Rotation.from_matrix(np.einsum("sji,sjk->sik", model, meas[i])).magnitude()
        resid[i] = np.rad2deg(err)
    return q, resid


def fit_carrying_angle(
    R_thorax_segment: Mapping[str, ArrayLike],
    *,
    every: int = 10,
    bounds_deg: tuple[float, float] = (-15.0, 35.0),
) -> float:
    """A subject's carrying angle: the one whose IK fits the measured orientations best.

    Minimises the mean squared orientation residual of :func:`fit_joint_angles` over every
    ``every``-th frame (a bounded scalar search; each evaluation re-fits the frames).

    Args:
        R_thorax_segment: 'upper_arm', 'forearm', 'hand' -> ``(n, 3, 3)`` measured
            orientations in time order (each frame's IK starts from the previous one),
            ideally of several trials of the subject concatenated.
        every: frame stride of the fit.
        bounds_deg: search interval [deg].

    Returns:
        The carrying angle (rad).

    Raises:
        OlearmError: no usable frame.
    """
    from scipy.optimize import minimize_scalar

    sub = {s: np.asarray(R_thorax_segment[s], np.float64)[::every] for s in SEGMENTS}
    ok = ~np.isnan(np.stack([sub[s] for s in SEGMENTS], 1)).any(axis=(1, 2, 3))
    if not ok.any():
        raise OlearmError("fit_carrying_angle: no frame with all three segments")
    sub = {s: r[ok] for s, r in sub.items()}

    def cost(c_deg: float) -> float:
        _, resid = fit_joint_angles(sub, carrying_angle=np.deg2rad(c_deg))
        return float(np.mean(resid**2))

    res = minimize_scalar(cost, bounds=bounds_deg, method="bounded", options={"xatol": 0.05})
    return float(np.deg2rad(res.x))
