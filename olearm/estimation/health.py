"""Sensor health: fault detection and isolation, channel by channel and step by step.

Each polling cycle, before the update, every channel's reading is checked against what a
sensor on an arm can do; after the update, against the filter (its innovation). A channel
that fails is left out of the update and flagged; the flags are kept per step in the
:class:`~olearm.estimation.estimate.Estimate` and counted. The detectors:

=========== ===== =================================================================
flag        bit   meaning
=========== ===== =================================================================
gated       0x01  the innovation gate rejected the reading this step
faulty      0x02  the gate rejected it ``max_rejects`` times in a row: declared faulty,
                  left out (never forced in) until it passes the gate for ``recover_s``
stuck       0x04  the reading has not changed for ``stuck_ole_s`` (an OLE, while the
                  arm moves) or ``stuck_accel_s`` (an accelerometer, whose noise moves
                  it every sample): left out while it stays unchanged
jump        0x08  a step no arm makes: an OLE faster than ``jump_ole_rad_s`` (an
                  encoder slip: the channel is then held faulty until it is
                  consistent again), a specific force changing by ``jump_accel_m_s2``
                  in one step (that sample is left out)
implausible 0x10  a reading no arm gives: an OLE angle beyond its joint's limits by
                  more than 30°, |f| outside ``accel_norm_range_m_s2``
saturated   0x20  the accelerometer hit its rail
dead        0x40  the node has been silent for ``dead_node_s``
=========== ===== =================================================================

Per step there are also global flags (``STEP_FLAGS``): ``rest`` (the arm at rest),
``restarted`` (the filter started afresh). What a faulty channel leaves out the state
covariance shows: the joints it informed get the SD the remaining sensors give them.
Memory and work per step do not depend on the recording's length.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from olearm.estimation.config import EkfConfig
from olearm.sensors.channels import ChannelLayout

__all__ = [
    "FLAG_BITS",
    "STEP_FLAGS",
    "SensorHealth",
    "describe_flags",
    "judge_kernel",
    "screen_kernel",
]

FLAG_BITS: dict[str, int] = {
    "gated": 0x01,
    "faulty": 0x02,
    "stuck": 0x04,
    "jump": 0x08,
    "implausible": 0x10,
    "saturated": 0x20,
    "dead": 0x40,
}
"""Per-channel fault flags (see the module docstring)."""
STEP_FLAGS: dict[str, int] = {"rest": 0x01, "restarted": 0x02}
"""Per-step flags."""


def describe_flags(flags: np.ndarray, layout: ChannelLayout) -> list[str]:
    """Per-step text of channel flags (n, n_channels): ``"ole_elbow:stuck+faulty;..."``,
    ``""`` where nothing is flagged."""
    out = []
    for row in np.atleast_2d(np.asarray(flags, np.int64)):
        parts = []
        for name, v in zip(layout.names, row, strict=True):
            if v:
                parts.append(name + ":" + "+".join(k for k, b in FLAG_BITS.items() if v & b))
        out.append(";".join(parts))
    return out


@njit(cache=True)
def screen_kernel(
    z: np.ndarray,
    offsets: np.ndarray,
    sizes: np.ndarray,
    kind_ole: np.ndarray,
    readable: np.ndarray,
    plausible: np.ndarray,
    saturated: np.ndarray,
    node_present: np.ndarray,
    at_rest: bool,
    last: np.ndarray,
    last_age: np.ndarray,
    unchanged: np.ndarray,
    silent: np.ndarray,
    faulty: np.ndarray,
    passes: np.ndarray,
    stuck_steps: np.ndarray,
    dead_steps: int,
    jump_ole: float,
    jump_acc: float,
    norm_lo: float,
    norm_hi: float,
    use: np.ndarray,
    flags: np.ndarray,
) -> None:
    """The checks on one step's readings (:meth:`SensorHealth.screen`), in place."""
    n = offsets.size
    for i in range(n):
        f = 0
        silent[i] = 0 if node_present[i] else silent[i] + 1
        if silent[i] >= dead_steps:
            f |= 0x40
        if saturated[i]:
            f |= 0x20
        if readable[i] and not plausible[i]:
            f |= 0x10
        if readable[i]:
            o, m = offsets[i], sizes[i]
            fresh = True
            same = True
            d2 = 0.0
            for r in range(m):
                if not np.isfinite(last[o + r]):
                    fresh = False
                d = z[o + r] - last[o + r]
                if d != 0.0:
                    same = False
                d2 += d * d
            same = same and fresh
            unchanged[i] = unchanged[i] + 1 if same else 0
            if fresh and not same and plausible[i]:
                if kind_ole[i]:
                    big = np.sqrt(d2) > jump_ole * (1 + last_age[i])
                else:
                    big = np.sqrt(d2) > jump_acc
                if big:  # an encoder that slipped stays out until consistent again
                    f |= 0x08
                    if kind_ole[i]:
                        faulty[i] = True
                        passes[i] = 0
            if not kind_ole[i] and plausible[i]:
                nn = 0.0
                for r in range(m):
                    nn += z[o + r] * z[o + r]
                nn = np.sqrt(nn)
                if nn < norm_lo or nn > norm_hi:
                    f |= 0x10
            if unchanged[i] >= stuck_steps[i] and (not kind_ole[i] or not at_rest):
                f |= 0x04
            for r in range(m):
                last[o + r] = z[o + r]
            last_age[i] = 0
        else:
            last_age[i] += 1
            unchanged[i] = 0
        if faulty[i]:
            f |= 0x02
        flags[i] = f
        use[i] = readable[i] and plausible[i] and (f & 0x1E) == 0


@njit(cache=True)
def judge_kernel(
    tested: np.ndarray,
    rejected: np.ndarray,
    d2: np.ndarray,
    thr: np.ndarray,
    rejects: np.ndarray,
    passes: np.ndarray,
    faulty: np.ndarray,
    max_rejects: int,
    recover: int,
    newly: np.ndarray,
) -> None:
    """The innovation state machine of one step (:meth:`SensorHealth.judge`), in place."""
    for i in range(tested.size):
        newly[i] = False
        if not tested[i]:
            continue
        failed = rejected[i] or d2[i] > thr[i]
        if failed:
            rejects[i] += 1
            passes[i] = 0
        else:
            rejects[i] = 0
            if faulty[i]:
                passes[i] += 1
        if not faulty[i] and rejects[i] >= max_rejects:
            faulty[i] = True
            newly[i] = True
            passes[i] = 0
        elif faulty[i] and passes[i] >= recover:
            faulty[i] = False
            passes[i] = 0
            rejects[i] = 0


class SensorHealth:
    """The fault detectors and each channel's state (module docstring).

    Args:
        layout: the channels.
        cfg: the thresholds (:class:`~olearm.estimation.config.EkfConfig`).
        dt: polling period [s].
        node_of_channel: the node index (0-based column of ``Measurements.present``) of
            each channel.
    """

    def __init__(
        self, layout: ChannelLayout, cfg: EkfConfig, dt: float, node_of_channel: np.ndarray
    ) -> None:
        self.layout = layout
        n = len(layout)
        self.kind_ole = np.array([c.kind == "ole" for c in layout.channels])
        self.kind_acc = np.array([c.kind == "accel" for c in layout.channels])
        self.node = np.asarray(node_of_channel, np.int64)
        self.max_rejects = int(cfg.max_rejects)
        self.recover = max(1, round(cfg.recover_s / dt))
        self.stuck_steps = np.where(
            self.kind_ole,
            max(2, round(cfg.stuck_ole_s / dt)),
            max(2, round(cfg.stuck_accel_s / dt)),
        ).astype(np.int64)
        self.dead_steps = max(1, round(cfg.dead_node_s / dt))
        self.jump_ole = cfg.jump_ole_rad_s * dt
        self.jump_acc = cfg.jump_accel_m_s2
        self.norm_lo, self.norm_hi = (float(v) for v in cfg.accel_norm_range_m_s2)
        self._rows = [layout.rows(i) for i in range(n)]
        self.reset()

    def reset(self) -> None:
        """Forget every channel's history (a new recording)."""
        n = len(self.layout)
        self.rejects = np.zeros(n, np.int64)
        self.passes = np.zeros(n, np.int64)
        self.faulty = np.zeros(n, bool)
        self.unchanged = np.zeros(n, np.int64)
        self.silent = np.zeros(n, np.int64)
        self.last = np.full(self.layout.n_rows, np.nan)
        self.last_age = np.zeros(n, np.int64)
        self._use = np.zeros(n, bool)
        self._flags = np.zeros(n, np.uint8)
        self._newly = np.zeros(n, bool)

    def screen(
        self,
        z: np.ndarray,
        readable: np.ndarray,
        plausible: np.ndarray,
        saturated: np.ndarray,
        present: np.ndarray,
        at_rest: bool,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The checks on the readings themselves, before the update.

        Args:
            z: the stacked readings (n_rows,).
            readable: channels with a finite reading from a node that replied (and not
                saturated) (n_channels,).
            plausible: channels whose reading an arm could give (n_channels,).
            saturated: accelerometer channels on their rail (n_channels,).
            present: which nodes replied (n_nodes,).
            at_rest: whether the rest detector holds the arm still.

        Returns:
            The channels to use (n_channels,) bool and their flags (n_channels,) uint8 (a
            view the next step overwrites: copy it to keep it).
        """
        screen_kernel(
            z,
            self.layout.offsets,
            self.layout.sizes,
            self.kind_ole,
            readable,
            plausible,
            saturated,
            np.asarray(present, bool)[self.node],
            bool(at_rest),
            self.last,
            self.last_age,
            self.unchanged,
            self.silent,
            self.faulty,
            self.passes,
            self.stuck_steps,
            self.dead_steps,
            self.jump_ole,
            self.jump_acc,
            self.norm_lo,
            self.norm_hi,
            self._use,
            self._flags,
        )
        return self._use, self._flags

    def judge(
        self, tested: np.ndarray, rejected: np.ndarray, d2: np.ndarray, thr: np.ndarray
    ) -> np.ndarray:
        """The innovation state machine, after the update.

        Args:
            tested: channels whose innovation was tested this step (n_channels,).
            rejected: channels the gate rejected among those used (n_channels,).
            d2: each tested channel's squared Mahalanobis distance (n_channels,), including
                those left out as faulty (tested against the prediction alone).
            thr: each channel's gate threshold (n_channels,).

        Returns:
            The channels newly declared faulty (n_channels,) (a view, as in
            :meth:`screen`).
        """
        judge_kernel(
            tested,
            rejected,
            d2,
            thr,
            self.rejects,
            self.passes,
            self.faulty,
            self.max_rejects,
            self.recover,
            self._newly,
        )
        return self._newly
