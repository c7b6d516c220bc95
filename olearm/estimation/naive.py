"""The reference EKF update ``ekf_naive`` is timed against: finite-difference Jacobian,
h(x) evaluated again, filterpy's stock ``update`` (see :mod:`olearm.estimation.ekf`)."""

from __future__ import annotations

import numpy as np

from olearm.estimation.filter_model import FilterModel, Layout
from olearm.estimation.kalman import GatedEKF, GateResult, gate

__all__ = ["naive_update"]


def naive_update(
    kf: GatedEKF,
    fm: FilterModel,
    z: np.ndarray,
    lay: Layout,
    s_thr: np.ndarray,
    t_thr: np.ndarray,
) -> GateResult:
    """Reference update: FD Jacobian, h(x) evaluated again, filterpy's stock update."""
    idx = lay.idx

    def hx(xc: np.ndarray) -> np.ndarray:
        return fm.h(xc[:, 0])[idx][:, None]

    def H(xc: np.ndarray) -> np.ndarray:
        return fm.jacobian_fd(xc[:, 0])[idx]

    Hm = H(kf.x)
    y = z - hx(kf.x)[:, 0]
    R = np.diag(fm.R[idx])
    S = Hm @ kf.P @ Hm.T + R
    keep, rejected, d2 = gate(y, S, lay.scalar_rows, s_thr, lay.triple_rows, t_thr)
    used = np.flatnonzero(keep)
    nis = 0.0
    if used.size:
        kf.update(
            z[used][:, None],
            lambda xc: H(xc)[used],
            lambda xc: hx(xc)[used],
            R=R[np.ix_(used, used)],
        )
        um = used[used < lay.n_meas]
        if um.size:
            nis = float(y[um] @ np.linalg.solve(S[np.ix_(um, um)], y[um]))
    return GateResult(used, tuple(rejected), nis, int(np.count_nonzero(used < lay.n_meas)), y, d2)
