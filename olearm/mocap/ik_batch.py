"""The IK of :func:`olearm.mocap.ik.fit_joint_angles` for all frames at once, and the
carrying-angle search on it.

The same residual (each segment's rotation vector of ``R_model(q)ᵀ R_measured``) and the
same joint limits, solved by a projected Levenberg-Marquardt over every frame together: about
1 ms per frame against 8 ms for the frame-by-frame fit, which it matches to 1.2e-5° over the
67,312 frames of the six UE_ADL subjects (docs/ue_adl.md). Segments can be weighted, e.g.
to put the upper arm first.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar
from scipy.spatial.transform import Rotation

from olearm.arm.spec import SEGMENTS
from olearm.errors import OlearmError, ShapeError
from olearm.mocap.ik import CARRY_AT, CHAIN_AXES, EULER_CHAIN, JOINT_LIMITS_DEG, NQ, SEGMENT_ENDS

__all__ = ["batch_ik", "fit_carrying_angle_batch"]

FloatArray = NDArray[np.float64]


def _rotvec_to_mat(v: FloatArray) -> FloatArray:
    return Rotation.from_rotvec(v.reshape(-1, 3)).as_matrix().reshape(*v.shape[:-1], 3, 3)


def _chain(q: FloatArray, c: float) -> FloatArray:
    """(n, nq + 1, 3, 3) cumulative rotations before each joint (the last: the hand)."""
    n = q.shape[0]
    step = _rotvec_to_mat(CHAIN_AXES[None] * q[:, :, None])
    step[:, CARRY_AT] = Rotation.from_rotvec([-c, 0.0, 0.0]).as_matrix() @ step[:, CARRY_AT]
    acc = np.empty((n, NQ + 1, 3, 3))
    acc[:, 0] = np.eye(3)
    for k in range(NQ):
        acc[:, k + 1] = acc[:, k] @ step[:, k]
    return acc


def _jl_inv(phi: FloatArray) -> FloatArray:
    """Batched inverse left Jacobian of SO(3), (..., 3) -> (..., 3, 3)."""
    th = np.linalg.norm(phi, axis=-1)
    k = np.zeros((*phi.shape[:-1], 3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -phi[..., 2], phi[..., 1], -phi[..., 0]
    k[..., 1, 0], k[..., 2, 0], k[..., 2, 1] = phi[..., 2], -phi[..., 1], phi[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        cc = 1 / th**2 - (1 + np.cos(th)) / (2 * th * np.sin(th))
    cc = np.where(th < 1e-6, 1 / 12, cc)
    return np.asarray(np.eye(3) - 0.5 * k + cc[..., None, None] * (k @ k))


def _residual(q: FloatArray, meas: FloatArray, c: float) -> tuple[FloatArray, FloatArray]:
    acc = _chain(q, c)
    model = acc[:, list(SEGMENT_ENDS)]
    err = np.einsum("nsji,nsjk->nsik", model, meas)
    r = Rotation.from_matrix(err.reshape(-1, 3, 3)).as_rotvec().reshape(-1, len(SEGMENTS), 3)
    return r, acc


def _first_guess(meas: FloatArray) -> FloatArray:
    if not EULER_CHAIN:
        return np.zeros((meas.shape[0], NQ))
    a, b, cc = Rotation.from_matrix(meas[:, 0]).as_euler("ZXZ").T
    sh = np.angle(np.exp(1j * np.stack([a + np.pi, b, cc + np.pi], 1)))
    el = Rotation.from_matrix(np.einsum("nji,njk->nik", meas[:, 0], meas[:, 1])).as_euler("YZX")
    wr = Rotation.from_matrix(np.einsum("nji,njk->nik", meas[:, 1], meas[:, 2])).as_euler("XYZ")
    return np.concatenate([sh, -el[:, :1], el[:, 1:2], wr[:, :2]], axis=1)


def batch_ik(
    R_thorax_segment: Mapping[str, FloatArray],
    carrying_angle: float = 0.0,
    weights: Sequence[float] = (1.0, 1.0, 1.0),
    q0: FloatArray | None = None,
    iterations: int = 60,
) -> tuple[FloatArray, FloatArray]:
    """Joint angles of every frame by bounded least squares, all frames together.

    Args:
        R_thorax_segment: 'upper_arm', 'forearm', 'hand' -> (n, 3, 3) measured orientations;
            frames with NaN give NaN.
        carrying_angle: the subject's carrying angle [rad].
        weights: per segment, the weight of its residual.
        q0: (n, nq) start [rad]; the Euler split of each frame if None.
        iterations: Levenberg-Marquardt iterations.

    Returns:
        q (n, nq) [rad] and the unweighted per-segment orientation residual (n, 3) [deg].

    Raises:
        OlearmError: a segment is missing. ShapeError: arrays of different lengths.
    """
    missing = [s for s in SEGMENTS if s not in R_thorax_segment]
    if missing:
        raise OlearmError(f"R_thorax_segment lacks {missing}")
    arrs = [np.asarray(R_thorax_segment[s], float) for s in SEGMENTS]
    for s, r in zip(SEGMENTS, arrs, strict=True):
        if r.ndim != 3 or r.shape[1:] != (3, 3) or r.shape[0] != arrs[0].shape[0]:
            raise ShapeError(f"R_thorax_segment['{s}']", f"({arrs[0].shape[0]}, 3, 3)", r.shape)
    meas = np.stack(arrs, axis=1)
    ok = ~np.isnan(meas).any(axis=(1, 2, 3))
    n = meas.shape[0]
    lo, hi = np.deg2rad(JOINT_LIMITS_DEG).T
    w = np.asarray(weights, float)
    m = meas[ok]
    q = _first_guess(m) if q0 is None else np.asarray(q0, float)[ok].copy()
    q = np.clip(np.nan_to_num(q), lo + 1e-9, hi - 1e-9)
    lam = np.full(q.shape[0], 1e-3)
    r, acc = _residual(q, m, carrying_angle)
    cost = np.einsum("nsi,nsi,s->n", r, r, w**2)
    ns = len(SEGMENTS)
    for _ in range(iterations):
        jac = np.zeros((q.shape[0], ns, 3, NQ))
        for si, end in enumerate(SEGMENT_ENDS):
            ji = _jl_inv(r[:, si])
            for k in range(end):
                ax = np.einsum("nji,njk,k->ni", acc[:, end], acc[:, k], CHAIN_AXES[k])
                jac[:, si, :, k] = -np.einsum("nij,nj->ni", ji, ax)
        jw = (jac * w[None, :, None, None]).reshape(-1, 3 * ns, NQ)
        rw = (r * w[None, :, None]).reshape(-1, 3 * ns)
        g = np.einsum("nij,ni->nj", jw, rw)
        active = ((q <= lo + 1e-9) & (g > 0)) | ((q >= hi - 1e-9) & (g < 0))  # bounds held
        jtj = np.einsum("nij,nik->njk", jw, jw)
        jtj = jtj + lam[:, None, None] * (np.eye(NQ) * (1 + np.einsum("njj->nj", jtj))[:, None, :])
        jtj[active] = 0.0
        idx = np.nonzero(active)
        jtj[idx[0], :, idx[1]] = 0.0
        jtj[idx[0], idx[1], idx[1]] = 1.0
        g = np.where(active, 0.0, g)
        qn = np.clip(q - np.linalg.solve(jtj, g[..., None])[..., 0], lo, hi)
        rn, accn = _residual(qn, m, carrying_angle)
        cn = np.einsum("nsi,nsi,s->n", rn, rn, w**2)
        better = cn < cost
        q[better], r[better], acc[better], cost[better] = (
            qn[better],
            rn[better],
            accn[better],
            cn[better],
        )
        lam = np.clip(np.where(better, lam * 0.3, lam * 10.0), 1e-9, 1e9)
    q_out = np.full((n, NQ), np.nan)
    res = np.full((n, ns), np.nan)
    q_out[ok] = q
    res[ok] = np.degrees(np.linalg.norm(r, axis=2))
    return q_out, res


def fit_carrying_angle_batch(
    R_thorax_segment: Mapping[str, FloatArray],
    weights: Sequence[float] = (1.0, 1.0, 1.0),
    bounds_deg: tuple[float, float] = (-15.0, 35.0),
) -> float:
    """The carrying angle [rad] minimising the mean squared IK residual over the frames.

    The criterion of :func:`olearm.mocap.ik.fit_carrying_angle` (bounded scalar search), on
    :func:`batch_ik`, each evaluation starting from the previous one's solution.
    """
    state: dict[str, FloatArray | None] = {"q": None}

    def cost(c_deg: float) -> float:
        q, res = batch_ik(
            R_thorax_segment, np.deg2rad(c_deg), weights, q0=state["q"], iterations=40
        )
        state["q"] = q
        return float(np.nanmean((res * np.asarray(weights)) ** 2))

    res = minimize_scalar(cost, bounds=bounds_deg, method="bounded", options={"xatol": 0.05})
    return float(np.deg2rad(res.x))
