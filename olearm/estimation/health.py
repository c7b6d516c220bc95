"""Sensor health: fault detection and isolation, channel by channel and step by step.

Each polling cycle, before the update, every channel's reading is checked against what a
sensor on an arm can do; after the update, against the filter (its innovation). A channel
that fails is left out of the update and flagged; the flags are kept per step in the
:class:`~olearm.estimation.estimate.Estimate` and counted. The detectors:

=========== ===== =================================================================
flag        bit   meaning
=========== ===== =================================================================
gated       0x01  the innovation gate rejected the reading this step
faulty      0x02  the gate rejected it ``max_rejects`` times in a row (an accelerometer),
                  or it jumped (an OLE): declared faulty, left out (never forced in)
                  until consistent with the prediction for ``recover_s`` (tested every
                  step, tighter than the gate, and only where the prediction is narrow
                  enough to tell: an OLE's innovation SD under ``recover_max_sd_rad`` or
                  a quarter of the jump that put it out)
stuck       0x04  the reading has not changed for ``stuck_ole_s`` (an OLE, while the
                  arm moves and the model puts the joint elsewhere, or for
                  ``stuck_ole_long_s`` while the arm moves) or
                  ``stuck_accel_s`` (an accelerometer, whose noise moves it every
                  sample): left out until it changes (also through a rest)
jump        0x08  a step faster than ``jump_ole_rad_s`` on an OLE (held out until the
                  next reading tells: back at the old level, a spike, nothing more; at
                  the new level, a slipped strip or a joint that really moved that
                  fast: the encoder's offset state
                  becomes as uncertain as the step, and the accelerometers resolve it
                  where they see the joint; the SD says so where they do not), a
                  specific force changing by ``jump_accel_m_s2`` in one step (that
                  sample is left out)
implausible 0x10  a reading no arm gives: an OLE angle beyond its joint's limits by
                  more than 30°, |f| outside ``accel_norm_range_m_s2``
saturated   0x20  the accelerometer hit its rail
dead        0x40  the node has been silent for ``dead_node_s``
reanchored  0x80  an OLE that passes its own checks (not stuck, no jump, plausible)
                  failed the gate ``max_rejects`` times in a row: the state, not the
                  encoder, has drifted (on real motion of six subjects every such case
                  was the state: the accelerometers' model mismatch pulling a joint they
                  barely see), so the joint is re-anchored on the encoder; or two
                  accelerometers or more were declared faulty at once: they agree with
                  each other and not with the state, so the filter restarts from the
                  sample's static fit (the step is flagged ``restarted``); or an
                  encoder the start could not read (absent in the first sample) arrives
                  and fails the gate: the start was a guess, so it starts again with it
=========== ===== =================================================================

Per step there are also global flags (``STEP_FLAGS``): ``rest`` (the arm at rest),
``restarted`` (the filter started afresh). What a faulty channel leaves out the state
covariance shows: the joints it informed get the SD the remaining sensors give them.
Memory and work per step do not depend on the recording's length.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.stats import chi2

from olearm.estimation.config import EkfConfig
from olearm.sensors.channels import ChannelLayout

__all__ = [
    "FLAG_BITS",
    "OUT_BITS",
    "REANCHOR_MAX_UNCHANGED",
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
    "reanchored": 0x80,
}
"""Per-channel fault flags (see the module docstring)."""

OUT_BITS = FLAG_BITS["faulty"] | FLAG_BITS["stuck"] | FLAG_BITS["implausible"] | FLAG_BITS["dead"]
"""The flags that put a channel out for longer than a sample (a single dropout, gated or
saturated sample is not a sensor lost: the covariance already says what it costs)."""
STEP_FLAGS: dict[str, int] = {"rest": 0x01, "restarted": 0x02}
"""Per-step flags."""
REANCHOR_MAX_UNCHANGED = 5
"""An OLE is only re-anchored on if its reading changed within this many steps (one that
does not move while the state does may be stuck: it waits for the stuck check)."""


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
    stuck_long: int,
    last_d2: np.ndarray,
    stuck_ole_d2: float,
    jump_size: np.ndarray,
    stuck_on: np.ndarray,
    jumped: np.ndarray,
    pending: np.ndarray,
    pre: np.ndarray,
    ole_offsets: bool,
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
        hold = False
        jumped[i] = 0.0
        silent[i] = 0 if node_present[i] else silent[i] + 1
        if silent[i] >= dead_steps:
            f |= 0x40
        if saturated[i]:
            f |= 0x20
        if readable[i] and not plausible[i]:
            f |= 0x10
        if readable[i] and plausible[i]:  # an impossible reading is not one of the arm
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
            if fresh and not same:
                if kind_ole[i]:
                    big = np.sqrt(d2) > jump_ole * (1 + last_age[i])
                else:
                    big = np.sqrt(d2) > jump_acc
                if kind_ole[i] and ole_offsets and pending[i]:
                    # after a jump: back at the old level (a spike), or staying (a slip)
                    dp = 0.0
                    for r in range(m):
                        dp += (z[o + r] - pre[o + r]) ** 2
                    dp = np.sqrt(dp)
                    if dp < np.sqrt(d2):  # nearer the old level than the new
                        pending[i] = False
                    elif not big:
                        pending[i] = False
                        jumped[i] = dp
                        f |= 0x08
                    else:
                        f |= 0x08
                        hold = True
                elif big:
                    f |= 0x08
                    if kind_ole[i]:
                        if ole_offsets:  # held out until the next reading tells which
                            pending[i] = True
                            for r in range(m):
                                pre[o + r] = last[o + r]
                            hold = True
                        else:  # no offset to carry it: out until consistent
                            if not faulty[i]:
                                jump_size[i] = np.sqrt(d2)
                            faulty[i] = True
                            passes[i] = 0
            elif kind_ole[i] and pending[i] and same:
                pending[i] = False  # the new level confirmed
                dp = 0.0
                for r in range(m):
                    dp += (z[o + r] - pre[o + r]) ** 2
                jumped[i] = np.sqrt(dp)
            if not kind_ole[i]:
                nn = 0.0
                for r in range(m):
                    nn += z[o + r] * z[o + r]
                nn = np.sqrt(nn)
                if nn < norm_lo or nn > norm_hi:
                    f |= 0x10
            if unchanged[i] == 0:
                stuck_on[i] = False
            elif unchanged[i] >= stuck_steps[i]:
                seen = last_d2[i] > stuck_ole_d2 or unchanged[i] >= stuck_long
                if not kind_ole[i] or (not at_rest and seen) or stuck_on[i]:
                    f |= 0x04
                    stuck_on[i] = True
            for r in range(m):
                last[o + r] = z[o + r]
            last_age[i] = 0
        else:  # a missing sample neither changes nor confirms a reading
            last_age[i] += 1
        if faulty[i]:
            f |= 0x02
        flags[i] = f
        out = 0x16 if kind_ole[i] and ole_offsets else 0x1E  # a jump its offset carries
        use[i] = readable[i] and plausible[i] and (f & out) == 0 and not hold


@njit(cache=True)
def judge_kernel(
    tested: np.ndarray,
    rejected: np.ndarray,
    d2: np.ndarray,
    thr: np.ndarray,
    recover_thr: np.ndarray,
    informative: np.ndarray,
    rejects: np.ndarray,
    passes: np.ndarray,
    faulty: np.ndarray,
    last_d2: np.ndarray,
    jump_size: np.ndarray,
    kind_ole: np.ndarray,
    unchanged: np.ndarray,
    max_rejects: int,
    recover: int,
    newly: np.ndarray,
    reanchor: np.ndarray,
) -> None:
    """The innovation state machine of one step (:meth:`SensorHealth.judge`), in place."""
    for i in range(tested.size):
        newly[i] = False
        reanchor[i] = False
        if not tested[i]:
            continue
        last_d2[i] = d2[i]
        failed = rejected[i] or d2[i] > thr[i]
        if failed:
            rejects[i] += 1
            passes[i] = 0
        else:
            rejects[i] = 0
            if faulty[i]:
                if d2[i] <= recover_thr[i] and informative[i]:
                    passes[i] += 1
                else:
                    passes[i] = 0
        if not faulty[i] and rejects[i] >= max_rejects:
            if kind_ole[i]:  # its own checks passed: the state left the encoder
                if unchanged[i] < REANCHOR_MAX_UNCHANGED:  # (a still reading may be stuck)
                    reanchor[i] = True
                rejects[i] = 0
            else:
                faulty[i] = True
                newly[i] = True
                passes[i] = 0
        elif faulty[i] and passes[i] >= recover:
            faulty[i] = False
            passes[i] = 0
            rejects[i] = 0
            jump_size[i] = 0.0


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
        self.recover_thr = np.array([chi2.ppf(cfg.recover_prob, c.size) for c in layout.channels])
        self.stuck_ole_d2 = float(cfg.stuck_ole_d2)
        self.stuck_long = max(2, round(cfg.stuck_ole_long_s / dt))
        self.ole_offsets = bool(cfg.ole_offset_states)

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
        self.last_d2 = np.zeros(n)
        self.jump_size = np.zeros(n)
        self.stuck_on = np.zeros(n, bool)
        self.jumped = np.zeros(n)
        self.pending = np.zeros(n, bool)
        self.pre = np.full(self.layout.n_rows, np.nan)
        self.reanchor = np.zeros(n, bool)
        self.unchanged = np.zeros(n, np.int64)
        self.silent = np.zeros(n, np.int64)
        self.last = np.full(self.layout.n_rows, np.nan)
        self.last_age = np.zeros(n, np.int64)
        self._use = np.zeros(n, bool)
        self._flags = np.zeros(n, np.uint8)
        self._newly = np.zeros(n, bool)

    def clear(self, which: np.ndarray) -> None:
        """Declare channels healthy again (the filter restarted: their failures were the
        state's)."""
        self.faulty[which] = False
        self.rejects[which] = 0
        self.passes[which] = 0
        self.jump_size[which] = 0.0
        self.stuck_on[which] = False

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
            self.stuck_long,
            self.last_d2,
            self.stuck_ole_d2,
            self.jump_size,
            self.stuck_on,
            self.jumped,
            self.pending,
            self.pre,
            self.ole_offsets,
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
        self,
        tested: np.ndarray,
        rejected: np.ndarray,
        d2: np.ndarray,
        thr: np.ndarray,
        informative: np.ndarray | None = None,
    ) -> np.ndarray:
        """The innovation state machine, after the update.

        Args:
            tested: channels whose innovation was tested this step (n_channels,).
            rejected: channels the gate rejected among those used (n_channels,).
            d2: each tested channel's squared Mahalanobis distance (n_channels,), including
                those left out as faulty (tested against the prediction alone).
            thr: each channel's gate threshold (n_channels,).
            informative: channels whose prediction is narrow enough for a pass to count
                toward recovery (n_channels,); all if None.

        Returns:
            The channels newly declared faulty (n_channels,) (a view, as in
            :meth:`screen`).
        """
        judge_kernel(
            tested,
            rejected,
            d2,
            thr,
            self.recover_thr,
            np.ones(len(self.layout), bool) if informative is None else informative,
            self.rejects,
            self.passes,
            self.faulty,
            self.last_d2,
            self.jump_size,
            self.kind_ole,
            self.unchanged,
            self.max_rejects,
            self.recover,
            self._newly,
            self.reanchor,
        )
        return self._newly
