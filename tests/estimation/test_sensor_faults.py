"""Sensor faults through olearm.track: each kind injected into a protocol trial is flagged on
the channels it hits soon after it can be seen, counted, and afterwards the SDs cover the
error; the same faults on clean data raise no flag."""

from __future__ import annotations

import numpy as np
import pytest

from olearm.arm.model import ArmModel
from olearm.bench.faults import DETECTION_FLAGS, SETTLE_S, observable_from
from olearm.estimation.health import FLAG_BITS
from olearm.estimation.tracking import track_measurements
from olearm.sensors.channels import DEFAULT_LAYOUT
from olearm.simulation.faults import FAULT_KINDS, SensorFault, affected_channels, inject
from olearm.simulation.synth import simulate_protocol

START_S = 3.0


@pytest.fixture(scope="module")
def trial():  # type: ignore[no-untyped-def]
    sim = simulate_protocol(2, 1, seed=77)[1][0]
    cal = sim.truth.calibration
    return sim, cal, ArmModel.default(lengths=cal.lengths)


def _track(sim, cal, arm, rec, method="ekf"):  # type: ignore[no-untyped-def]
    meas = cal.apply(rec, warn=False)
    return meas, track_measurements(meas, arm, method, calibration=cal)


def test_clean_data_raises_no_fault_flag(trial) -> None:  # type: ignore[no-untyped-def]
    sim, cal, arm = trial
    _, est = _track(sim, cal, arm, sim.recording)
    assert est.flags is not None
    assert not np.any(est.flags & DETECTION_FLAGS), est.faults()[:5]
    for flag in ("faulty", "stuck", "jump", "dead"):
        assert all(est.counts[f"{flag}_{c}"] == 0 for c in DEFAULT_LAYOUT.names)


@pytest.mark.parametrize("kind", FAULT_KINDS)
@pytest.mark.parametrize("node", [1, 2, 3])
def test_each_fault_is_flagged_within_half_a_second_and_covered_after(
    trial,
    kind: str,
    node: int,  # type: ignore[no-untyped-def]
) -> None:
    sim, cal, arm = trial
    fault = SensorFault(kind, node, START_S, seed=node)
    rec = inject(sim.recording, fault)
    clean = cal.apply(sim.recording, warn=False)
    meas, est = _track(sim, cal, arm, rec)
    assert est.flags is not None
    channels = [DEFAULT_LAYOUT.index(c) for c in affected_channels(fault)]
    onset = observable_from(clean, meas, channels, START_S)
    hit = (est.flags[:, channels] & DETECTION_FLAGS).any(axis=1) & (est.t >= START_S)
    if np.isfinite(onset):
        assert hit.any(), f"{fault.describe()}: never flagged"
        assert est.t[np.argmax(hit)] <= onset + 0.5, (est.t[np.argmax(hit)], onset)
    assert not np.any(est.flags[est.t < START_S - 0.5] & DETECTION_FLAGS)
    n = min(est.t.size, sim.truth.traj.t.size)
    late = est.t[:n] >= START_S + SETTLE_S
    err = est.q[:n][late] - sim.truth.traj.q[:n][late]
    inside = np.mean(np.abs(err) <= 2.0 * est.q_sd[:n][late], axis=0)
    assert inside.min() >= 0.6, (fault.describe(), np.round(inside, 2))
    assert np.all(np.isfinite(est.q)) and np.all(est.q_sd > 0)


def test_a_frozen_encoder_is_left_out_and_the_joint_followed_by_the_accelerometers() -> None:
    """The issue's case: a frozen elbow encoder gave 85° RMS error at SD 0.5°. Frozen at
    3 s, just before the elbow extends by some 85°."""
    sim = simulate_protocol(1, 2)[0][1]
    cal = sim.truth.calibration
    arm = ArmModel.default(lengths=cal.lengths)
    rec = inject(sim.recording, SensorFault("frozen_encoder", 2, START_S))
    _, est = _track(sim, cal, arm, rec)
    assert est.flags is not None
    e = arm.joint_index("elbow_flexion")
    n = min(est.t.size, sim.truth.traj.t.size)
    moved = np.ptp(np.rad2deg(sim.truth.traj.q[:n][est.t[:n] >= START_S, e]))
    assert moved > 30.0  # the joint really moves after the freeze
    late = est.t[:n] >= START_S + SETTLE_S
    err = np.rad2deg(est.q[:n][late, e] - sim.truth.traj.q[:n][late, e])
    assert np.sqrt(np.mean(err**2)) < 10.0
    assert np.mean(np.abs(err) <= 2 * np.rad2deg(est.q_sd[:n][late, e])) >= 0.9
    stuck = (est.flags[:, 1] & FLAG_BITS["stuck"]) != 0
    assert est.counts["stuck_ole_elbow"] == int(stuck.sum()) > 0


def test_an_encoder_slip_widens_its_offset_and_the_sd_says_so(trial) -> None:  # type: ignore[no-untyped-def]
    """A +500-count slip of the elbow strip (the issue: 22° error at SD 0.5°)."""
    sim, cal, arm = trial
    rec = inject(sim.recording, SensorFault("encoder_slip", 2, START_S))
    _, est = _track(sim, cal, arm, rec)
    _, clean = _track(sim, cal, arm, sim.recording)
    assert est.flags is not None
    e = arm.joint_index("elbow_flexion")
    k = int(np.searchsorted(est.t, START_S))
    assert est.flags[k, 1] & FLAG_BITS["jump"]
    assert est.counts["jump_ole_elbow"] >= 1
    n = min(est.t.size, sim.truth.traj.t.size)
    late = slice(k + 50, n)
    err = np.rad2deg(est.q[late, e] - sim.truth.traj.q[late, e])
    assert np.mean(np.abs(err) <= 2 * np.rad2deg(est.q_sd[late, e])) >= 0.9
    assert np.median(est.q_sd[late, e]) > 1.5 * np.median(clean.q_sd[late, e])
