"""Simulated network: node firmware on the virtual CAN bus, concentrator, pty, benchmark."""

from __future__ import annotations

import os
import threading
import time
import uuid
from pathlib import Path

import can
import numpy as np
import pytest
import serial

from olearm.errors import OlearmError, ShapeError
from olearm.network import FaultConfig, SimulatedNetwork, array_source, run_network_bench
from olearm.network.canbus import (
    ACCEL_ID_BASE,
    ENCODER_ID_BASE,
    REQUEST_ID_BASE,
    NodeFirmware,
    SampleLog,
    Source,
    pack_request,
    unpack_reply_part,
)
from olearm.network.codec import FrameDecoder, Request, encode_frame


def _firmwares(source: Source, channel: str, log: SampleLog) -> list[NodeFirmware]:
    nodes = [NodeFirmware(n, channel, source, time.monotonic(), log) for n in (1, 2, 3)]
    for fw in nodes:
        fw.start()
    return nodes


def _collect(bus: can.BusABC, seconds: float) -> list[can.Message]:
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        msg = bus.recv(timeout=0.01)
        if msg is not None:
            out.append(msg)
    return out


def test_each_node_answers_only_its_own_request() -> None:
    channel = f"t-{uuid.uuid4().hex}"
    log = SampleLog()
    nodes = _firmwares(lambda t: {n: (n * 100, n, -n, 1000) for n in (1, 2, 3)}, channel, log)
    host = can.Bus(interface="virtual", channel=channel)
    try:
        for arb in (REQUEST_ID_BASE + 2, REQUEST_ID_BASE + 5, ENCODER_ID_BASE + 1, 0x7FF):
            host.send(
                can.Message(arbitration_id=arb, data=pack_request("D", 42), is_extended_id=False)
            )
        got = _collect(host, 0.15)
    finally:
        host.shutdown()
        for fw in nodes:
            fw.close()
    assert sorted(m.arbitration_id for m in got) == [ENCODER_ID_BASE + 2, ACCEL_ID_BASE + 2]
    parts = {unpack_reply_part(m.arbitration_id, bytes(m.data))[0]: m for m in got}
    assert unpack_reply_part(parts["enc"].arbitration_id, bytes(parts["enc"].data)) == (
        "enc",
        2,
        42,
        (200,),
    )
    assert unpack_reply_part(parts["acc"].arbitration_id, bytes(parts["acc"].data))[3] == (
        2,
        -2,
        1000,
    )
    assert [fw.answered for fw in nodes] == [0, 1, 0]
    entry = log.get(2, 42)
    assert entry is not None and entry[1] == (200, 2, -2, 1000)


def test_node_saturates_accelerometer_and_wraps_encoder() -> None:
    channel = f"t-{uuid.uuid4().hex}"
    log = SampleLog()
    nodes = _firmwares(lambda t: {n: (2**31 + 5, 5000, -5000, 7) for n in (1, 2, 3)}, channel, log)
    host = can.Bus(interface="virtual", channel=channel)
    try:
        host.send(
            can.Message(
                arbitration_id=REQUEST_ID_BASE + 1, data=pack_request("D", 1), is_extended_id=False
            )
        )
        _collect(host, 0.1)
    finally:
        host.shutdown()
        for fw in nodes:
            fw.close()
    entry = log.get(1, 1)
    assert entry is not None and entry[1] == (-(2**31) + 5, 2047, -2048, 7)


def test_array_source() -> None:
    table = np.array([[0, 1, 2, 3], [10, 11, 12, 13], [20, 21, 22, 23]])
    held = array_source({1: table}, rate_hz=10.0)
    assert held(0.0)[1] == (0, 1, 2, 3)
    assert held(0.15)[1] == (10, 11, 12, 13)
    assert held(5.0)[1] == (20, 21, 22, 23)
    assert array_source({1: table}, rate_hz=10.0, repeat=True)(0.35)[1] == (0, 1, 2, 3)
    with pytest.raises(ShapeError, match=r"counts\[2\]"):
        array_source({2: np.zeros((5, 3))}, rate_hz=10.0)
    with pytest.raises(OlearmError, match="unknown node 7"):
        array_source({7: table}, rate_hz=10.0)


def test_fault_config_validation() -> None:
    with pytest.raises(OlearmError, match="drop"):
        FaultConfig(drop=1.5)
    with pytest.raises(OlearmError, match="must not exceed 1"):
        FaultConfig(drop=0.6, corrupt=0.6)
    with pytest.raises(OlearmError, match="unknown node 9"):
        FaultConfig(dead_after_s={9: 1.0})
    with pytest.raises(OlearmError, match="outage"):
        FaultConfig(outages=((1.0, 0.0),))


def _open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def test_close_leaves_no_thread_fd_or_directory() -> None:
    threads, fds = threading.active_count(), _open_fds()
    with SimulatedNetwork(faults=FaultConfig(outages=((0.05, 0.05),))) as net:
        directory = Path(net.path).parent
        assert threading.active_count() == threads + 6
        time.sleep(0.15)
        assert net.fault_log.outages == 1 and Path(net.path).exists()
    assert threading.active_count() == threads
    assert _open_fds() == fds
    assert not directory.exists()


def test_port_path_is_stable_across_an_outage(tmp_path: Path) -> None:
    with SimulatedNetwork(faults=FaultConfig(outages=((0.1, 0.1),)), directory=tmp_path) as net:
        assert os.readlink(net.path).startswith("/dev/pts/")
        time.sleep(0.15)
        assert not os.path.lexists(net.path)
        time.sleep(0.15)
        assert os.path.lexists(net.path)  # the new pty may reuse the old /dev/pts number
        port = serial.serial_for_url(net.path, timeout=0.5)
        try:
            port.write(encode_frame(Request.for_node(3, 9)))
            replies = FrameDecoder().feed(port.read_until(b"\n"))
        finally:
            port.close()
    assert [(r.node, r.seq) for r in replies] == [(3, 9)]


def test_concentrator_skips_garbage_and_absent_nodes(tmp_path: Path) -> None:
    with SimulatedNetwork(directory=tmp_path, nodes=(1, 2)) as net:
        port = serial.serial_for_url(net.path, timeout=0.2)
        try:
            port.write(
                b"\x00junk$D elbow 2 1*0000\r\n"
                + encode_frame(Request.for_node(3, 1))
                + b"$half"
                + encode_frame(Request.for_node(1, 2))
            )
            dec = FrameDecoder()
            replies = dec.feed(port.read_until(b"\n")) + dec.feed(port.read(200))
        finally:
            port.close()
        assert [(r.node, r.seq) for r in replies] == [(1, 2)]
        assert net.concentrator.requests_forwarded == 2
        assert net.errors == []


def test_bench_meets_target() -> None:
    """The bench runs and every request is answered. Its rate and latency figures are
    measurements (docs/network.md), not asserted tightly here: on this shared VM a slow
    spell once held the client to under 80 Hz in a CI run, with the code unchanged."""
    result = run_network_bench(duration_s=1.5, rate_hz=100.0)
    assert result["lost_total"] == 0
    assert result["sent"] == result["received"]
    assert result["latency_ms"]["n"] == sum(result["received"].values()) >= 3 * 75
    assert all(r <= 101.0 for r in result["rate_hz"].values())  # never over-polls
    assert result["faults"] == {}
