"""Compiled (numba) kernels of the EKF's own algebra: the update in symmetric form, the
prediction with a sparse F (both tested equal to filterpy's) and the joint-limit clamp. The
accelerometer model's kernel is :mod:`olearm.sensors.specific_force_kernel`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "clamp_to_limits",
    "schmidt_restore",
    "sparse_predict",
    "symmetric_update",
    "weak_joints",
]


@njit(cache=True)
def symmetric_update(
    P: np.ndarray, H: np.ndarray, R_diag: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Kalman update with diagonal R in the symmetric form P - (HP)ᵀ S⁻¹ (HP), by Cholesky.

    With S = L Lᵀ and A = L⁻¹ HP: the correction is Aᵀ L⁻¹ y and the posterior P - AᵀA,
    algebraically equal to the Joseph form for the optimal gain at a fraction of its
    arithmetic; the result is symmetrised. w = L⁻¹ y gives the NIS of any leading block
    of rows for free: yₖᵀ Sₖ⁻¹ yₖ = |w[:k]|² for the first k rows (L is lower triangular).

    Args:
        P: prior covariance (n, n), symmetric.
        H: measurement Jacobian (m, n).
        R_diag: measurement variances (m,), > 0.
        y: innovation (m,).

    Returns:
        (state correction K y, posterior covariance, w = L⁻¹ y, S).

    Raises:
        ValueError: S is not positive definite (P has lost its positive definiteness).
    """
    n = P.shape[0]
    m = H.shape[0]
    HP = H @ P
    S = HP @ H.T
    for i in range(m):
        S[i, i] += R_diag[i]
    L = np.zeros((m, m))
    for j in range(m):
        s = S[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            raise ValueError("innovation covariance S is not positive definite")
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, m):
            s = S[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    A = HP  # overwritten in place by L⁻¹ HP (forward substitution), w likewise
    w = y.copy()
    for i in range(m):
        inv = 1.0 / L[i, i]
        for k in range(i):
            lik = L[i, k]
            w[i] -= lik * w[k]
            for c in range(n):
                A[i, c] -= lik * A[k, c]
        w[i] *= inv
        for c in range(n):
            A[i, c] *= inv
    dx = A.T @ w
    D = A.T @ A
    P_new = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            v = P[i, j] - 0.5 * (D[i, j] + D[j, i])
            P_new[i, j] = v
            P_new[j, i] = v
    return dx, P_new, w, S


@njit(cache=True)
def clamp_to_limits(x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
    """Clamp the joint angles x[:nq] into [lower, upper] in place and stop a joint's rate
    x[nq:2nq] where it pushes beyond the limit it sits at."""
    nq = lower.size
    for i in range(nq):
        if x[i] < lower[i]:
            x[i] = lower[i]
            if x[nq + i] < 0.0:
                x[nq + i] = 0.0
        elif x[i] > upper[i]:
            x[i] = upper[i]
            if x[nq + i] > 0.0:
                x[nq + i] = 0.0


@njit(cache=True)
def sparse_predict(
    ptr: np.ndarray, cols: np.ndarray, vals: np.ndarray, x: np.ndarray, P: np.ndarray,
    Q: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """x⁻ = F x and P⁻ = F P Fᵀ + Q with F in compressed-row form.

    The arm's F has about 2 nonzeros per row (joint-wise kinematic blocks, diagonal
    Gauss-Markov states), so this costs O(nnz·n), not O(n³).

    Args:
        ptr: row pointers (n + 1,).
        cols: column of each nonzero (nnz,).
        vals: value of each nonzero (nnz,).
        x: state (n,).
        P: covariance (n, n).
        Q: process noise (n, n).

    Returns:
        (F x, F P Fᵀ + Q).
    """
    n = P.shape[0]
    xn = np.zeros(n)
    FP = np.zeros((n, n))
    for i in range(n):
        for t in range(ptr[i], ptr[i + 1]):
            c, f = cols[t], vals[t]
            xn[i] += f * x[c]
            for j in range(n):
                FP[i, j] += f * P[c, j]
    Pn = Q.copy()
    for j in range(n):
        for t in range(ptr[j], ptr[j + 1]):
            c, f = cols[t], vals[t]
            for i in range(j, n):
                Pn[i, j] += FP[i, c] * f
    for i in range(n):
        for j in range(i + 1, n):
            Pn[i, j] = Pn[j, i]
    return xn, Pn


@njit(cache=True)
def weak_joints(H_acc: np.ndarray, modules: np.ndarray, cand: np.ndarray, thr: float) -> np.ndarray:
    """Which joints among ``cand`` the accelerometers in use barely see: the norm of their
    column of H_acc over the rows of the modules in use (``modules``, one bool per module
    of three rows) below ``thr`` [m/s² per rad]. Returns a bool mask over cand."""
    out = np.zeros(cand.size, np.bool_)
    for t in range(cand.size):
        c = cand[t]
        s = 0.0
        for r in range(H_acc.shape[0]):
            if modules[r // 3]:
                s += H_acc[r, c] * H_acc[r, c]
        out[t] = s < thr * thr
    return out


@njit(cache=True)
def schmidt_restore(
    x: np.ndarray, P: np.ndarray, x_before: np.ndarray, P_before: np.ndarray, idx: np.ndarray
) -> None:
    """Schmidt (consider) update of the states ``idx``, in place: their estimate and their own
    covariance block go back to the prior's, their cross-covariances keep the update's. This
    is exactly the Joseph-form covariance of the gain with those rows set to zero."""
    for a in range(idx.size):
        i = idx[a]
        x[i] = x_before[i]
        for b in range(idx.size):
            j = idx[b]
            P[i, j] = P_before[i, j]
