"""Rauch-Tung-Striebel smoother over an EKF pass (filterpy has none for the EKF)."""

from __future__ import annotations

import numpy as np

from olearm.errors import OlearmError
from olearm.estimation.ekf import FilterRun

__all__ = ["rts_smooth"]


def rts_smooth(
    run: FilterRun, lower: np.ndarray | None = None, upper: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed states and SDs from a forward pass run with ``keep_covariances=True``.

    Uses the EKF's linearisation (its priors, posteriors and F) backwards in time:
    ``C_k = P_k F' (P⁻_{k+1})⁻¹``, ``x^s_k = x_k + C_k (x^s_{k+1} - x⁻_{k+1})``,
    ``P^s_k = P_k + C_k (P^s_{k+1} - P⁻_{k+1}) C_k'``.

    Args:
        run: the forward pass.
        lower: joint lower limits [rad] to enforce on the smoothed angles.
        upper: joint upper limits [rad].

    Returns:
        x_s (n, dim_x) and sd_s (n, dim_x).
    """
    if run.P_post is None or run.P_prior is None or run.x_prior is None or run.F is None:
        raise OlearmError("the forward pass did not keep covariances (keep_covariances=True)")
    n, _dim = run.x.shape
    F = run.F
    xs = run.x.copy()
    Ps = run.P_post.copy()
    first = int(run.info.get("first_step", 0))
    for k in range(n - 2, first - 1, -1):
        Pk = run.P_post[k]
        Pp = run.P_prior[k + 1]
        C = np.linalg.solve(Pp, F @ Pk).T
        xs[k] = run.x[k] + C @ (xs[k + 1] - run.x_prior[k + 1])
        Ps[k] = Pk + C @ (Ps[k + 1] - Pp) @ C.T
        if lower is not None and upper is not None:
            nq = lower.size
            xs[k, :nq] = np.clip(xs[k, :nq], lower, upper)
    sd = np.sqrt(np.clip(np.einsum("nii->ni", Ps), 0.0, None))
    return xs, sd
