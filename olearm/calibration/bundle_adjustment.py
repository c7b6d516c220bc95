"""The joint refinement of the three mountings: a bundle adjustment over the mountings and
per-hold joint deviations from the reference poses (used by
:func:`olearm.calibration.accel.fit_chain`), with the model gravity and its Jacobian from
Pinocchio.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from olearm.arm.model import ArmModel
from olearm.arm.rotations import hat, right_jacobian
from olearm.arm.spec import SENSOR_FRAMES
from olearm.errors import OlearmError

__all__ = ["HOLD_DIRECTION_SD_DEG", "MAX_ITERATIONS", "bundle", "gravity", "gravity_jac"]

HOLD_DIRECTION_SD_DEG = 0.7
"""Assumed noise of a hold's mean gravity direction (soft-tissue wobble, noise) [deg]."""


def gravity(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """Unit specific force at rest per hold and module, R_world_sensorᵀ·e_z, (n, 3, 3)."""
    return np.array([[T[2, :3] for T in arm.frame_placements(qi, SENSOR_FRAMES)] for qi in q])


def gravity_jac(arm: ArmModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit gravity (3, 3) per module at q and its derivative (3, 3, nq) [1/rad]."""
    m, d = arm.model, arm.data
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    u, du = np.empty((3, 3)), np.empty((3, 3, q.size))
    for k, f in enumerate(SENSOR_FRAMES):
        fid = arm.frame_id(f)
        R = np.asarray(d.oMf[fid].rotation)
        w = pin.getFrameJacobian(m, d, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[3:, :]
        u[k] = R[2]
        du[k] = R.T @ (hat(np.array([0.0, 0.0, 1.0])) @ w)  # d(Rᵀe_z)/dq = Rᵀ [e_z]x ω
    return u, du


def _mounts(R0: np.ndarray, dg: np.ndarray) -> np.ndarray:
    """R_k = R0_k·exp(δ_k) for the 9 mounting parameters δ (3, 3, 3)."""
    return np.einsum("kij,kjl->kil", R0, Rotation.from_rotvec(dg.reshape(3, 3)).as_matrix())


def _residual(
    arm: ArmModel, q_ref: np.ndarray, v: np.ndarray, R0: np.ndarray, dg: np.ndarray, dq: np.ndarray
) -> np.ndarray:
    """Direction residuals R_k v_nk − u_k(q_n + Δq_n) (n, 3, 3), not yet divided by σ."""
    return np.einsum("kij,nkj->nki", _mounts(R0, dg), v) - gravity(arm, q_ref + dq)


def _blocks(
    arm: ArmModel, q_ref: np.ndarray, v: np.ndarray, R0: np.ndarray, dg: np.ndarray, dq: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residuals (n, 3, 3) and their Jacobian blocks, not yet divided by σ.

    Returns:
        d: direction residuals (n, 3, 3), as :func:`_residual`.
        A: d d_nk / d δ_k (n, 3, 3, 3): each module's rows depend on its own mounting only.
        B: d d_nk / d Δq_n (n, 3, 3, nq): each hold's rows depend on its own deviation only.
    """
    n, nq = q_ref.shape
    R = _mounts(R0, dg)
    Jr = [right_jacobian(dg[3 * k : 3 * k + 3]) for k in range(3)]
    d, A, B = np.empty((n, 3, 3)), np.empty((n, 3, 3, 3)), np.empty((n, 3, 3, nq))
    for i in range(n):
        u, du = gravity_jac(arm, q_ref[i] + dq[i])
        for k in range(3):
            d[i, k] = R[k] @ v[i, k] - u[k]
            A[i, k] = -R[k] @ hat(v[i, k]) @ Jr[k]
            B[i, k] = -du[k]
    return d, A, B


def _normal_equations(
    d: np.ndarray, A: np.ndarray, B: np.ndarray, dq: np.ndarray, q_sd: np.ndarray, sig: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Blocks of JᵀJ and Jᵀr of the whitened problem: (H_gg, g_g, H_gl, H_ll, g_l)."""
    n, nq = dq.shape
    A, B, d = A / sig, B / sig, d / sig
    H_gg, g_g = np.zeros((9, 9)), np.zeros(9)
    H_gl = np.zeros((n, 9, nq))
    for k in range(3):
        c = slice(3 * k, 3 * k + 3)
        H_gg[c, c] = np.einsum("nab,nac->bc", A[:, k], A[:, k])
        g_g[c] = np.einsum("nab,na->b", A[:, k], d[:, k])
        H_gl[:, c] = np.einsum("nab,nac->nbc", A[:, k], B[:, k])
    Bf = B.reshape(n, 9, nq)
    H_ll = np.einsum("nab,nac->nbc", Bf, Bf)
    H_ll[:, np.arange(nq), np.arange(nq)] += 1.0 / q_sd**2
    g_l = np.einsum("nab,na->nb", Bf, d.reshape(n, 9)) + dq / q_sd**2
    return H_gg, g_g, H_gl, H_ll, g_l


def _schur_step(
    H_gg: np.ndarray,
    g_g: np.ndarray,
    H_gl: np.ndarray,
    H_ll: np.ndarray,
    g_l: np.ndarray,
    lam: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Levenberg-Marquardt step (H + λ·diag H)·Δ = −g, the deviations eliminated hold by hold.

    Returns:
        Mounting step (9,), deviation step (n, nq), the reduced (Schur) matrix (9, 9).
    """
    nq = g_l.shape[1]
    H_ll = H_ll.copy()
    H_ll[:, np.arange(nq), np.arange(nq)] *= 1.0 + lam
    S = H_gg + lam * np.diag(np.diag(H_gg))
    X = np.linalg.solve(H_ll, np.concatenate([H_gl.transpose(0, 2, 1), g_l[:, :, None]], 2))
    S = S - np.einsum("nab,nbc->ac", H_gl, X[:, :, :9])
    step_g = np.linalg.solve(S, -g_g + np.einsum("nab,nb->a", H_gl, X[:, :, 9]))
    step_l = -X[:, :, 9] - np.einsum("nab,b->na", X[:, :, :9], step_g)
    return step_g, step_l, S


def _cost(d: np.ndarray, dq: np.ndarray, q_sd: np.ndarray, sig: float) -> float:
    return float(np.sum(d**2) / sig**2 + np.sum((dq / q_sd) ** 2))


MAX_ITERATIONS = 100
"""Levenberg-Marquardt iterations of :func:`bundle` before it gives up."""


def bundle(
    arm: ArmModel, q_ref: np.ndarray, q_sd: np.ndarray, v: np.ndarray, R0: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mountings of all modules with per-hold joint deviations (prior SD q_sd).

    Minimises Σ |R_k v_nk - u_k(q_n + Δq_n)|²/σ² + Σ (Δq_n/q_sd_n)² over the mountings
    R_k = R0_k·exp(δ_k) and the deviations Δq_n (σ = HOLD_DIRECTION_SD_DEG), by
    Levenberg-Marquardt on the normal equations with the deviations eliminated hold by hold
    (Schur complement, as in bundle adjustment): a step costs O(n), where a dense solver
    costs O(n³) (16 s for 170 holds). The mountings' covariance is the inverse of the
    undamped reduced matrix at the optimum, that is the mounting block of (JᵀJ)⁻¹.

    Args:
        arm: arm model.
        q_ref: reference joint vectors (n, nq) [rad].
        q_sd: their prior SDs (n, nq) [rad].
        v: corrected unit gravity per hold in each true module frame (n, 3, 3).
        R0: initial mountings (3, 3, 3).

    Returns:
        Mountings (3, 3, 3), their SD per axis (3, 3) [rad], joint deviations (n, nq) [rad].
    """
    for name, x in (("q_ref", q_ref), ("q_sd", q_sd), ("v", v), ("R0", R0)):
        if not np.all(np.isfinite(x)):
            raise OlearmError(f"mounting refinement: {name} has non-finite values")
    if np.any(q_sd <= 0):
        raise OlearmError("mounting refinement: the pose prior SDs q_sd must be > 0")
    sig = math.radians(HOLD_DIRECTION_SD_DEG)
    dg, dq = np.zeros(9), np.zeros(q_ref.shape)
    d, A, B = _blocks(arm, q_ref, v, R0, dg, dq)
    cost, lam = _cost(d, dq, q_sd, sig), 1e-3
    for _ in range(MAX_ITERATIONS):
        eqs = _normal_equations(d, A, B, dq, q_sd, sig)
        while True:
            step_g, step_l, _ = _schur_step(*eqs, lam)
            dg_new, dq_new = dg + step_g, dq + step_l
            new_cost = _cost(_residual(arm, q_ref, v, R0, dg_new, dq_new), dq_new, q_sd, sig)
            if new_cost <= cost or lam > 1e12:
                break
            lam *= 10.0
        if not new_cost <= cost:  # no descent direction left: at the optimum
            break
        dg, dq, gain = dg_new, dq_new, cost - new_cost
        cost, lam = new_cost, max(lam / 10.0, 1e-12)
        d, A, B = _blocks(arm, q_ref, v, R0, dg, dq)
        small = max(np.abs(step_g).max(), np.abs(step_l).max()) < 1e-12
        if small or gain <= 1e-14 * cost:
            break
    *_, S = _schur_step(*_normal_equations(d, A, B, dq, q_sd, sig), 0.0)
    sd = np.sqrt(np.diag(np.linalg.inv(S))).reshape(3, 3)
    return _mounts(R0, dg), sd, dq
