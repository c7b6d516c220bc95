"""The joint refinement of the three mountings: a bundle adjustment over the mountings and
per-hold joint deviations from the reference poses (used by
:func:`olearm.calibration_accel.fit_chain`), with the model gravity and its Jacobian from
Pinocchio.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from olearm.arm_urdf import SENSOR_FRAMES
from olearm.model import ArmModel

__all__ = ["HOLD_DIRECTION_SD_DEG", "bundle", "gravity", "gravity_jac"]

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
        du[k] = R.T @ (_hat(np.array([0.0, 0.0, 1.0])) @ w)  # d(Rᵀe_z)/dq = Rᵀ [e_z]x ω
    return u, du


def _hat(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _right_jacobian(phi: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(phi))
    K = _hat(phi)
    if th < 1e-8:
        return np.eye(3) - 0.5 * K
    return np.eye(3) - (1 - math.cos(th)) / th**2 * K + (th - math.sin(th)) / th**3 * K @ K


def bundle(
    arm: ArmModel, q_ref: np.ndarray, q_sd: np.ndarray, v: np.ndarray, R0: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mountings of all modules with per-hold joint deviations (prior SD q_sd).

    Minimises Σ |R_k v_nk - u_k(q_n + Δq_n)|²/σ² + Σ (Δq_n/q_sd_n)² over the mountings
    R_k = R0_k·exp(δ_k) and the deviations Δq_n (σ = HOLD_DIRECTION_SD_DEG).

    Args:
        arm: arm model.
        q_ref: reference joint vectors (n, nq) [rad].
        q_sd: their prior SDs (n, nq) [rad].
        v: corrected unit gravity per hold in each true module frame (n, 3, 3).
        R0: initial mountings (3, 3, 3).

    Returns:
        Mountings (3, 3, 3), their SD per axis (3, 3) [rad], joint deviations (n, nq) [rad].
    """
    n, nq = q_ref.shape
    sig = math.radians(HOLD_DIRECTION_SD_DEG)

    def mounts(p: np.ndarray) -> np.ndarray:
        return np.einsum("kij,kjl->kil", R0, Rotation.from_rotvec(p[:9].reshape(3, 3)).as_matrix())

    def resid(p: np.ndarray) -> np.ndarray:
        dq = p[9:].reshape(n, nq)
        d = np.einsum("kij,nkj->nki", mounts(p), v) - gravity(arm, q_ref + dq)
        return np.concatenate([d.ravel() / sig, (dq / q_sd).ravel()])

    def jac(p: np.ndarray) -> np.ndarray:
        R = mounts(p)
        Jr = [_right_jacobian(p[3 * k : 3 * k + 3]) for k in range(3)]
        dq = p[9:].reshape(n, nq)
        J = np.zeros((9 * n + nq * n, 9 + nq * n))
        for i in range(n):
            _, du = gravity_jac(arm, q_ref[i] + dq[i])
            for k in range(3):
                rows = slice(9 * i + 3 * k, 9 * i + 3 * k + 3)
                J[rows, 3 * k : 3 * k + 3] = -R[k] @ _hat(v[i, k]) @ Jr[k] / sig
                J[rows, 9 + nq * i : 9 + nq * (i + 1)] = -du[k] / sig
        J[9 * n :, 9:] = np.diag(1.0 / q_sd.ravel())
        return J

    sol = least_squares(resid, np.zeros(9 + nq * n), jac=jac, method="lm")
    cov = np.linalg.solve(sol.jac.T @ sol.jac, np.eye(sol.x.size)[:, :9])  # priors: SPD
    sd = np.sqrt(np.diag(cov[:9])).reshape(3, 3)
    return mounts(sol.x), sd, sol.x[9:].reshape(n, nq)
