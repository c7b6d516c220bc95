"""Sensor-fault injection into recordings: each kind against independently computed counts."""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from olearm import OlearmError
from olearm.arm.spec import JOINTS
from olearm.recording.model import DeviceConstants, NodeStream, Recording, RecordingMeta
from olearm.sensors.channels import Channel, ChannelLayout
from olearm.simulation.faults import (
    DEFAULT_SLIP_COUNTS,
    FAULT_KINDS,
    SensorFault,
    affected_channels,
    encoder_count_range,
    inject,
    inject_all,
)

FAST = settings(max_examples=int(os.environ.get("OLEARM_HYPOTHESIS_EXAMPLES", "40")), deadline=None)
M = 300  # polling cycles of the test recording (3 s at 100 Hz)
START = 1.2  # fault start [s]


def _recording(seed: int = 0, m: int = M) -> Recording:
    """Random counts that change every sample, with replies staggered and some lost."""
    rng = np.random.default_rng(seed)
    t = np.arange(m) * 0.01
    enc = rng.integers(-3000, 3000, (m, 3))
    acc = rng.integers(-2048, 2048, (m, 3, 3))
    present = rng.random((m, 3)) > 0.05
    meta = RecordingMeta(subject="S1", notes={"origin": "test"})
    return Recording.from_arrays(t[:, None] + [0.0, 0.001, 0.002], enc, acc, present, meta)


_Saved = dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]


def _copy(rec: Recording) -> _Saved:
    return {n: (s.t.copy(), s.encoder.copy(), s.accel.copy()) for n, s in rec.streams.items()}


def _assert_same(rec: Recording, saved: _Saved) -> None:
    for n, (t, enc, acc) in saved.items():
        s = rec.streams[n]
        np.testing.assert_array_equal(s.t, t)
        np.testing.assert_array_equal(s.encoder, enc)
        np.testing.assert_array_equal(s.accel, acc)


def _split(rec: Recording, node: int, start: float) -> tuple[np.ndarray, int]:
    """Mask of the node's replies at or after start, and the first such index."""
    after = rec.streams[node].t >= start
    return after, int(np.flatnonzero(after)[0])


@pytest.fixture(scope="module")
def rec() -> Recording:
    return _recording()


def test_frozen_encoder_holds_the_count_at_start(rec: Recording) -> None:
    out = inject(rec, SensorFault("frozen_encoder", 2, START))
    after, i0 = _split(rec, 2, START)
    orig, got = rec.streams[2].encoder, out.streams[2].encoder
    assert np.unique(orig[after]).size > 10  # the original moves, so a freeze shows
    assert np.all(got[after] == orig[i0])
    np.testing.assert_array_equal(got[~after], orig[~after])
    assert np.any(orig[~after] != orig[i0])
    np.testing.assert_array_equal(out.streams[2].accel, rec.streams[2].accel)
    np.testing.assert_array_equal(out.streams[2].t, rec.streams[2].t)
    for n in (1, 3):
        np.testing.assert_array_equal(out.streams[n].encoder, rec.streams[n].encoder)


@pytest.mark.parametrize(("size", "step"), [(None, DEFAULT_SLIP_COUNTS), (-123, -123), (1, 1)])
def test_encoder_slip_adds_exactly_size(rec: Recording, size: int | None, step: int) -> None:
    out = inject(rec, SensorFault("encoder_slip", 1, START, size=size))
    after, _ = _split(rec, 1, START)
    diff = out.streams[1].encoder.astype(np.int64) - rec.streams[1].encoder
    assert DEFAULT_SLIP_COUNTS == 500
    assert np.all(diff[after] == step) and np.all(diff[~after] == 0)
    np.testing.assert_array_equal(out.streams[1].accel, rec.streams[1].accel)


def test_frozen_accel_holds_all_three_axes(rec: Recording) -> None:
    out = inject(rec, SensorFault("frozen_accel", 3, START))
    after, i0 = _split(rec, 3, START)
    orig, got = rec.streams[3].accel, out.streams[3].accel
    assert np.all(got[after] == orig[i0][None, :])
    np.testing.assert_array_equal(got[~after], orig[~after])
    assert np.all(np.ptp(orig[after], axis=0) > 100)
    np.testing.assert_array_equal(out.streams[3].encoder, rec.streams[3].encoder)


@pytest.mark.parametrize("axis", [None, 0, 1, 2])
def test_accel_zero_on_all_axes_or_one(rec: Recording, axis: int | None) -> None:
    out = inject(rec, SensorFault("accel_zero", 2, START, axis=axis))
    after, _ = _split(rec, 2, START)
    orig, got = rec.streams[2].accel, out.streams[2].accel
    zeroed = np.array([0, 1, 2] if axis is None else [axis])
    kept = np.array([k for k in range(3) if k not in zeroed], np.int64)
    assert np.all(got[np.ix_(after, zeroed)] == 0)
    np.testing.assert_array_equal(got[:, kept], orig[:, kept])
    np.testing.assert_array_equal(got[~after], orig[~after])
    assert np.count_nonzero(orig[np.ix_(after, zeroed)]) > 0.9 * after.sum() * len(zeroed)


def test_dead_node_has_no_replies_from_start(rec: Recording) -> None:
    out = inject(rec, SensorFault("dead_node", 1, START))
    s, orig = out.streams[1], rec.streams[1]
    before = orig.t < START
    assert len(s) == int(before.sum()) < len(orig)
    assert s.t.size == 0 or s.t.max() < START
    np.testing.assert_array_equal(s.t, orig.t[before])
    np.testing.assert_array_equal(s.encoder, orig.encoder[before])
    np.testing.assert_array_equal(s.accel, orig.accel[before])
    aligned = out.aligned()
    assert not aligned.present[aligned.t > START + 0.005, 0].any()
    assert aligned.present[aligned.t > START + 0.005, 1].mean() > 0.9


def _expected_encoder_range(node: int) -> tuple[float, float]:
    """Counts over the joint's limits at the nominal radius, from the eq. 1 model."""
    from olearm.calibration.model import NOMINAL_OLE_RADIUS_M
    from olearm.sensors.ole import OleSensor

    joint = {1: "shoulder_plane", 2: "elbow_flexion", 3: "wrist_flexion"}[node]
    spec = next(j for j in JOINTS if j.name == joint)
    ole = OleSensor(NOMINAL_OLE_RADIUS_M[joint], DeviceConstants().ole_mm_per_count, 0.0)
    lo, hi = ole.angle_to_counts(np.array([spec.lower, spec.upper]))
    return float(lo), float(hi)


@pytest.mark.parametrize("node", [1, 2, 3])
def test_encoder_count_range_spans_the_joint(node: int) -> None:
    lo, hi = encoder_count_range(node)
    exp_lo, exp_hi = _expected_encoder_range(node)
    assert isinstance(lo, int) and isinstance(hi, int)
    assert abs(lo - exp_lo) <= 1 and abs(hi - exp_hi) <= 1
    assert lo < 0 < hi
    coarse = DeviceConstants(ole_mm_per_count=0.04)
    assert encoder_count_range(node, coarse)[1] == pytest.approx(hi / 2, abs=1)
    with pytest.raises(OlearmError, match="unknown node 4"):
        encoder_count_range(4)


@pytest.mark.parametrize("node", [1, 2, 3])
def test_random_counts_are_uniform_in_range_and_seeded(rec: Recording, node: int) -> None:
    fault = SensorFault("random_counts", node, START, seed=7)
    out = inject(rec, fault)
    after, _ = _split(rec, node, START)
    n = int(after.sum())
    enc = out.streams[node].encoder[after].astype(float)
    acc = out.streams[node].accel[after].astype(float)
    lo, hi = _expected_encoder_range(node)
    assert enc.min() >= lo - 1 and enc.max() <= hi + 1
    assert acc.min() >= -2048 and acc.max() <= 2047
    # uniform: covers the range, mean within 4 standard errors of the middle
    for x, a, b in ((enc, lo, hi), *((acc[:, k], -2048.0, 2047.0) for k in range(3))):
        width = b - a
        assert x.min() < a + 0.1 * width and x.max() > b - 0.1 * width
        assert abs(x.mean() - (a + b) / 2) < 4 * width / math.sqrt(12 * n)
        assert np.unique(x).size > 0.8 * n
    np.testing.assert_array_equal(
        out.streams[node].encoder[~after], rec.streams[node].encoder[~after]
    )
    np.testing.assert_array_equal(out.streams[node].accel[~after], rec.streams[node].accel[~after])
    again = inject(rec, fault)
    np.testing.assert_array_equal(again.streams[node].encoder, out.streams[node].encoder)
    np.testing.assert_array_equal(again.streams[node].accel, out.streams[node].accel)
    other = inject(rec, SensorFault("random_counts", node, START, seed=8))
    assert np.mean(other.streams[node].encoder[after] != out.streams[node].encoder[after]) > 0.9
    assert np.mean(other.streams[node].accel[after] != out.streams[node].accel[after]) > 0.9


def test_random_counts_differ_between_nodes_with_one_seed(rec: Recording) -> None:
    out = inject_all(rec, [SensorFault("random_counts", n, START, seed=3) for n in (1, 2)])
    a = out.streams[1].accel[out.streams[1].t >= START]
    b = out.streams[2].accel[out.streams[2].t >= START]
    k = min(len(a), len(b))
    assert np.mean(a[:k] != b[:k]) > 0.9


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_input_is_unchanged_and_shares_no_memory(rec: Recording, kind: str) -> None:
    saved = _copy(rec)
    meta = rec.meta
    out = inject(rec, SensorFault(kind, 2, START))
    _assert_same(rec, saved)
    assert rec.meta is meta and rec.meta.notes == {"origin": "test"}
    assert out is not rec
    for n in (1, 2, 3):
        for name in ("t", "encoder", "accel"):
            assert not np.shares_memory(
                getattr(out.streams[n], name), getattr(rec.streams[n], name)
            )


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_counts_keep_the_recordings_integer_dtype(kind: str) -> None:
    rng = np.random.default_rng(5)
    t = np.arange(100) * 0.01
    streams = {
        n: NodeStream(
            n,
            t + 0.001 * n,
            rng.integers(-2000, 2000, 100).astype(np.int32),
            rng.integers(-2048, 2048, (100, 3)).astype(np.int16),
        )
        for n in (1, 2, 3)
    }
    out = inject(Recording(streams), SensorFault(kind, 3, 0.5))
    for s in out.streams.values():
        assert s.encoder.dtype == np.int32 and s.accel.dtype == np.int16


def test_slip_that_overflows_the_dtype_is_refused() -> None:
    t = np.arange(10) * 0.01
    s = NodeStream(1, t, np.full(10, 32000, np.int16), np.zeros((10, 3), np.int16))
    with pytest.raises(OlearmError, match="dtype int16"):
        inject(Recording({1: s}), SensorFault("encoder_slip", 1, 0.02, size=1000))


def test_description_goes_into_the_notes(rec: Recording) -> None:
    out = inject_all(
        rec,
        [
            SensorFault("encoder_slip", 2, START, size=-40),
            SensorFault("accel_zero", 3, 2.0, axis=2),
        ],
    )
    assert out.meta.notes["origin"] == "test"
    assert out.meta.notes["faults"] == (
        "encoder_slip on node 2 (elbow) from 1.200 s: -40 counts; "
        "accel_zero on node 3 (wrist) from 2.000 s: z at 0"
    )
    again = inject(out, SensorFault("dead_node", 1, 2.5))
    assert again.meta.notes["faults"].endswith("; dead_node on node 1 (shoulder) from 2.500 s")
    assert out.meta.subject == "S1" and out.meta.rate_hz == rec.meta.rate_hz


def test_inject_all_applies_in_order(rec: Recording) -> None:
    out = inject_all(
        rec, [SensorFault("frozen_encoder", 2, START), SensorFault("encoder_slip", 2, 2.0, size=9)]
    )
    s, orig = out.streams[2], rec.streams[2]
    _, i0 = _split(rec, 2, START)
    frozen = int(orig.encoder[i0])
    mid = (s.t >= START) & (s.t < 2.0)
    assert np.all(s.encoder[mid] == frozen) and np.all(s.encoder[s.t >= 2.0] == frozen + 9)
    # a fault on a node that died earlier has nothing left to change, but is allowed
    dead = inject_all(
        rec, [SensorFault("dead_node", 3, START), SensorFault("frozen_accel", 3, 2.0)]
    )
    assert dead.streams[3].t.max() < START
    _assert_same(inject_all(rec, []), _copy(rec))


def test_affected_channels_follow_the_layout() -> None:
    assert affected_channels(SensorFault("frozen_encoder", 2, 0.0)) == ("ole_elbow",)
    assert affected_channels(SensorFault("encoder_slip", 1, 0.0)) == ("ole_shoulder",)
    assert affected_channels(SensorFault("frozen_accel", 2, 0.0)) == ("accel_forearm",)
    assert affected_channels(SensorFault("accel_zero", 1, 0.0, axis=0)) == ("accel_upper_arm",)
    assert affected_channels(SensorFault("dead_node", 3, 0.0)) == ("ole_wrist", "accel_hand")
    assert affected_channels(SensorFault("random_counts", 2, 0.0)) == (
        "ole_elbow",
        "accel_forearm",
    )
    custom = ChannelLayout(
        [
            Channel("enc_a", "ole", 2, "elbow_flexion"),
            Channel("enc_b", "ole", 2, "wrist_flexion"),
            Channel("imu_2", "accel", 2, "forearm_sensor"),
            Channel("imu_3", "accel", 3, "hand_sensor"),
        ]
    )
    assert affected_channels(SensorFault("frozen_encoder", 2, 0.0), custom) == ("enc_a", "enc_b")
    assert affected_channels(SensorFault("dead_node", 2, 0.0), custom) == (
        "enc_a",
        "enc_b",
        "imu_2",
    )
    assert affected_channels(SensorFault("frozen_encoder", 3, 0.0), custom) == ()
    assert affected_channels(SensorFault("accel_zero", 1, 0.0), custom) == ()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kind": "stuck"}, "unknown sensor fault kind 'stuck'; valid kinds: frozen_encoder, "),
        ({"kind": "stuck"}, "random_counts"),
        ({"node": 4}, r"unknown node 4; known nodes: 1 \(shoulder\), 2 \(elbow\), 3 \(wrist\)"),
        ({"node": 0}, "unknown node 0"),
        ({"start_s": math.nan}, "start_s must be finite"),
        ({"start_s": "1"}, "start_s must be a number"),
        ({"kind": "accel_zero", "axis": 3}, r"axis must be 0 \(x\), 1 \(y\) or 2 \(z\), got 3"),
        ({"kind": "accel_zero", "axis": -1}, "axis must be 0"),
        ({"kind": "frozen_accel", "axis": 1}, "'frozen_accel' takes no axis"),
        ({"kind": "frozen_encoder", "size": 10}, "'frozen_encoder' takes no size"),
        ({"kind": "encoder_slip", "size": 0}, "size must be a non-zero integer"),
        ({"kind": "encoder_slip", "size": 2.5}, "size must be a non-zero integer"),
        ({"seed": -1}, "seed must be an integer >= 0"),
    ],
)
def test_bad_faults_are_refused(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {"kind": "frozen_encoder", "node": 2, "start_s": 1.0, **kwargs}
    with pytest.raises(OlearmError, match=match):
        SensorFault(**args)  # type: ignore[arg-type]


def test_start_outside_the_recording_is_refused(rec: Recording) -> None:
    t_last = max(float(s.t[-1]) for s in rec.streams.values())
    for start in (-0.5, t_last + 0.01):
        with pytest.raises(OlearmError, match=r"outside the recording \(0 s to 2\.99\d* s\)"):
            inject(rec, SensorFault("frozen_encoder", 1, start))
    with pytest.raises(OlearmError, match="outside the recording"):
        inject_all(rec, [SensorFault("dead_node", 1, 1.0), SensorFault("dead_node", 2, 9.0)])
    with pytest.raises(OlearmError, match="no replies"):
        inject(Recording({}), SensorFault("dead_node", 1, 0.0))
    with pytest.raises(OlearmError, match="expected a SensorFault"):
        inject_all(rec, ["dead_node"])  # type: ignore[list-item]
    inject(rec, SensorFault("frozen_encoder", 1, t_last))  # both ends are inside
    inject(rec, SensorFault("frozen_encoder", 1, 0.0))


@st.composite
def _faults(draw: st.DrawFn) -> SensorFault:
    kind = draw(st.sampled_from(FAULT_KINDS))
    axis = draw(st.none() | st.integers(0, 2)) if kind == "accel_zero" else None
    size = None
    if kind == "encoder_slip":
        size = draw(st.none() | st.integers(-10_000, 10_000).filter(bool))
    return SensorFault(
        kind,
        draw(st.integers(1, 3)),
        draw(st.floats(0.0, 2.99)),
        axis=axis,
        size=size,
        seed=draw(st.integers(0, 2**32)),
    )


@FAST
@given(fault=_faults(), seed=st.integers(0, 5))
def test_replies_before_start_are_untouched(fault: SensorFault, seed: int) -> None:
    rec = _recording(seed, m=300)
    t_first = min(float(s.t[0]) for s in rec.streams.values())
    t_last = max(float(s.t[-1]) for s in rec.streams.values())
    fault = dataclasses.replace(fault, start_s=min(max(fault.start_s, t_first), t_last))
    saved = _copy(rec)
    out = inject(rec, fault)
    for n, (t, enc, acc) in saved.items():
        s = out.streams[n]
        if n != fault.node:
            np.testing.assert_array_equal(s.t, t)
            np.testing.assert_array_equal(s.encoder, enc)
            np.testing.assert_array_equal(s.accel, acc)
            continue
        before = t < fault.start_s
        k = int(before.sum())
        np.testing.assert_array_equal(s.t[:k], t[before])
        np.testing.assert_array_equal(s.encoder[:k], enc[before])
        np.testing.assert_array_equal(s.accel[:k], acc[before])
        expected_len = k if fault.kind == "dead_node" else t.size
        assert len(s) == expected_len
    _assert_same(rec, saved)


def test_on_a_simulated_recording() -> None:
    from olearm.simulation.synth import simulate_trajectory
    from olearm.simulation.trajectory import paper_protocol

    rec = simulate_trajectory(paper_protocol(0, 0), seed=1).recording
    out = inject_all(
        rec,
        [
            SensorFault("encoder_slip", 2, 4.0),
            SensorFault("random_counts", 3, 6.0, seed=2),
        ],
    )
    after = rec.streams[2].t >= 4.0
    diff = out.streams[2].encoder - rec.streams[2].encoder
    assert np.all(diff[after] == 500) and np.all(diff[~after] == 0)
    assert out.streams[3].encoder.dtype == rec.streams[3].encoder.dtype == np.int64
    spec = rec.meta.device.accel
    late = out.streams[3].accel[out.streams[3].t >= 6.0]
    assert late.min() >= spec.min_count and late.max() <= spec.max_count
    assert out.aligned().t.size == rec.aligned().t.size
