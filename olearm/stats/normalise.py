"""Time normalisation of trials: each trial resampled to the same number of points in
normalised time, and trials stacked into a subject's data block (re-exported by
:mod:`olearm.stats`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from olearm.errors import OlearmError, ShapeError
from olearm.stats.intraclass import finite_array

__all__ = ["DEFAULT_N_POINTS", "stack_trials", "time_normalise"]

DEFAULT_N_POINTS = 1000
"""Samples per time-normalised trial (the paper records 1000 samples per trial)."""

FloatArray = NDArray[np.float64]


def time_normalise(
    trial: ArrayLike, n_points: int = DEFAULT_N_POINTS, t: ArrayLike | None = None
) -> FloatArray:
    """Resample one trial to ``n_points`` samples evenly spaced in normalised time.

    Normalised time runs from 0 (first sample) to 1 (last sample); values are linearly
    interpolated. Without ``t`` the samples are taken as evenly spaced in time.

    Args:
        trial: ``(n_samples,)`` or ``(n_samples, n_joints)`` values, any unit.
        n_points: number of output samples, at least 2.
        t: optional ``(n_samples,)`` strictly increasing sample times (any time unit).

    Returns:
        ``(n_points,)`` or ``(n_points, n_joints)`` array in the unit of ``trial``.

    Raises:
        ShapeError: ``trial`` is not 1-D or 2-D, or ``t`` does not match it.
        OlearmError: fewer than 2 samples, non-finite values, ``t`` not increasing,
            ``n_points < 2``.
    """
    arr = finite_array(trial, "trial", (1, 2))
    if n_points < 2:
        raise OlearmError(f"n_points must be at least 2, got {n_points}")
    n = arr.shape[0]
    if n < 2:
        raise OlearmError(f"trial: needs at least 2 samples to time-normalise, got {n}")
    if t is None:
        u = np.linspace(0.0, 1.0, n)
    else:
        tt = finite_array(t, "t", (1,))
        if tt.shape[0] != n:
            raise ShapeError("t", f"({n},)", tt.shape)
        if np.any(np.diff(tt) <= 0):
            raise OlearmError("t: sample times must be strictly increasing")
        u = (tt - tt[0]) / (tt[-1] - tt[0])
    grid = np.linspace(0.0, 1.0, n_points)
    if arr.ndim == 1:
        return np.interp(grid, u, arr)
    return np.stack([np.interp(grid, u, arr[:, j]) for j in range(arr.shape[1])], axis=1)


def stack_trials(
    trials: Sequence[ArrayLike],
    n_points: int = DEFAULT_N_POINTS,
    times: Sequence[ArrayLike | None] | None = None,
) -> FloatArray:
    """Time-normalise trials of possibly different lengths into one block.

    Args:
        trials: trials, each ``(n_samples_j, n_joints)`` (or ``(n_samples_j,)``), any unit;
            every trial must have the same number of joints.
        n_points: samples per normalised trial.
        times: optional per-trial sample times (entries may be None), see
            :func:`time_normalise`.

    Returns:
        ``(n_trials, n_points, n_joints)`` block; 1-D trials give ``n_joints = 1``.

    Raises:
        OlearmError: no trials, trials with different joint counts, or a bad trial.
    """
    if len(trials) == 0:
        raise OlearmError("trials: empty; a block needs at least one trial")
    if times is not None and len(times) != len(trials):
        raise OlearmError(f"times: {len(times)} entries for {len(trials)} trials")
    out = []
    for j, trial in enumerate(trials):
        t = None if times is None else times[j]
        x = time_normalise(trial, n_points, t)
        out.append(x[:, None] if x.ndim == 1 else x)
    widths = sorted({x.shape[1] for x in out})
    if len(widths) > 1:
        raise OlearmError(f"trials: different numbers of joints {widths}")
    return np.stack(out)
