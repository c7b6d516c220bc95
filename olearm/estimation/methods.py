"""The tracking methods by name (a module of its own so that listing them imports nothing)."""

from __future__ import annotations

__all__ = ["METHODS"]

METHODS: tuple[str, ...] = ("ekf", "smoother", "fixed_lag", "paper", "ekf_naive")
"""The methods of :func:`olearm.estimation.tracking.track`: the forward EKF, the RTS smoother
over it (offline), the fixed-lag smoother (what a live view delayed by ``fixed_lag_s`` can
show), the paper's closed-form method, and the EKF with finite-difference Jacobians (the
reference the fast path is timed against)."""
