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
from olearm.network import (
    ClientStats,
    FaultConfig,
    NetworkClient,
    SimulatedNetwork,
    array_source,
    run_network_bench,
    synthetic_source,
)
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


_Node2Reply = tuple[float, tuple[int, int, int, int], tuple[int, int, int, int], int]
"""(sampling time [s, simulation time], decoded counts, sampled counts, seq)."""


def _random_counts_run(
    tmp_path: Path, after_s: float, duration_s: float, seed: int = 4
) -> tuple[list[_Node2Reply], SimulatedNetwork, ClientStats]:
    """Node 2 breaks at ``after_s``; every accepted reply of node 2, the network, the stats."""
    faults = FaultConfig(random_counts_after_s={2: after_s}, seed=seed)
    out = []
    with SimulatedNetwork(synthetic_source(), faults=faults, directory=tmp_path) as net:
        client = NetworkClient(net.path, drain_s=0.5)
        with client:
            samples = list(client.samples(duration_s=duration_s))
            stats = client.stats()
        assert net.errors == []
        for s in samples:
            r = s.reply
            entry = net.sample_log.get(r.node, r.seq)
            assert entry is not None
            decoded = (r.encoder, r.x, r.y, r.z)
            if r.node != 2:
                assert decoded == entry[1]  # the other nodes are untouched
                continue
            out.append((entry[0] - net.t0, decoded, entry[1], r.seq))
    return out, net, stats


def test_random_counts_after_s_sends_random_counts_in_valid_frames(tmp_path: Path) -> None:
    after = 0.5
    replies, net, stats = _random_counts_run(tmp_path, after, duration_s=1.2)
    log = net.fault_log
    randomized = log.seqs("randomized", 2)
    # every frame decoded by the normal client: valid CRC and fields, nothing lost
    assert stats.rejected_total == 0 and stats.garbage_bytes == 0
    ns = stats.nodes[2]
    assert ns.unanswered + ns.pending == 0 and ns.received == len(replies)
    assert log.randomized == {1: 0, 2: len(randomized), 3: 0}
    normal = [r for r in replies if r[3] not in randomized]
    broken = [r for r in replies if r[3] in randomized]
    assert len(normal) > 30 and len(broken) > 30
    assert max(r[3] for r in normal) < min(r[3] for r in broken)  # random from then on
    for t, decoded, sampled, _ in normal:
        assert t < after and decoded == sampled
    # elbow_flexion -10°..150° at the nominal R = 25 mm, 0.02 mm/count: -218.2..3272.5
    enc_lo, enc_hi = -219, 3273
    for t, decoded, sampled, _ in broken:
        assert t > after - 0.2  # decided on arrival at the concentrator, ms after sampling
        assert decoded != sampled
        assert enc_lo <= decoded[0] <= enc_hi
        assert all(-2048 <= v <= 2047 for v in decoded[1:])
    broken_counts = np.array([r[1] for r in broken], float)
    normal_counts = np.array([r[1] for r in normal], float)
    # the source moves smoothly (< 70 counts per 10 ms); random counts jump by ~width/3
    assert np.all(np.median(np.abs(np.diff(normal_counts, axis=0)), axis=0) < 100)
    assert np.all(np.median(np.abs(np.diff(broken_counts, axis=0)), axis=0) > 400)
    assert np.unique(broken_counts[:, 0]).size > 0.8 * len(broken)


def test_random_counts_follow_the_fault_seed(tmp_path: Path) -> None:
    def draws(seed: int, sub: str) -> list[tuple[int, int, int, int]]:
        (tmp_path / sub).mkdir()
        replies, net, _ = _random_counts_run(tmp_path / sub, 0.2, duration_s=0.5, seed=seed)
        randomized = net.fault_log.seqs("randomized", 2)
        return [r[1] for r in sorted(replies, key=lambda r: r[3]) if r[3] in randomized]

    a, b, c = draws(9, "a"), draws(9, "b"), draws(10, "c")
    k = min(len(a), len(b), len(c))
    assert k > 15
    assert a[:k] == b[:k]  # the k-th random reply gets the k-th draw of the seeded plan
    assert sum(x != y for x, y in zip(a[:k], c[:k], strict=True)) == k


def test_random_counts_after_s_validation() -> None:
    with pytest.raises(OlearmError, match="random_counts_after_s: unknown node 5"):
        FaultConfig(random_counts_after_s={5: 1.0})
    assert FaultConfig(random_counts_after_s={3: 0.0}).random_counts_after_s == {3: 0.0}
