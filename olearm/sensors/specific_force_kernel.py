"""The compiled (numba) arithmetic of
:meth:`olearm.sensors.specific_force.SensorModel.measure_into` on the Pinocchio outputs: ~40
small matrix products per step, which cost more in Python call overhead than in arithmetic;
tested against the NumPy formulation and finite differences.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["accel_measurement_kernel"]


@njit(cache=True)
def accel_measurement_kernel(
    D4: np.ndarray,
    R: np.ndarray,
    acc: np.ndarray,
    v: np.ndarray,
    delta: np.ndarray,
    g_eff: np.ndarray,
    h_out: np.ndarray,
    H_out: np.ndarray,
) -> None:
    """Module readings and their Jacobian from Pinocchio's frame derivatives (LOCAL).

    Args:
        D4: per frame (v_dq, a_dq, a_dv, a_da), (nf, 4, 6, nq).
        R: R_world_sensor per frame, (nf, 3, 3).
        acc: spatial acceleration, linear part, per frame [m/s²] (nf, 3).
        v: joint rates [rad/s] (nq,).
        delta: soft-tissue rotations [rad] (3 nf,).
        g_eff: gravity minus the root's linear acceleration, world frame [m/s²] (3,).
        h_out: receives readings (3 nf,).
        H_out: receives dh/d[q, v, a, δ, a_root], (3 nf, 3 nq + 3 nf + 3).
    """
    nf = D4.shape[0]
    nq = D4.shape[3]
    n3 = 3 * nq
    ob = n3 + 3 * nf
    vel = np.zeros(6)
    A = np.zeros((3, 6))
    Sg = np.zeros((3, 3))
    Hk = np.zeros((3, n3))
    f = np.zeros(3)
    for k in range(nf):
        J = D4[k, 3]
        for r in range(6):
            s = 0.0
            for c in range(nq):
                s += J[r, c] * v[c]
            vel[r] = s
        v0, v1, v2 = vel[0], vel[1], vel[2]
        w0, w1, w2 = vel[3], vel[4], vel[5]
        A[0, 0], A[0, 1], A[0, 2], A[0, 3], A[0, 4], A[0, 5] = 0.0, -w2, w1, 0.0, v2, -v1
        A[1, 0], A[1, 1], A[1, 2], A[1, 3], A[1, 4], A[1, 5] = w2, 0.0, -w0, -v2, 0.0, v0
        A[2, 0], A[2, 1], A[2, 2], A[2, 3], A[2, 4], A[2, 5] = -w1, w0, 0.0, v1, -v0, 0.0
        g0 = R[k, 0, 0] * g_eff[0] + R[k, 1, 0] * g_eff[1] + R[k, 2, 0] * g_eff[2]
        g1 = R[k, 0, 1] * g_eff[0] + R[k, 1, 1] * g_eff[1] + R[k, 2, 1] * g_eff[2]
        g2 = R[k, 0, 2] * g_eff[0] + R[k, 1, 2] * g_eff[1] + R[k, 2, 2] * g_eff[2]
        Sg[0, 0], Sg[0, 1], Sg[0, 2] = 0.0, -g2, g1
        Sg[1, 0], Sg[1, 1], Sg[1, 2] = g2, 0.0, -g0
        Sg[2, 0], Sg[2, 1], Sg[2, 2] = -g1, g0, 0.0
        f[0] = acc[k, 0] + (w1 * v2 - w2 * v1) - g0
        f[1] = acc[k, 1] + (w2 * v0 - w0 * v2) - g1
        f[2] = acc[k, 2] + (w0 * v1 - w1 * v0) - g2
        for r in range(3):
            for c in range(nq):
                sq = D4[k, 1, r, c]
                sv = D4[k, 2, r, c]
                for m in range(6):
                    sq += A[r, m] * D4[k, 0, m, c]
                    sv += A[r, m] * J[m, c]
                for m in range(3):
                    sq -= Sg[r, m] * J[3 + m, c]
                Hk[r, c] = sq
                Hk[r, nq + c] = sv
                Hk[r, 2 * nq + c] = J[r, c]
        d0, d1, d2 = delta[3 * k], delta[3 * k + 1], delta[3 * k + 2]
        h_out[3 * k] = f[0] - (d1 * f[2] - d2 * f[1])
        h_out[3 * k + 1] = f[1] - (d2 * f[0] - d0 * f[2])
        h_out[3 * k + 2] = f[2] - (d0 * f[1] - d1 * f[0])
        for c in range(n3):
            x0, x1, x2 = Hk[0, c], Hk[1, c], Hk[2, c]
            H_out[3 * k, c] = x0 - (d1 * x2 - d2 * x1)
            H_out[3 * k + 1, c] = x1 - (d2 * x0 - d0 * x2)
            H_out[3 * k + 2, c] = x2 - (d0 * x1 - d1 * x0)
        o = n3 + 3 * k
        H_out[3 * k, o], H_out[3 * k, o + 1], H_out[3 * k, o + 2] = 0.0, -f[2], f[1]
        H_out[3 * k + 1, o], H_out[3 * k + 1, o + 1], H_out[3 * k + 1, o + 2] = f[2], 0.0, -f[0]
        H_out[3 * k + 2, o], H_out[3 * k + 2, o + 1], H_out[3 * k + 2, o + 2] = -f[1], f[0], 0.0
        for c in range(3):  # d/d a_root: (I - [δ]x) Rᵀ e_c
            x0, x1, x2 = R[k, c, 0], R[k, c, 1], R[k, c, 2]
            H_out[3 * k, ob + c] = x0 - (d1 * x2 - d2 * x1)
            H_out[3 * k + 1, ob + c] = x1 - (d2 * x0 - d0 * x2)
            H_out[3 * k + 2, ob + c] = x2 - (d0 * x1 - d1 * x0)
