"""Rest detection from the sensors, causal and one step at a time (offline and live alike).

The arm is at rest when, over the trailing window of ``rest_window_s``, every OLE angle's
least-squares slope is below ``rest_ole_rate_rad_s`` and every module's specific force stays
within ``rest_accel_m_s2`` RMS of its window mean (a zero-velocity detector, as in
pedestrian navigation, on the signals this tracker has). Rest starts when the larger of the
two statistics (each divided by its threshold) is below 1, and lasts while it is below
``rest_hysteresis``; a sample far from its window's mean (``rest_exit_ole_rad``,
``rest_exit_accel_m_s2``) ends it at once, since a window's statistics lag the onset of a
movement by about half the window.

What the filter does at rest (``docs/estimation.md``): the joint rates and accelerations
are held at zero and the angles follow a slow random walk, no neutral-pose prior joins the
update, and a joint gravity cannot see keeps its last value (its SD growing with the time
it has been blind) instead of wandering.

Channels that are absent, unusable or declared faulty do not take part: a channel counts
only with at least half its window fresh, and without any such channel there is no rest.
Each step costs O(window) in a compiled kernel; the memory is the window, whatever the
recording's length.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["RestDetector", "rest_step"]


@njit(cache=True)
def _fresh_sums(
    buf_acc: np.ndarray, fresh_acc: np.ndarray, m: int, newest: int, count: int
) -> tuple[int, float, float, float]:
    """Module m's fresh samples among the ``count`` buffered back from ``newest``: how many,
    and the sums of their three axes."""
    n = buf_acc.shape[0]
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    c = 0
    for k in range(count):
        i = (newest - k) % n
        if fresh_acc[i, m]:
            s0 += buf_acc[i, m, 0]
            s1 += buf_acc[i, m, 1]
            s2 += buf_acc[i, m, 2]
            c += 1
    return c, s0, s1, s2


@njit(cache=True)
def rest_step(
    buf_ole: np.ndarray,
    buf_acc: np.ndarray,
    fresh_ole: np.ndarray,
    fresh_acc: np.ndarray,
    pos: int,
    filled: int,
    z_ole: np.ndarray,
    ok_ole: np.ndarray,
    z_acc: np.ndarray,
    ok_acc: np.ndarray,
    dt: float,
    thr: np.ndarray,
    was_rest: bool,
) -> bool:
    """One step of the detector: writes the new samples into the ring buffers at ``pos``
    (a channel without a usable sample repeats its last value, marked not fresh) and
    returns the rest flag.

    Args:
        buf_ole: (N, n_ole) ring buffer of OLE angles [rad].
        buf_acc: (N, n_acc, 3) ring buffer of specific forces [m/s²].
        fresh_ole: (N, n_ole) whether each buffered OLE sample was measured.
        fresh_acc: (N, n_acc) the same for the modules.
        pos: where the new sample goes.
        filled: how many samples the buffer holds after this one (<= N).
        z_ole, ok_ole: the step's OLE angles and their usability.
        z_acc, ok_acc: its specific forces (n_acc, 3) and their usability.
        dt: time step [s].
        thr: [ole rate rad/s, accel RMS m/s², hysteresis, exit ole rad, exit accel m/s²].
        was_rest: the previous step's flag.
    """
    n = buf_ole.shape[0]
    prev = (pos - 1) % n
    exit_now = False
    n_ole = buf_ole.shape[1]
    n_acc = buf_acc.shape[1]
    # the jump test compares the new sample with the mean of the window before it
    for j in range(n_ole):
        if ok_ole[j] and filled > 1:
            s = 0.0
            c = 0
            for k in range(filled - 1):
                i = (prev - k) % n
                if fresh_ole[i, j]:
                    s += buf_ole[i, j]
                    c += 1
            if c > 0 and abs(z_ole[j] - s / c) > thr[3]:
                exit_now = True
    for m in range(n_acc):
        if ok_acc[m] and filled > 1:
            c, s0, s1, s2 = _fresh_sums(buf_acc, fresh_acc, m, prev, filled - 1)
            if c > 0:
                d0 = z_acc[m, 0] - s0 / c
                d1 = z_acc[m, 1] - s1 / c
                d2 = z_acc[m, 2] - s2 / c
                if d0 * d0 + d1 * d1 + d2 * d2 > thr[4] * thr[4]:
                    exit_now = True
    for j in range(n_ole):
        if ok_ole[j]:
            buf_ole[pos, j] = z_ole[j]
            fresh_ole[pos, j] = True
        else:
            buf_ole[pos, j] = buf_ole[prev, j]
            fresh_ole[pos, j] = False
    for m in range(n_acc):
        if ok_acc[m]:
            for a in range(3):
                buf_acc[pos, m, a] = z_acc[m, a]
            fresh_acc[pos, m] = True
        else:
            for a in range(3):
                buf_acc[pos, m, a] = buf_acc[prev, m, a]
            fresh_acc[pos, m] = False
    if filled < n // 2 or exit_now:
        return False
    stat = 0.0
    counted = 0
    for j in range(n_ole):
        # least-squares slope over the fresh samples of the window
        st = 0.0
        sy = 0.0
        c = 0
        for k in range(filled):
            i = (pos - k) % n
            if fresh_ole[i, j]:
                st += -k * dt
                sy += buf_ole[i, j]
                c += 1
        if 2 * c < filled:
            continue
        tm = st / c
        ym = sy / c
        num = 0.0
        den = 0.0
        for k in range(filled):
            i = (pos - k) % n
            if fresh_ole[i, j]:
                dtk = -k * dt - tm
                num += dtk * (buf_ole[i, j] - ym)
                den += dtk * dtk
        if den > 0:
            stat = max(stat, abs(num / den) / thr[0])
            counted += 1
    for m in range(n_acc):
        c, s0, s1, s2 = _fresh_sums(buf_acc, fresh_acc, m, pos, filled)
        if 2 * c < filled:
            continue
        s0 /= c
        s1 /= c
        s2 /= c
        v = 0.0
        for k in range(filled):
            i = (pos - k) % n
            if fresh_acc[i, m]:
                d0 = buf_acc[i, m, 0] - s0
                d1 = buf_acc[i, m, 1] - s1
                d2 = buf_acc[i, m, 2] - s2
                v += d0 * d0 + d1 * d1 + d2 * d2
        stat = max(stat, np.sqrt(v / c) / thr[1])
        counted += 1
    if counted == 0:
        return False
    return stat < (thr[2] if was_rest else 1.0)


class RestDetector:
    """The causal rest detector (module docstring), one polling cycle at a time.

    Args:
        n_ole: OLE channels.
        n_acc: accelerometer channels.
        dt: time step [s].
        window_s: trailing window [s].
        ole_rate_rad_s: OLE slope threshold [rad/s].
        accel_m_s2: module RMS spread threshold [m/s²].
        hysteresis: rest lasts while the statistic is below this multiple of 1.
        exit_ole_rad: a new OLE sample this far from its window's mean ends rest [rad].
        exit_accel_m_s2: the same for a module's specific force [m/s²].
    """

    def __init__(
        self,
        n_ole: int,
        n_acc: int,
        dt: float,
        window_s: float,
        ole_rate_rad_s: float,
        accel_m_s2: float,
        hysteresis: float,
        exit_ole_rad: float,
        exit_accel_m_s2: float,
    ) -> None:
        self.n = max(3, round(window_s / dt))
        self.dt = float(dt)
        self.thr = np.array([ole_rate_rad_s, accel_m_s2, hysteresis, exit_ole_rad, exit_accel_m_s2])
        self._buf_ole = np.zeros((self.n, n_ole))
        self._buf_acc = np.zeros((self.n, n_acc, 3))
        self._fresh_ole = np.zeros((self.n, n_ole), bool)
        self._fresh_acc = np.zeros((self.n, n_acc), bool)
        self.reset()

    def reset(self) -> None:
        """Forget the window (after a restart of the filter)."""
        self._pos = -1
        self._filled = 0
        self.rest = False
        self._fresh_ole[:] = False
        self._fresh_acc[:] = False

    def step(
        self, z_ole: np.ndarray, ok_ole: np.ndarray, z_acc: np.ndarray, ok_acc: np.ndarray
    ) -> bool:
        """Add one cycle's readings (OLE angles (n_ole,) [rad], specific forces (n_acc, 3)
        [m/s²], and which of them may be used) and return whether the arm is at rest."""
        self._pos = (self._pos + 1) % self.n
        self._filled = min(self._filled + 1, self.n)
        self.rest = bool(
            rest_step(
                self._buf_ole,
                self._buf_acc,
                self._fresh_ole,
                self._fresh_acc,
                self._pos,
                self._filled,
                z_ole,
                ok_ole,
                z_acc,
                ok_acc,
                self.dt,
                self.thr,
                self.rest,
            )
        )
        return self.rest
