"""Sensor faults injected into a recording, for tests and benchmarks of fault handling.

A :class:`SensorFault` says what breaks (its ``kind``), on which node and from when;
:func:`inject` returns a new :class:`~olearm.recording.model.Recording` (raw counts, as the
hardware would have recorded them with the fault) and never touches its input. Every fault
acts on the replies at or after ``start_s``; earlier replies are left exactly as they were.

Kinds (:data:`FAULT_KINDS`):

* ``frozen_encoder``: the OLE count sticks at its reading at ``start_s`` (the first reply
  at or after it).
* ``encoder_slip``: the encoder strip slips by ``size`` counts (default
  :data:`DEFAULT_SLIP_COUNTS`): a step added to every count from ``start_s`` on.
* ``frozen_accel``: all three accelerometer axes stick at their reading at ``start_s``.
* ``accel_zero``: accelerometer counts read 0 (0 g) from ``start_s`` on, on all axes or on
  ``axis`` only.
* ``dead_node``: the node never replies again: its replies from ``start_s`` on are removed.
* ``random_counts``: a broken ADC behind a valid CRC: encoder counts uniform over the
  encoder's plausible range (:func:`encoder_count_range`) and accelerometer counts uniform
  over the full count range (rails included), drawn by ``np.random.default_rng([seed,
  node])``.

:func:`affected_channels` names the filter channels (:mod:`olearm.sensors.channels`) a fault
hits.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable

import numpy as np

from olearm.arm.spec import JOINTS, MODULES
from olearm.calibration.model import NOMINAL_OLE_RADIUS_M
from olearm.errors import OlearmError
from olearm.recording.model import NODES, DeviceConstants, NodeStream, Recording
from olearm.sensors.channels import DEFAULT_LAYOUT, ChannelLayout

__all__ = [
    "DEFAULT_SLIP_COUNTS",
    "FAULT_KINDS",
    "SensorFault",
    "affected_channels",
    "encoder_count_range",
    "inject",
    "inject_all",
]

DEFAULT_SLIP_COUNTS = 500
"""Step of an ``encoder_slip`` without a ``size`` [counts] (10 mm at 0.02 mm/count)."""

_CHANNEL_KINDS: dict[str, tuple[str, ...]] = {
    "frozen_encoder": ("ole",),
    "encoder_slip": ("ole",),
    "frozen_accel": ("accel",),
    "accel_zero": ("accel",),
    "dead_node": ("ole", "accel"),
    "random_counts": ("ole", "accel"),
}
"""Fault kind -> the sensor channel kinds (keys of ``CHANNEL_KINDS``) it breaks."""

FAULT_KINDS: tuple[str, ...] = tuple(_CHANNEL_KINDS)
"""The fault kinds :class:`SensorFault` accepts."""

_REAL = (int, float, np.integer, np.floating)


@dataclasses.dataclass(frozen=True)
class SensorFault:
    """One sensor fault of one node.

    Attributes:
        kind: one of :data:`FAULT_KINDS`.
        node: the faulty node (1 upper arm, 2 forearm, 3 hand module).
        start_s: when the fault begins [s], on the recording's clock; it acts on the
            node's replies at or after this time and must lie within the recording.
        axis: ``accel_zero`` only: the one accelerometer axis (0 x, 1 y, 2 z) that reads
            0, or None for all three.
        size: ``encoder_slip`` only: the step [counts] (signed, non-zero); None for
            :data:`DEFAULT_SLIP_COUNTS`.
        seed: ``random_counts`` only: seed of the random counts (>= 0).

    Raises:
        OlearmError: an unknown kind or node, a non-finite start, an axis or size that the
            kind does not take or that is out of range, or a negative seed.
    """

    kind: str
    node: int
    start_s: float
    axis: int | None = None
    size: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise OlearmError(
                f"unknown sensor fault kind {self.kind!r}; valid kinds: {', '.join(FAULT_KINDS)}"
            )
        if isinstance(self.node, bool) or self.node not in NODES:
            known = ", ".join(f"{n} ({loc})" for n, loc in NODES.items())
            raise OlearmError(f"sensor fault: unknown node {self.node!r}; known nodes: {known}")
        if isinstance(self.start_s, bool) or not isinstance(self.start_s, _REAL):
            raise OlearmError(f"sensor fault: start_s must be a number [s], got {self.start_s!r}")
        if not math.isfinite(self.start_s):
            raise OlearmError(f"sensor fault: start_s must be finite, got {self.start_s}")
        if self.axis is not None:
            if self.kind != "accel_zero":
                raise OlearmError(
                    f"sensor fault {self.kind!r} takes no axis (only accel_zero does), "
                    f"got axis={self.axis!r}"
                )
            if not _is_int(self.axis) or self.axis not in (0, 1, 2):
                raise OlearmError(
                    f"sensor fault accel_zero: axis must be 0 (x), 1 (y) or 2 (z), "
                    f"got {self.axis!r}"
                )
        if self.size is not None:
            if self.kind != "encoder_slip":
                raise OlearmError(
                    f"sensor fault {self.kind!r} takes no size (only encoder_slip does), "
                    f"got size={self.size!r}"
                )
            if not _is_int(self.size) or self.size == 0:
                raise OlearmError(
                    f"sensor fault encoder_slip: size must be a non-zero integer [counts], "
                    f"got {self.size!r}"
                )
        if not _is_int(self.seed) or self.seed < 0:
            raise OlearmError(f"sensor fault: seed must be an integer >= 0, got {self.seed!r}")

    @property
    def slip_counts(self) -> int:
        """The step of an ``encoder_slip`` [counts] (``size`` or the default)."""
        return DEFAULT_SLIP_COUNTS if self.size is None else int(self.size)

    def describe(self) -> str:
        """One line saying what the fault does, e.g. ``encoder_slip on node 2 (elbow)
        from 3.000 s: +500 counts``."""
        where = f"{self.kind} on node {self.node} ({NODES[self.node]}) from {self.start_s:.3f} s"
        if self.kind == "encoder_slip":
            return f"{where}: {self.slip_counts:+d} counts"
        if self.kind == "accel_zero":
            return f"{where}: {'all axes' if self.axis is None else 'xyz'[self.axis]} at 0"
        if self.kind == "random_counts":
            return f"{where}: seed {self.seed}"
        return where


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def encoder_count_range(node: int, device: DeviceConstants | None = None) -> tuple[int, int]:
    """The plausible counts of a node's OLE: what a zeroed encoder of nominal radius reads
    across its joint's limits (eq. 1, Δx = R·α).

    Args:
        node: node ID 1..3.
        device: device constants (the encoder resolution); the defaults if None.

    Returns:
        (lowest, highest) count, inclusive.

    Raises:
        OlearmError: unknown node.
    """
    module = next((m for m in MODULES if m.node == node), None)
    if module is None:
        raise OlearmError(f"unknown node {node!r}; known nodes: {', '.join(map(str, NODES))}")
    joint = next(j for j in JOINTS if j.name == module.ole_joint)
    mm_per_count = (device or DeviceConstants()).ole_mm_per_count
    counts_per_rad = NOMINAL_OLE_RADIUS_M[joint.name] * 1e3 / mm_per_count
    return math.floor(joint.lower * counts_per_rad), math.ceil(joint.upper * counts_per_rad)


def affected_channels(
    fault: SensorFault, layout: ChannelLayout = DEFAULT_LAYOUT
) -> tuple[str, ...]:
    """The channels of ``layout`` that a fault breaks, in layout order.

    Encoder faults hit the node's OLE channel(s), accelerometer faults its accelerometer
    channel(s), ``dead_node`` and ``random_counts`` both.

    Args:
        fault: the fault.
        layout: the filter's channel layout.

    Returns:
        Channel names (empty if the layout has no channel of that node and kind).
    """
    kinds = _CHANNEL_KINDS[fault.kind]
    return tuple(c.name for c in layout.channels if c.node == fault.node and c.kind in kinds)


def inject(recording: Recording, fault: SensorFault) -> Recording:
    """A copy of ``recording`` with one sensor fault.

    Replies before ``fault.start_s`` are unchanged; counts keep the recording's integer
    dtype. The fault's :meth:`~SensorFault.describe` line is appended to the new
    recording's ``meta.notes["faults"]`` (lines joined by ``"; "``).

    Args:
        recording: the recording (not modified; the result shares no arrays with it).
        fault: the fault.

    Returns:
        The faulty recording.

    Raises:
        OlearmError: ``fault.start_s`` outside the recording's span (first to last reply of
            any node), an empty recording, or a slipped count the dtype cannot hold.
    """
    return inject_all(recording, (fault,))


def inject_all(recording: Recording, faults: Iterable[SensorFault]) -> Recording:
    """A copy of ``recording`` with several faults, applied in order.

    A later fault acts on what the earlier ones left (a slip after a freeze shifts the
    frozen count; a fault after ``dead_node`` on that node finds nothing to change). Every
    start is checked against the span of the input recording.

    Args:
        recording: the recording (not modified; the result shares no arrays with it).
        faults: the faults.

    Returns:
        The faulty recording (a copy even if ``faults`` is empty).

    Raises:
        OlearmError: as :func:`inject`, before anything is applied.
    """
    faults = tuple(faults)
    for fault in faults:
        if not isinstance(fault, SensorFault):
            raise OlearmError(f"expected a SensorFault, got {type(fault).__name__}")
        _check_start(recording, fault)
    streams = {
        node: NodeStream(node, s.t.copy(), s.encoder.copy(), s.accel.copy())
        for node, s in recording.streams.items()
    }
    for fault in faults:
        streams[fault.node] = _apply(streams[fault.node], fault, recording.meta.device)
    notes = dict(recording.meta.notes)
    lines = [notes["faults"]] if notes.get("faults") else []
    lines += [f.describe() for f in faults]
    if lines:
        notes["faults"] = "; ".join(lines)
    return Recording(streams, dataclasses.replace(recording.meta, notes=notes))


def _check_start(recording: Recording, fault: SensorFault) -> None:
    times = [s.t for s in recording.streams.values() if len(s)]
    if not times:
        raise OlearmError(f"cannot inject {fault.kind}: the recording has no replies")
    t_first = min(float(t[0]) for t in times)
    t_last = max(float(t[-1]) for t in times)
    if not t_first <= fault.start_s <= t_last:
        raise OlearmError(
            f"sensor fault {fault.kind}: start_s = {fault.start_s:.6g} s is outside the "
            f"recording ({t_first:.6g} s to {t_last:.6g} s)"
        )


def _apply(s: NodeStream, fault: SensorFault, device: DeviceConstants) -> NodeStream:
    """The stream with the fault applied to its replies at or after ``start_s`` (modifies
    the arrays of ``s``, which are the caller's copies)."""
    i0 = int(np.searchsorted(s.t, fault.start_s, side="left"))
    n = len(s) - i0
    if n <= 0:
        return s
    enc, acc = s.encoder, s.accel
    if fault.kind == "frozen_encoder":
        enc[i0:] = enc[i0]
    elif fault.kind == "encoder_slip":
        _store(enc, i0, enc[i0:].astype(np.int64) + fault.slip_counts, "slipped encoder")
    elif fault.kind == "frozen_accel":
        acc[i0:] = acc[i0]
    elif fault.kind == "accel_zero":
        acc[i0:, slice(None) if fault.axis is None else fault.axis] = 0
    elif fault.kind == "dead_node":
        return NodeStream(s.node, s.t[:i0], enc[:i0], acc[:i0])
    else:  # random_counts
        rng = np.random.default_rng([fault.seed, fault.node])
        lo, hi = encoder_count_range(fault.node, device)
        spec = device.accel
        _store(enc, i0, rng.integers(lo, hi, n, endpoint=True), "random encoder")
        counts = rng.integers(spec.min_count, spec.max_count, (n, 3), endpoint=True)
        _store(acc, i0, counts, "random accelerometer")
    return s


def _store(dst: np.ndarray, i0: int, values: np.ndarray, what: str) -> None:
    """``dst[i0:] = values``, refusing values that the integer dtype of ``dst`` cannot hold."""
    if np.issubdtype(dst.dtype, np.integer) and values.size:
        info = np.iinfo(dst.dtype)
        if values.min() < info.min or values.max() > info.max:
            raise OlearmError(f"{what} counts do not fit the recording's dtype {dst.dtype}")
    dst[i0:] = values
