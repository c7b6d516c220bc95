"""Simulated data concentrator: serial requests in, CAN polls out, serial replies back.

Three threads: ``serial`` reads request frames from the pty and broadcasts CAN requests
(and carries out scheduled port outages), ``can`` assembles the two reply frames of each
node into a :class:`~olearm.network.codec.Reply` and applies the fault plan, ``out`` writes
frames to the pty when they are due (delays, reordering).
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import os
import select
import struct
import threading
import time
from collections.abc import Callable

from olearm.errors import FormatError, MissingDependencyError

from .canbus import REQUEST_ID_BASE, pack_request, unpack_reply_part
from .codec import NODE_OF_LOCATION, Reply, RequestDecoder, encode_frame
from .faults import FaultConfig, FaultLog, FaultPlan
from .ptyport import PtyPort

try:
    import can
except ImportError as exc:  # pragma: no cover (depends on the install)
    raise MissingDependencyError("python-can", "live", "the simulated data concentrator") from exc

__all__ = ["Concentrator"]

_LOCATION = {node: loc for loc, node in NODE_OF_LOCATION.items()}


class Concentrator:
    """The gateway between the host's serial port and the nodes' CAN bus.

    Args:
        port: the pty playing the serial port (already appeared).
        channel: virtual CAN channel name.
        faults: faults to inject on the reply path and port outages.
        t0: ``time.monotonic()`` at simulation start (s).
    """

    def __init__(self, port: PtyPort, channel: str, faults: FaultConfig, t0: float) -> None:
        self.port = port
        self.faults = faults
        self.log = FaultLog()
        self.requests_forwarded = 0
        self.replies_written = 0
        self.invalid_from_nodes = 0
        self.errors: list[BaseException] = []
        self._t0 = t0
        self._plan = FaultPlan(faults)
        self._decoder = RequestDecoder(source="concentrator serial")
        self._bus = can.Bus(
            interface="virtual",
            channel=channel,
            can_filters=[{"can_id": 0x200, "can_mask": 0x700}],
        )
        self._parts: dict[tuple[int, int], dict[str, tuple[int, ...]]] = {}
        self._heap: list[tuple[float, int, int, int, bytes]] = []
        self._order = itertools.count()
        self._held: tuple[float, int, int, bytes] | None = None
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        self._threads = [
            threading.Thread(target=self._guard(self._serial_loop), name="olearm-conc-serial"),
            threading.Thread(target=self._guard(self._can_loop), name="olearm-conc-can"),
            threading.Thread(target=self._guard(self._out_loop), name="olearm-conc-out"),
        ]
        for th in self._threads:
            th.daemon = True

    def _guard(self, loop: Callable[[], None]) -> Callable[[], None]:
        def run() -> None:
            try:
                loop()
            except BaseException as e:  # surfaced through SimulatedNetwork.errors
                self.errors.append(e)

        return run

    def start(self) -> None:
        """Start the three threads."""
        for th in self._threads:
            th.start()

    def close(self) -> None:
        """Stop and join the threads, close the bus and the wake pipe (idempotent)."""
        if self._stop.is_set():
            return
        self._stop.set()
        os.write(self._wake_w, b"x")
        with self._cond:
            self._cond.notify_all()
        for th in self._threads:
            if th.is_alive():
                th.join(timeout=2.0)
        self._bus.shutdown()
        os.close(self._wake_r)
        os.close(self._wake_w)

    def _sim_time(self) -> float:
        return time.monotonic() - self._t0

    def _serial_loop(self) -> None:
        outages = sorted(self.faults.outages)
        while not self._stop.is_set():
            if outages and self._sim_time() >= outages[0][0]:
                self._outage(outages.pop(0)[1])
                continue
            fd = self.port.master_fd
            wait = 0.05 if not outages else max(0.0, min(0.05, outages[0][0] - self._sim_time()))
            ready, _, _ = select.select([fd, self._wake_r], [], [], wait)
            if fd not in ready:
                continue
            for request in self._decoder.feed(self.port.read()):
                self._bus.send(
                    can.Message(
                        arbitration_id=REQUEST_ID_BASE + request.node,
                        data=pack_request(request.type, request.seq),
                        is_extended_id=False,
                    )
                )
                self.requests_forwarded += 1

    def _outage(self, duration_s: float) -> None:
        self.port.vanish()
        self.log.outages += 1
        self._decoder.reset("link_lost")
        if not self._stop.wait(duration_s):
            self.port.appear()

    def _can_loop(self) -> None:
        while not self._stop.is_set():
            msg = self._bus.recv(timeout=0.02)
            if msg is None:
                continue
            try:
                part, node, seq, values = unpack_reply_part(msg.arbitration_id, bytes(msg.data))
            except (ValueError, struct.error):
                continue
            parts = self._parts.setdefault((node, seq), {})
            parts[part] = values
            if len(parts) < 2:
                continue
            del self._parts[(node, seq)]
            (enc,), (x, y, z) = parts["enc"], parts["acc"]
            try:
                reply = Reply("D", _LOCATION[node], node, enc, x, y, z, seq)
            except FormatError:
                self.invalid_from_nodes += 1
                continue
            self._dispatch(reply)
            if len(self._parts) > 64:
                self._parts.clear()

    def _dispatch(self, reply: Reply) -> None:
        broken_after = self.faults.random_counts_after_s.get(reply.node)
        if broken_after is not None and self._sim_time() >= broken_after:
            enc, x, y, z = self._plan.random_counts(reply.node)
            reply = dataclasses.replace(reply, encoder=enc, x=x, y=y, z=z)
            self.log.add("randomized", reply.node, reply.seq)
        frame = encode_frame(reply)
        fault = self._plan.choose()
        node, seq = reply.node, reply.seq
        now = time.monotonic()
        if fault == "drop":
            self.log.add("dropped", node, seq)
            return
        if fault == "corrupt":
            frame = self._plan.corrupt(frame)
            self.log.add("corrupted", node, seq)
        due = now
        if fault == "delay":
            due = now + self.faults.delay_s
            self.log.add("delayed", node, seq)
        with self._cond:
            if fault == "reorder" and self._held is None:
                self._held = (now + self.faults.reorder_hold_s, node, seq, frame)
                self.log.add("reordered", node, seq)
            else:
                heapq.heappush(self._heap, (due, next(self._order), node, seq, frame))
                if self._held is not None and due <= now:
                    _, h_node, h_seq, h_frame = self._held
                    self._held = None
                    heapq.heappush(self._heap, (due, next(self._order), h_node, h_seq, h_frame))
            self._cond.notify()

    def _out_loop(self) -> None:
        while True:
            with self._cond:
                while not self._stop.is_set():
                    now = time.monotonic()
                    if self._held is not None and self._held[0] <= now:
                        _, h_node, h_seq, h_frame = self._held
                        self._held = None
                        heapq.heappush(self._heap, (now, next(self._order), h_node, h_seq, h_frame))
                    if self._heap and self._heap[0][0] <= now:
                        break
                    wake = [self._heap[0][0]] if self._heap else []
                    if self._held is not None:
                        wake.append(self._held[0])
                    self._cond.wait(timeout=max(0.0, min(wake) - now) if wake else 0.05)
                if self._stop.is_set():
                    return
                _, _, node, seq, frame = heapq.heappop(self._heap)
            if not self.port.is_open:
                self.log.add("lost_in_outage", node, seq)
            elif self.port.write(frame):
                self.replies_written += 1
            else:
                self.log.add("overflow", node, seq)
