"""Rauch-Tung-Striebel smoother over an EKF pass (filterpy has none for the EKF), full or
fixed-lag, offline or step by step (:class:`FixedLagWindow`, what live tracking uses)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from olearm.errors import OlearmError
from olearm.estimation.ekf import FilterRun

__all__ = ["FixedLagWindow", "fixed_lag_smooth", "rts_smooth"]

T = TypeVar("T")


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
    C, first = _gains(run)
    n = run.x.shape[0]
    xs = run.x.copy()
    Ps = run.P_post.copy()  # type: ignore[union-attr]
    for k in range(n - 2, first - 1, -1):
        xs[k], Ps[k] = _back_step(run, C, k, xs[k + 1], Ps[k + 1], lower, upper)
    sd = np.sqrt(np.clip(np.einsum("nii->ni", Ps), 0.0, None))
    return xs, sd


def _require_covariances(run: FilterRun) -> None:
    if run.P_post is None or run.P_prior is None or run.x_prior is None or run.F is None:
        raise OlearmError("the forward pass did not keep covariances (keep_covariances=True)")


def _gains(run: FilterRun) -> tuple[np.ndarray, int]:
    """Smoother gains C_k = P_k F' (P⁻_{k+1})⁻¹ for every step after the first, and that step."""
    _require_covariances(run)
    assert run.P_post is not None and run.P_prior is not None and run.F is not None
    first = int(run.info.get("first_step", 0))
    C = np.zeros_like(run.P_post)
    restarted = run.restarted if run.restarted.size else np.zeros(run.x.shape[0], bool)
    for k in range(first, run.x.shape[0] - 1):
        if not restarted[k + 1]:  # across a restart no information flows back: C = 0
            C[k] = np.linalg.solve(run.P_prior[k + 1], run.F @ run.P_post[k]).T
    return C, first


def _back_step(
    run: FilterRun,
    C: np.ndarray,
    k: int,
    x_next: np.ndarray,
    P_next: np.ndarray,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """One RTS step: the smoothed state and covariance at k from those at k + 1."""
    assert run.P_post is not None and run.P_prior is not None and run.x_prior is not None
    x = run.x[k] + C[k] @ (x_next - run.x_prior[k + 1])
    P = run.P_post[k] + C[k] @ (P_next - run.P_prior[k + 1]) @ C[k].T
    if lower is not None and upper is not None:
        x[: lower.size] = np.clip(x[: lower.size], lower, upper)
    return x, P


def fixed_lag_smooth(
    run: FilterRun,
    lag_steps: int,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-lag smoothed states and SDs: step k estimated from the data up to k + lag.

    The RTS recursion of :func:`rts_smooth` run back from step k + L to k only, so the
    estimate at k uses no measurement later than k + L: what a live tracker delayed by L
    steps could show (the steps go through :class:`FixedLagWindow`, as live). L = 0 is the
    filter; L >= n is the full RTS smoother. Uses the same forward
    pass (``keep_covariances=True``).

    Args:
        run: the forward pass.
        lag_steps: the lag L [steps], >= 0.
        lower: joint lower limits [rad] to enforce on the smoothed angles.
        upper: joint upper limits [rad].

    Returns:
        x_L (n, dim_x) and sd_L (n, dim_x); the last L steps, which have less than L steps
        after them, are smoothed with what there is.
    """
    _require_covariances(run)
    assert run.x_prior is not None and run.P_prior is not None and run.P_post is not None
    assert run.F is not None
    window: FixedLagWindow[int] = FixedLagWindow(run.F, lag_steps, lower, upper)
    xs_all = run.x.copy()
    sd_all = run.sd.copy()
    out: list[tuple[int, np.ndarray, np.ndarray]] = []
    restarted = run.restarted if run.restarted.size else np.zeros(run.x.shape[0], bool)
    for k in range(int(run.info.get("first_step", 0)), run.x.shape[0]):
        out += window.push(
            run.x_prior[k], run.P_prior[k], run.x[k], run.P_post[k], k, bool(restarted[k])
        )
    for k, x, P in out + window.drain():
        xs_all[k] = x
        sd_all[k] = np.sqrt(np.clip(np.diag(P), 0.0, None))
    return xs_all, sd_all


@dataclass
class _Step(Generic[T]):
    x: np.ndarray
    P: np.ndarray
    x_prior: np.ndarray
    P_prior: np.ndarray
    tag: T | None
    C: np.ndarray | None = None  # gain to the next step


class FixedLagWindow(Generic[T]):
    """Fixed-lag RTS smoothing one filter step at a time.

    Push each step's prior and posterior as the filter makes them; once L more steps have
    come, the step is handed back smoothed over them (the same recursion as
    :func:`fixed_lag_smooth`, tested equal). Each step carries a tag (what the caller needs
    to report it, or None for a step not to report, e.g. a cycle predicted through).

    Args:
        F: the filter's transition matrix (n, n).
        lag_steps: the lag L [steps], >= 0.
        lower: joint lower limits [rad] to enforce on the smoothed angles.
        upper: joint upper limits [rad].
    """

    def __init__(
        self,
        F: np.ndarray,
        lag_steps: int,
        lower: np.ndarray | None = None,
        upper: np.ndarray | None = None,
    ) -> None:
        if lag_steps < 0:
            raise OlearmError(f"lag_steps must be >= 0, got {lag_steps}")
        self.F = np.asarray(F, float)
        self.lag = int(lag_steps)
        self.lower, self.upper = lower, upper
        self._steps: deque[_Step[T]] = deque()

    def __len__(self) -> int:
        return len(self._steps)

    def push(
        self,
        x_prior: np.ndarray,
        P_prior: np.ndarray,
        x_post: np.ndarray,
        P_post: np.ndarray,
        tag: T | None,
        restarted: bool = False,
    ) -> list[tuple[T, np.ndarray, np.ndarray]]:
        """Add the newest step; return the step L back, smoothed, if it has a tag.

        Args:
            x_prior, P_prior: the step's prior (for a restart: its start state).
            x_post, P_post: its posterior.
            tag: what to hand back with the smoothed step (None: not handed back).
            restarted: the filter restarted at this step, so nothing flows back from it.

        Returns:
            [] or [(tag, x_s (n,), P_s (n, n))]. The arrays are copied on the way in.
        """
        if self._steps:
            prev = self._steps[-1]
            prev.C = (
                np.zeros_like(self.F) if restarted else np.linalg.solve(P_prior, self.F @ prev.P).T
            )
        self._steps.append(_Step(x_post.copy(), P_post.copy(), x_prior.copy(), P_prior.copy(), tag))
        return self._emit() if len(self._steps) > self.lag else []

    def drain(self) -> list[tuple[T, np.ndarray, np.ndarray]]:
        """The steps still waiting, smoothed with the steps there are after them."""
        out: list[tuple[T, np.ndarray, np.ndarray]] = []
        while self._steps:
            out += self._emit()
        return out

    def _emit(self) -> list[tuple[T, np.ndarray, np.ndarray]]:
        oldest = self._steps.popleft()
        if oldest.tag is None:
            return []
        chain = [oldest, *self._steps]
        x, P = chain[-1].x, chain[-1].P
        for j in range(len(chain) - 2, -1, -1):
            st, nxt = chain[j], chain[j + 1]
            assert st.C is not None
            x = st.x + st.C @ (x - nxt.x_prior)
            P = st.P + st.C @ (P - nxt.P_prior) @ st.C.T
            if self.lower is not None and self.upper is not None:
                x[: self.lower.size] = np.clip(x[: self.lower.size], self.lower, self.upper)
        return [(oldest.tag, np.array(x), np.array(P))]
