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
from scipy.linalg import expm

from olearm.errors import OlearmError
from olearm.estimation.kernels import sparse_predict, symmetric_update

__all__ = ["GateResult", "GatedEKF", "constant_acceleration", "gate", "singer"]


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


def gate(
    y: np.ndarray,
    S: np.ndarray,
    scalar_rows: np.ndarray,
    scalar_thr: np.ndarray,
    triple_rows: np.ndarray,
    triple_thr: np.ndarray,
) -> tuple[np.ndarray, list[int], np.ndarray]:
    """Mahalanobis gate of single-row and three-row blocks of an innovation.

    Args:
        y: innovation (m,).
        S: innovation covariance (m, m).
        scalar_rows: rows of single-row blocks (k1,).
        scalar_thr: their chi-square thresholds (k1,).
        triple_rows: rows of three-row blocks (k3, 3).
        triple_thr: their thresholds (k3,).

    Returns:
        Mask of rows kept (m,), the rejected block numbers (scalar blocks first), and each
        block's squared Mahalanobis distance in the same numbering.
    """
    keep = np.ones(y.size, bool)
    rejected: list[int] = []
    d2_all = np.zeros(scalar_rows.size + triple_rows.shape[0])
    if scalar_rows.size:
        d2 = y[scalar_rows] ** 2 / S[scalar_rows, scalar_rows]
        d2_all[: scalar_rows.size] = d2
        bad = d2 > scalar_thr
        if bad.any():
            keep[scalar_rows[bad]] = False
            rejected.extend(np.flatnonzero(bad).tolist())
    if triple_rows.size:
        Sb = S[triple_rows[:, :, None], triple_rows[:, None, :]]
        yb = y[triple_rows]
        d2 = np.einsum("ki,ki->k", yb, np.linalg.solve(Sb, yb[:, :, None])[:, :, 0])
        d2_all[scalar_rows.size :] = d2
        bad = d2 > triple_thr
        if bad.any():
            keep[triple_rows[bad].ravel()] = False
            rejected.extend((scalar_rows.size + np.flatnonzero(bad)).tolist())
    return keep, rejected, d2_all


def singer(n: int, dt: float, tau_s: float, accel_sd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """F and Q of n independent Singer models (acceleration a first-order Gauss-Markov).

    Per joint: q' = v, v' = a, a' = -a/τ + w, with w white of PSD 2σ²/τ so that the
    acceleration's stationary SD is σ. Discretised exactly (Van Loan's method).

    Args:
        n: number of joints.
        dt: time step [s].
        tau_s: correlation time of the acceleration τ [s].
        accel_sd: stationary SD of the acceleration per joint σ [rad/s²], shape (n,).

    Returns:
        F (3n, 3n) and Q (3n, 3n), state order [q (n), v (n), a (n)].
    """
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0 / tau_s]])
    G = np.zeros((3, 3))
    G[2, 2] = 1.0
    M = np.zeros((6, 6))
    M[:3, :3] = -A
    M[:3, 3:] = G
    M[3:, 3:] = A.T
    E = expm(M * dt)
    phi = E[3:, 3:].T
    qb = phi @ E[:3, 3:]
    qb = (qb + qb.T) / 2
    sd = np.asarray(accel_sd, float)
    F = np.kron(phi, np.eye(n))
    Q = np.kron(qb, np.diag(2 * sd**2 / tau_s))
    return F, Q


@dataclass(frozen=True)
class GateResult:
    """Outcome of one gated update.

    Attributes:
        used: row indices of z that were used.
        rejected_blocks: indices of the blocks rejected by the gate.
        nis: normalised innovation squared over the used rows (of the first nis_rows).
        dof: number of used rows that the NIS covers.
        innovation: innovation of every row of z (NaN for none), before rejection.
        block_d2: each block's squared Mahalanobis distance (scalar blocks first), when the
            gate had to look (the whole innovation over its smallest threshold), else None:
            then every block passed.
    """

    used: np.ndarray
    rejected_blocks: tuple[int, ...]
    nis: float
    dof: int
    innovation: np.ndarray
    block_d2: np.ndarray | None = None


def _update(
    P: np.ndarray, H: np.ndarray, R_diag: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    try:
        return symmetric_update(P, np.ascontiguousarray(H), R_diag, y)
    except ValueError as e:
        raise OlearmError(
            f"EKF update failed: {e} (the state covariance is no longer positive definite; "
            "check the process and measurement noise settings)"
        ) from None


_ARANGE = [np.arange(k) for k in range(64)]
for _a in _ARANGE:
    _a.flags.writeable = False


def _arange(k: int) -> np.ndarray:
    return _ARANGE[k] if k < len(_ARANGE) else np.arange(k)


class GatedEKF(ExtendedKalmanFilter):
    """filterpy's EKF with a gated, Cholesky-based update (state as a column vector).

    ``update_gated`` sets ``x``, ``P``, ``S`` and ``y`` like filterpy's ``update``; the
    gain ``K`` is never formed (the update does not need it), so ``K`` is not set.
    """

    x: np.ndarray
    P: np.ndarray
    _csr: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def predict_sparse(self) -> None:
        """filterpy's ``predict()`` (no control input) with F taken as sparse: the same
        x⁻ = F x and P⁻ = F P Fᵀ + Q (tested equal to it) in O(nnz·n). F's pattern is read on
        the first call and again whenever ``self.F`` is replaced."""
        F = self.F
        if self._csr is None or self._csr[0] is not F:
            cache = self.__dict__.setdefault("_csr_cache", {})
            hit = cache.get(id(F))
            if hit is None or hit[0] is not F:  # F's pattern, once per F (motion, rest)
                nz = F != 0
                ptr = np.concatenate([[0], np.cumsum(nz.sum(axis=1))]).astype(np.int64)
                cols = np.nonzero(nz)[1].astype(np.int64)
                hit = cache[id(F)] = (F, ptr, cols, np.ascontiguousarray(F[nz], dtype=float))
            self._csr = hit
        _, ptr, cols, vals = self._csr
        xn, Pn = sparse_predict(ptr, cols, vals, self.x[:, 0], self.P, self.Q)
        self.x = xn[:, None]
        self.P = Pn
        self.x_prior, self.P_prior = self.x, self.P

    def update_gated(
        self,
        z: np.ndarray,
        hx: np.ndarray,
        H: np.ndarray,
        R_diag: np.ndarray,
        scalar_rows: np.ndarray,
        scalar_thr: np.ndarray,
        triple_rows: np.ndarray,
        triple_thr: np.ndarray,
        nis_rows: int | None = None,
        thr_min: float | None = None,
    ) -> GateResult:
        """Update with the rows of z whose block passes its Mahalanobis gate.

        Gateable blocks are single rows (``scalar_rows``) or triples of rows
        (``triple_rows``, shape (k, 3)); rows in no block (e.g. priors) are never gated.
        A block is tested against its chi-square threshold (``inf`` turns its gate off).
        Blocks are numbered scalar blocks first, then triples.

        Args:
            z: measurement (m,).
            hx: predicted measurement h(x) at the current state (m,).
            H: measurement Jacobian at the current state (m, dim_x).
            R_diag: measurement noise variances (m,) (R is diagonal).
            scalar_rows: rows of single-row blocks (k1,).
            scalar_thr: their thresholds (k1,).
            triple_rows: rows of three-row blocks (k3, 3).
            triple_thr: their thresholds (k3,).
            nis_rows: the NIS is computed over the used rows among the first
                ``nis_rows`` rows of z (all rows if None), e.g. to leave out priors.
            thr_min: the smallest of the thresholds, if the caller has it at hand.

        Returns:
            What was used and rejected, and the NIS.
        """
        P: np.ndarray = self.P
        x: np.ndarray = self.x
        y = z - hx
        dx, P_new, w, S = _update(P, H, R_diag, y)
        total = float(w @ w)
        if thr_min is None:
            thr_min = min(
                float(scalar_thr.min()) if scalar_thr.size else np.inf,
                float(triple_thr.min()) if triple_thr.size else np.inf,
            )
        rejected: list[int] = []
        d2 = None
        if total > thr_min:
            # a block's Mahalanobis distance never exceeds that of the whole vector, so
            # only then can a block fail its gate
            keep, rejected, d2 = gate(y, S, scalar_rows, scalar_thr, triple_rows, triple_thr)
        if rejected:
            used = np.flatnonzero(keep)
            if used.size == 0:
                self.y = np.zeros((0, 1))
                return GateResult(used, tuple(rejected), 0.0, 0, y, d2)
            yu = y[used]
            dx, P_new, w, S = _update(P, H[used], R_diag[used], yu)
            total = float(w @ w)
        else:
            used = _arange(z.size)
            yu = y
        m = used.size if nis_rows is None else int(np.count_nonzero(used < nis_rows))
        if m == used.size:
            nis = total
        else:  # the used rows keep their order, so the NIS rows lead: |w[:m]|²
            nis = float(w[:m] @ w[:m])
        self.x = x + dx[:, None]
        self.P = P_new
        self.S, self.y = S, yu[:, None]
        self.x_post = self.x
        self.P_post = self.P
        return GateResult(used, tuple(rejected), nis, m, y, d2)
