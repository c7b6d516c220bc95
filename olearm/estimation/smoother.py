"""RTS smoothing of a whole forward pass kept in memory (``run_ekf(keep_covariances=True)``):
the full smoother and the fixed-lag one, both through the one recursion of
:class:`~olearm.estimation.lag_window.LagWindow` (which the tracker also runs step by step,
in bounded memory, offline and live)."""

from __future__ import annotations

import numpy as np

from olearm.errors import OlearmError
from olearm.estimation.ekf import FilterRun
from olearm.estimation.lag_window import FixedLagWindow, LagWindow

__all__ = ["fixed_lag_smooth", "rts_smooth"]


def _require_covariances(run: FilterRun) -> None:
    if run.P_post is None or run.P_prior is None or run.x_prior is None or run.F is None:
        raise OlearmError("the forward pass did not keep covariances (keep_covariances=True)")


def _smooth_run(run: FilterRun, window: LagWindow[int]) -> tuple[np.ndarray, np.ndarray]:
    _require_covariances(run)
    assert run.x_prior is not None and run.P_prior is not None and run.P_post is not None
    xs_all = run.x.copy()
    sd_all = run.sd.copy()
    n = run.x.shape[0]
    restarted = run.restarted if run.restarted.size else np.zeros(n, bool)
    rest = run.rest if run.rest.size else np.zeros(n, bool)
    out: list[tuple[int, np.ndarray, np.ndarray]] = []
    for k in range(int(run.info.get("first_step", 0)), n):
        out += window.push(
            run.x_prior[k], run.P_prior[k], run.x[k], run.P_post[k], k, bool(restarted[k]),
            bool(rest[k]),
        )  # fmt: skip
    for k, x, P in out + window.drain():
        xs_all[k] = x
        sd_all[k] = np.sqrt(np.clip(np.diag(P), 0.0, None))
    return xs_all, sd_all


def rts_smooth(
    run: FilterRun, lower: np.ndarray | None = None, upper: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed states and SDs from a forward pass run with ``keep_covariances=True``
    (the full RTS smoother, every step smoothed with all the data after it).

    Args:
        run: the forward pass.
        lower: joint lower limits [rad] to enforce on the smoothed angles.
        upper: joint upper limits [rad].

    Returns:
        x_s (n, dim_x) and sd_s (n, dim_x).
    """
    _require_covariances(run)
    assert run.F is not None
    n = run.x.shape[0]
    return _smooth_run(run, LagWindow(run.F, n, lower, upper, F_rest=run.F_rest, batch=1))


def fixed_lag_smooth(
    run: FilterRun,
    lag_steps: int,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-lag smoothed states and SDs: step k estimated from the data up to k + lag.

    What a live tracker delayed by ``lag_steps`` could show (the steps go through
    :class:`FixedLagWindow`, as live). L = 0 is the filter; L >= n the full RTS smoother.

    Args:
        run: the forward pass (``keep_covariances=True``).
        lag_steps: the lag L [steps], >= 0.
        lower: joint lower limits [rad] to enforce on the smoothed angles.
        upper: joint upper limits [rad].

    Returns:
        x_L (n, dim_x) and sd_L (n, dim_x); the last L steps, which have less than L steps
        after them, are smoothed with what there is.
    """
    _require_covariances(run)
    assert run.F is not None
    return _smooth_run(run, FixedLagWindow(run.F, lag_steps, lower, upper, F_rest=run.F_rest))
