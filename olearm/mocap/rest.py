"""Rest phases of a motion-capture trial: the hand still on the table before the task's first
and after its last sustained movement.

This labels the truth (which samples of a benchmark trial are "at rest"), from the markers:
it looks at the whole trial at once. The tracker's own rest detector is causal and sees only
its sensors (:mod:`olearm.estimation.rest`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.signal import butter, filtfilt, savgol_filter
from scipy.spatial.transform import Rotation

__all__ = [
    "REST_ANG_SPEED_DEG_S",
    "REST_MIN_MOVE_FRAMES",
    "REST_MIN_STILL_FRAMES",
    "REST_SPEED_M_S",
    "angular_speed_deg_s",
    "detect_rest",
]

FloatArray = NDArray[np.float64]

REST_SPEED_M_S = 0.02
"""Hand sensor-point speed below which the hand counts as still [m/s]."""
REST_ANG_SPEED_DEG_S = 15.0
"""Hand angular speed below which the hand counts as still [deg/s] (the unfiltered hand
cluster reads 9-20°/s at rest: its marker flicker)."""
REST_MIN_MOVE_FRAMES = 30
"""The task's movement runs from the first to the last run of at least this many frames that
are not still; shorter excursions (the hand settling) do not count."""
REST_MIN_STILL_FRAMES = 10
"""Still runs shorter than this are not rest."""


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    e = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(e == 1).tolist(), np.flatnonzero(e == -1).tolist(), strict=True))


def angular_speed_deg_s(rot: FloatArray, rate_hz: float, cutoff_hz: float = 4.0) -> FloatArray:
    """|ω| [deg/s] of a rotation sequence (n, 3, 3): its rotation vector relative to the mean
    orientation, low-passed (Butterworth, filtfilt) against marker flicker, then central
    differences of the rotation."""
    ref = Rotation.from_matrix(rot).mean()
    rv = np.unwrap((ref.inv() * Rotation.from_matrix(rot)).as_rotvec(), axis=0)
    b, a = butter(2, cutoff_hz / (rate_hz / 2))
    r = Rotation.from_rotvec(filtfilt(b, a, rv, axis=0))
    w = np.empty(len(rot))
    w[1:-1] = (r[:-2].inv() * r[2:]).magnitude() / (2 / rate_hz)
    w[0], w[-1] = w[1], w[-2]
    return np.asarray(np.degrees(w))


def detect_rest(
    p_hand: FloatArray,
    R_hand: FloatArray,
    rate_hz: float,
    speed_m_s: float = REST_SPEED_M_S,
    ang_speed_deg_s: float = REST_ANG_SPEED_DEG_S,
    min_move: int = REST_MIN_MOVE_FRAMES,
    min_still: int = REST_MIN_STILL_FRAMES,
) -> NDArray[np.bool_]:
    """The start and end rest phases of a trial.

    Still = the hand's sensor-point speed (Savitzky-Golay first derivative, 21 samples) below
    ``speed_m_s`` and its angular speed (:func:`angular_speed_deg_s`) below
    ``ang_speed_deg_s``. The movement spans the first to the last run of at least
    ``min_move`` frames that are not still; rest is the still frames outside it, in runs of
    at least ``min_still``.

    Args:
        p_hand: (n, 3) hand sensor-point positions [m].
        R_hand: (n, 3, 3) hand orientations.
        rate_hz: frame rate [Hz].

    Returns:
        (n,) rest mask.
    """
    n = len(p_hand)
    if n < 25:
        return np.zeros(n, bool)
    v = np.linalg.norm(savgol_filter(p_hand, 21, 2, deriv=1, delta=1 / rate_hz, axis=0), axis=1)
    still = (v < speed_m_s) & (angular_speed_deg_s(R_hand, rate_hz) < ang_speed_deg_s)
    moving = [(a, b) for a, b in _runs(~still) if b - a >= min_move]
    if not moving:
        return np.zeros(n, bool)
    cand = still.copy()
    cand[moving[0][0] : moving[-1][1]] = False
    mask = np.zeros(n, bool)
    for a, b in _runs(cand):
        if b - a >= min_still:
            mask[a:b] = True
    return mask
