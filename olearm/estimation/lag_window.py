"""Rauch-Tung-Striebel smoothing over an EKF pass (filterpy has none for the EKF): full,
fixed-lag, offline or step by step, in bounded memory.

Every smoother here is :class:`LagWindow`: push each step's prior and posterior as the
filter makes them; a step is handed back smoothed once ``lag`` more steps have come, by the
RTS recursion run back from the newest step::

    C_k = P_k F_{k+1}ᵀ (P⁻_{k+1})⁻¹
    x^s_k = x_k + C_k (x^s_{k+1} - x⁻_{k+1}),   P^s_k = P_k + C_k (P^s_{k+1} - P⁻_{k+1}) C_kᵀ

with F_{k+1} the transition the filter used into step k + 1 (the rest model's at rest), and
C = 0 across a restart. ``batch`` steps are handed back per backward sweep: 1 for the
fixed-lag estimate a live view delayed by ``lag`` can show; many for the offline smoother,
which keeps at most ``lag + batch`` steps however long the recording is (on a recording of
at most that many steps it is the full RTS smoother exactly; longer, each step still has
``lag`` steps of the future in it).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from olearm.errors import OlearmError

__all__ = ["SMOOTHER_WINDOW_STEPS", "FixedLagWindow", "LagWindow"]

T = TypeVar("T")

SMOOTHER_WINDOW_STEPS = 2000
"""The offline smoother's lag and batch [steps]: it keeps at most twice this many steps (about
80 MB with the default state); recordings up to that are smoothed exactly."""


@dataclass
class _Step(Generic[T]):
    x: np.ndarray
    P: np.ndarray
    x_prior: np.ndarray
    P_prior: np.ndarray
    tag: T | None
    C: np.ndarray | None = None  # gain to the next step


class LagWindow(Generic[T]):
    """RTS smoothing one filter step at a time (module docstring).

    Args:
        F: the filter's transition matrix (n, n).
        lag_steps: each step is handed back once this many later steps have come (>= 0).
        lower: joint lower limits [rad] to enforce on the smoothed angles.
        upper: joint upper limits [rad].
        F_rest: the transition at rest (steps pushed with ``rest=True``); F if None.
        batch: steps handed back per backward sweep (>= 1).
    """

    def __init__(
        self,
        F: np.ndarray,
        lag_steps: int,
        lower: np.ndarray | None = None,
        upper: np.ndarray | None = None,
        *,
        F_rest: np.ndarray | None = None,
        batch: int = 1,
    ) -> None:
        if lag_steps < 0:
            raise OlearmError(f"lag_steps must be >= 0, got {lag_steps}")
        if batch < 1:
            raise OlearmError(f"batch must be >= 1, got {batch}")
        self.F = np.asarray(F, float)
        self.F_rest = self.F if F_rest is None else np.asarray(F_rest, float)
        self.lag = int(lag_steps)
        self.batch = int(batch)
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
        rest: bool = False,
    ) -> list[tuple[T, np.ndarray, np.ndarray]]:
        """Add the newest step; return the steps now ``lag`` back, smoothed, that have tags.

        Args:
            x_prior, P_prior: the step's prior (for a restart: its start state).
            x_post, P_post: its posterior.
            tag: what to hand back with the smoothed step (None: not handed back).
            restarted: the filter restarted at this step, so nothing flows back from it.
            rest: the filter predicted into this step with the rest model.

        Returns:
            [(tag, x_s (n,), P_s (n, n)), ...], oldest first. The arrays are copied on the
            way in.
        """
        if self._steps:
            prev = self._steps[-1]
            F = self.F_rest if rest else self.F
            prev.C = np.zeros_like(F) if restarted else np.linalg.solve(P_prior, F @ prev.P).T
        self._steps.append(_Step(x_post.copy(), P_post.copy(), x_prior.copy(), P_prior.copy(), tag))
        if len(self._steps) >= self.lag + self.batch:
            return self._emit(len(self._steps) - self.lag)
        return []

    def drain(self) -> list[tuple[T, np.ndarray, np.ndarray]]:
        """The steps still waiting, smoothed with the steps there are after them."""
        return self._emit(len(self._steps))

    def _emit(self, count: int) -> list[tuple[T, np.ndarray, np.ndarray]]:
        """Sweep back from the newest step and hand back the ``count`` oldest."""
        if count <= 0:
            return []
        steps = self._steps
        n = len(steps)
        x, P = steps[-1].x, steps[-1].P
        out: list[tuple[T, np.ndarray, np.ndarray]] = []
        if n - 1 < count and steps[-1].tag is not None:
            out.append((steps[-1].tag, np.array(x), np.array(P)))
        for j in range(n - 2, -1, -1):
            st, nxt = steps[j], steps[j + 1]
            assert st.C is not None
            x = st.x + st.C @ (x - nxt.x_prior)
            P = st.P + st.C @ (P - nxt.P_prior) @ st.C.T
            if self.lower is not None and self.upper is not None:
                x[: self.lower.size] = np.clip(x[: self.lower.size], self.lower, self.upper)
            if j < count and st.tag is not None:
                out.append((st.tag, np.array(x), np.array(P)))
        for _ in range(count):
            steps.popleft()
        out.reverse()
        return out


class FixedLagWindow(LagWindow[T]):
    """A :class:`LagWindow` handing back one step per push (what live tracking with a lag
    uses)."""

    def __init__(
        self,
        F: np.ndarray,
        lag_steps: int,
        lower: np.ndarray | None = None,
        upper: np.ndarray | None = None,
        *,
        F_rest: np.ndarray | None = None,
    ) -> None:
        super().__init__(F, lag_steps, lower, upper, F_rest=F_rest, batch=1)
