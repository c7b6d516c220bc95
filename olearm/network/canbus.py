"""Simulated sensing-node firmware on a python-can ``virtual`` bus.

CAN layout (classic CAN, 11-bit IDs, little-endian fields; lower ID wins arbitration):

* request to node n: ID ``0x100 + n``, data ``[type, seq_lo, seq_hi]``;
* encoder reply of node n: ID ``0x200 + n``, data ``[seq_lo, seq_hi, encoder int32]``;
* accelerometer reply of node n: ID ``0x280 + n``, data ``[seq_lo, seq_hi, x, y, z int16]``.

A reply needs two frames because encoder (32 bit), three axes and the sequence number do not
fit in 8 bytes. Every node's bus hears every frame; its acceptance filter (the MCP2515
message filter of the paper) passes only ``0x100 + n``.
"""

from __future__ import annotations

import struct
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping

from olearm.errors import MissingDependencyError

from .codec import ACCEL_MAX, ACCEL_MIN

try:
    import can
except ImportError as exc:  # pragma: no cover (depends on the install)
    raise MissingDependencyError(
        "python-can", "live", "the simulated CAN bus (olearm.network.canbus)"
    ) from exc

__all__ = [
    "ACCEL_ID_BASE",
    "ENCODER_ID_BASE",
    "REQUEST_ID_BASE",
    "Counts",
    "NodeFirmware",
    "SampleLog",
    "Source",
    "pack_request",
    "unpack_reply_part",
]

REQUEST_ID_BASE = 0x100
ENCODER_ID_BASE = 0x200
ACCEL_ID_BASE = 0x280

Counts = tuple[int, int, int, int]
"""``(encoder, x, y, z)`` in counts."""

Source = Callable[[float], Mapping[int, Counts]]
"""``source(t)`` gives node ID -> counts at simulation time ``t`` (s)."""

_ENC = struct.Struct("<Hi")
_ACC = struct.Struct("<Hhhh")


def pack_request(msg_type: str, seq: int) -> bytes:
    """CAN data of a request."""
    return bytes([ord(msg_type)]) + struct.pack("<H", seq)


def unpack_reply_part(arbitration_id: int, data: bytes) -> tuple[str, int, int, tuple[int, ...]]:
    """Decode a reply frame into ``(part, node, seq, values)``; part is ``enc`` or ``acc``.

    Raises:
        ValueError: not a reply frame or wrong length.
    """
    if ENCODER_ID_BASE < arbitration_id <= ENCODER_ID_BASE + 3:
        seq, enc = _ENC.unpack(data)
        return "enc", arbitration_id - ENCODER_ID_BASE, seq, (enc,)
    if ACCEL_ID_BASE < arbitration_id <= ACCEL_ID_BASE + 3:
        seq, x, y, z = _ACC.unpack(data)
        return "acc", arbitration_id - ACCEL_ID_BASE, seq, (x, y, z)
    raise ValueError(f"CAN ID 0x{arbitration_id:X} is not a node reply")


class SampleLog:
    """Side channel (not on the wire): when each node sampled each request, and what.

    Keys are ``(node, seq)``; the oldest entries are forgotten beyond ``capacity``.
    """

    def __init__(self, capacity: int = 200_000) -> None:
        self._lock = threading.Lock()
        self._entries: OrderedDict[tuple[int, int], tuple[float, Counts]] = OrderedDict()
        self.capacity = capacity

    def put(self, node: int, seq: int, monotonic_s: float, counts: Counts) -> None:
        """Record that ``node`` sampled ``counts`` at ``monotonic_s`` for request ``seq``."""
        with self._lock:
            self._entries[(node, seq)] = (monotonic_s, counts)
            self._entries.move_to_end((node, seq))
            while len(self._entries) > self.capacity:
                self._entries.popitem(last=False)

    def get(self, node: int, seq: int) -> tuple[float, Counts] | None:
        """``(time.monotonic() at sampling (s), counts)`` or None."""
        with self._lock:
            return self._entries.get((node, seq))

    def __len__(self) -> int:
        with self._lock:
            return len(self._entries)


def _wrap_int32(value: int) -> int:
    return (int(value) + 2**31) % 2**32 - 2**31


def _saturate(value: int) -> int:
    return min(ACCEL_MAX, max(ACCEL_MIN, int(value)))


class NodeFirmware:
    """One sensing node: answers its own requests with its current sample.

    The encoder count wraps as a signed 32-bit counter and the accelerometer saturates at
    -2048/+2047 counts, as the hardware would.

    Args:
        node: node ID 1..3.
        channel: virtual CAN channel name.
        source: sample source shared by the nodes.
        t0: ``time.monotonic()`` at simulation start (s).
        log: side channel receiving sampling times.
        dead_after_s: simulation time after which the node ignores requests (s), or None.
        on_ignored: called with ``(node, seq)`` when a dead node ignores a request.
    """

    def __init__(
        self,
        node: int,
        channel: str,
        source: Source,
        t0: float,
        log: SampleLog,
        dead_after_s: float | None = None,
        on_ignored: Callable[[int, int], None] | None = None,
    ) -> None:
        self.node = node
        self._source = source
        self._t0 = t0
        self._log = log
        self._dead_after_s = dead_after_s
        self._on_ignored = on_ignored
        self.answered = 0
        self.errors: list[BaseException] = []
        self._bus = can.Bus(
            interface="virtual",
            channel=channel,
            can_filters=[{"can_id": REQUEST_ID_BASE + node, "can_mask": 0x7FF}],
        )
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=f"olearm-node{node}", daemon=True)

    def start(self) -> None:
        """Start answering."""
        self._thread.start()

    def _loop(self) -> None:
        try:
            while not self._stop.is_set():
                msg = self._bus.recv(timeout=0.02)
                if msg is not None and len(msg.data) == 3:
                    self._answer(bytes(msg.data))
        except BaseException as e:  # surfaced by close() / SimulatedNetwork.errors
            self.errors.append(e)

    def _answer(self, data: bytes) -> None:
        seq = struct.unpack("<H", data[1:3])[0]
        t = time.monotonic()
        if self._dead_after_s is not None and t - self._t0 >= self._dead_after_s:
            if self._on_ignored is not None:
                self._on_ignored(self.node, seq)
            return
        enc, x, y, z = self._source(t - self._t0)[self.node]
        counts = (_wrap_int32(enc), _saturate(x), _saturate(y), _saturate(z))
        self._log.put(self.node, seq, t, counts)
        self._bus.send(
            can.Message(
                arbitration_id=ENCODER_ID_BASE + self.node,
                data=_ENC.pack(seq, counts[0]),
                is_extended_id=False,
            )
        )
        self._bus.send(
            can.Message(
                arbitration_id=ACCEL_ID_BASE + self.node,
                data=_ACC.pack(seq, *counts[1:]),
                is_extended_id=False,
            )
        )
        self.answered += 1

    def close(self) -> None:
        """Stop the thread and shut the bus down (idempotent)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._bus.shutdown()
