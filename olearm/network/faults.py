"""Fault injection settings and the log of faults actually injected by the simulator."""

from __future__ import annotations

import random
from collections.abc import Mapping
from dataclasses import dataclass, field

from olearm.errors import OlearmError
from olearm.simulation.faults import encoder_count_range

from .codec import ACCEL_MAX, ACCEL_MIN

__all__ = ["FaultConfig", "FaultLog", "FaultPlan"]


@dataclass(frozen=True)
class FaultConfig:
    """What the simulated concentrator and nodes do wrong.

    Probabilities apply independently to each reply frame, in the order drop, corrupt,
    delay, reorder (a frame gets at most one fault).

    Attributes:
        drop: probability a reply frame is not written to the serial port.
        corrupt: probability a reply frame gets ``corrupt_bits`` random bit flips.
        corrupt_bits: bits flipped in a corrupted frame (distinct positions).
        delay: probability a reply frame is written ``delay_s`` late.
        delay_s: added delay of a delayed frame (s).
        reorder: probability a reply frame is held back and written right after the next
            reply frame (or after ``reorder_hold_s`` if none comes).
        reorder_hold_s: longest hold of a reordered frame (s).
        dead_after_s: node ID -> simulation time after which that node ignores requests (s).
        outages: ``(start_s, duration_s)`` pairs: the serial port vanishes at ``start_s``
            (simulation time) and a new one appears ``duration_s`` later.
        seed: seed of the fault random generator.
        random_counts_after_s: node ID -> simulation time after which that node's replies
            carry uniformly random counts (s): a broken ADC behind a working CRC. The
            frames stay valid (correct CRC, in-range fields): the encoder count is drawn
            over the node's plausible range
            (:func:`olearm.simulation.faults.encoder_count_range`), each accelerometer axis
            over ``ACCEL_MIN..ACCEL_MAX``, by the fault random generator. The time is
            the concentrator's when it assembles the reply (a few ms after the node
            sampled); the sample log keeps what the source gave.
    """

    drop: float = 0.0
    corrupt: float = 0.0
    corrupt_bits: int = 1
    delay: float = 0.0
    delay_s: float = 0.1
    reorder: float = 0.0
    reorder_hold_s: float = 0.1
    dead_after_s: Mapping[int, float] = field(default_factory=dict)
    outages: tuple[tuple[float, float], ...] = ()
    seed: int = 0
    random_counts_after_s: Mapping[int, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("drop", "corrupt", "delay", "reorder"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise OlearmError(f"FaultConfig.{name} must be a probability in [0, 1], got {p}")
        if self.drop + self.corrupt + self.delay + self.reorder > 1.0:
            raise OlearmError("FaultConfig: drop + corrupt + delay + reorder must not exceed 1")
        if self.corrupt_bits < 1:
            raise OlearmError(f"FaultConfig.corrupt_bits must be >= 1, got {self.corrupt_bits}")
        if self.delay_s < 0 or self.reorder_hold_s < 0:
            raise OlearmError("FaultConfig.delay_s and reorder_hold_s must be >= 0 s")
        for node in self.dead_after_s:
            if node not in (1, 2, 3):
                raise OlearmError(f"FaultConfig.dead_after_s: unknown node {node!r}")
        for node in self.random_counts_after_s:
            if node not in (1, 2, 3):
                raise OlearmError(f"FaultConfig.random_counts_after_s: unknown node {node!r}")
        for start, duration in self.outages:
            if start < 0 or duration <= 0:
                raise OlearmError(f"FaultConfig.outages: bad outage ({start}, {duration})")


@dataclass
class FaultLog:
    """Counts of faults injected, per node ID (what a test compares the client against).

    Attributes:
        dropped: reply frames not written.
        corrupted: reply frames written with bit flips.
        delayed: reply frames written ``delay_s`` late.
        reordered: reply frames held back behind the next one.
        ignored_dead: requests a dead node did not answer.
        lost_in_outage: replies that could not be written because the port was gone.
        overflow: replies dropped because the serial buffer was full (host not reading).
        randomized: reply frames whose counts were replaced by random ones
            (``random_counts_after_s``; such a frame may also get another fault).
        outages: port outages carried out.
        events: ``(kind, node, seq)`` of every per-frame fault, in order of injection;
            kinds are the attribute names above except ``outages``.
    """

    dropped: dict[int, int] = field(default_factory=lambda: dict.fromkeys((1, 2, 3), 0))
    corrupted: dict[int, int] = field(default_factory=lambda: dict.fromkeys((1, 2, 3), 0))
    delayed: dict[int, int] = field(default_factory=lambda: dict.fromkeys((1, 2, 3), 0))
    reordered: dict[int, int] = field(default_factory=lambda: dict.fromkeys((1, 2, 3), 0))
    ignored_dead: dict[int, int] = field(default_factory=lambda: dict.fromkeys((1, 2, 3), 0))
    lost_in_outage: dict[int, int] = field(default_factory=lambda: dict.fromkeys((1, 2, 3), 0))
    overflow: dict[int, int] = field(default_factory=lambda: dict.fromkeys((1, 2, 3), 0))
    randomized: dict[int, int] = field(default_factory=lambda: dict.fromkeys((1, 2, 3), 0))
    outages: int = 0
    events: list[tuple[str, int, int]] = field(default_factory=list)

    def add(self, kind: str, node: int, seq: int) -> None:
        """Count one fault of ``kind`` (an attribute name) on reply ``seq`` of ``node``."""
        counts: dict[int, int] = getattr(self, kind)
        counts[node] += 1
        self.events.append((kind, node, seq))

    def seqs(self, kind: str, node: int) -> set[int]:
        """Sequence numbers of ``node``'s replies that got fault ``kind``."""
        return {s for k, n, s in self.events if k == kind and n == node}


class FaultPlan:
    """Draws the fault of each reply frame from a seeded generator (thread-confined)."""

    def __init__(self, config: FaultConfig) -> None:
        self.config = config
        self._rng = random.Random(config.seed)

    def choose(self) -> str | None:
        """``"drop"``, ``"corrupt"``, ``"delay"``, ``"reorder"`` or None for this frame."""
        c = self.config
        if c.drop == c.corrupt == c.delay == c.reorder == 0.0:
            return None
        u = self._rng.random()
        for name, p in (("drop", c.drop), ("corrupt", c.corrupt), ("delay", c.delay)):
            if u < p:
                return name
            u -= p
        return "reorder" if u < c.reorder else None

    def corrupt(self, frame: bytes) -> bytes:
        """``frame`` with ``corrupt_bits`` distinct random bits flipped."""
        out = bytearray(frame)
        for bit in self._rng.sample(range(8 * len(frame)), self.config.corrupt_bits):
            out[bit // 8] ^= 1 << (bit % 8)
        return bytes(out)

    def random_counts(self, node: int) -> tuple[int, int, int, int]:
        """Uniformly random ``(encoder, x, y, z)`` of ``node`` (counts), all in range: the
        encoder over :func:`~olearm.simulation.faults.encoder_count_range`, each axis over
        ``ACCEL_MIN..ACCEL_MAX``."""
        lo, hi = encoder_count_range(node)
        r = self._rng.randint
        return r(lo, hi), r(ACCEL_MIN, ACCEL_MAX), r(ACCEL_MIN, ACCEL_MAX), r(ACCEL_MIN, ACCEL_MAX)
