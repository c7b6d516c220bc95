"""Kalman filter core: the constant-acceleration process model and a fast, gated update.

:class:`GatedEKF` is filterpy's :class:`~filterpy.kalman.ExtendedKalmanFilter` with one
method added, :meth:`GatedEKF.update_gated`: the same Joseph-form update as filterpy's
``update`` (tested equal to it), computed with one linear solve instead of an explicit
inverse, with per-block Mahalanobis gating on the innovation covariance it already has.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

__all__ = ["GateResult", "GatedEKF", "constant_acceleration"]


def constant_acceleration(n: int, dt: float, jerk_psd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """F and Q of n independent triple integrators driven by white jerk.

    State order [q (n), v (n), a (n)].

    Args:
        n: number of joints.
        dt: time step [s].
        jerk_psd: white-jerk power spectral density per joint [rad²/s⁵], shape (n,).

    Returns:
        F (3n, 3n) and Q (3n, 3n).
    """
    phi = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    qb = np.array(
        [
            [dt**5 / 20, dt**4 / 8, dt**3 / 6],
            [dt**4 / 8, dt**3 / 3, dt**2 / 2],
            [dt**3 / 6, dt**2 / 2, dt],
        ]
    )
    F = np.kron(phi, np.eye(n))
    Q = np.kron(qb, np.diag(np.asarray(jerk_psd, float)))
    return F, Q


@dataclass(frozen=True)
class GateResult:
    """Outcome of one gated update.

    Attributes:
        used: row indices of z that were used.
        rejected_blocks: indices of the blocks rejected by the gate.
        nis: normalised innovation squared over the used rows.
        dof: number of used rows.
        innovation: innovation of every row of z (NaN for none), before rejection.
    """

    used: np.ndarray
    rejected_blocks: tuple[int, ...]
    nis: float
    dof: int
    innovation: np.ndarray


class GatedEKF(ExtendedKalmanFilter):
    """filterpy's EKF with a gated, solve-based update (state as a column vector)."""

    def update_gated(
        self,
        z: np.ndarray,
        hx: np.ndarray,
        H: np.ndarray,
        R_diag: np.ndarray,
        blocks: list[np.ndarray],
        thresholds: np.ndarray,
        gated: np.ndarray,
    ) -> GateResult:
        """Update with the rows of z whose block passes its Mahalanobis gate.

        Args:
            z: measurement (m,).
            hx: predicted measurement h(x) at the current state (m,).
            H: measurement Jacobian at the current state (m, dim_x).
            R_diag: measurement noise variances (m,) (R is diagonal).
            blocks: row-index arrays, one per gateable block (rows in no block are
                never gated).
            thresholds: chi-square threshold per block.
            gated: whether each block is subject to the gate at this step.

        Returns:
            What was used and rejected, and the NIS.
        """
        P = self.P
        PHT = P @ H.T
        S = H @ PHT
        S[np.diag_indices_from(S)] += R_diag
        y = z - hx
        keep = np.ones(z.size, bool)
        rejected = []
        for b, (rows, thr, g) in enumerate(zip(blocks, thresholds, gated, strict=True)):
            if not g:
                continue
            Sb = S[np.ix_(rows, rows)]
            yb = y[rows]
            d2 = float(yb @ np.linalg.solve(Sb, yb))
            if d2 > thr:
                keep[rows] = False
                rejected.append(b)
        used = np.flatnonzero(keep)
        if used.size == 0:
            self.y = np.zeros((0, 1))
            return GateResult(used, tuple(rejected), 0.0, 0, y)
        if used.size < z.size:
            S = S[np.ix_(used, used)]
            PHT = PHT[:, used]
            H = H[used]
            yu = y[used]
            Ru = R_diag[used]
        else:
            yu = y
            Ru = R_diag
        sol = np.linalg.solve(S, np.column_stack([PHT.T, yu]))
        K = sol[:, :-1].T
        nis = float(yu @ sol[:, -1])
        self.x = self.x + (K @ yu)[:, None]
        I_KH = self._I - K @ H
        self.P = I_KH @ P @ I_KH.T + (K * Ru) @ K.T
        self.S, self.K, self.y = S, K, yu[:, None]
        self.x_post = self.x.copy()
        self.P_post = self.P.copy()
        return GateResult(used, tuple(rejected), nis, int(used.size), y)
