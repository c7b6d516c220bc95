"""Simulator: determinism, the protocol's shape, what the sensors read."""

from __future__ import annotations

import numpy as np
import pytest

from olearm import OlearmError
from olearm.simulation.synth import (
    SensorErrorModel,
    sample_subject,
    simulate_protocol,
    simulate_trajectory,
)
from olearm.simulation.trajectory import PROTOCOL_STEPS, min_jerk, paper_protocol


def test_protocol_shape_and_variability() -> None:
    a, b = paper_protocol(0, 0), paper_protocol(0, 1)
    c = paper_protocol(1, 0)
    assert a.t.size == 1001 and a.rate_hz == pytest.approx(100.0)
    assert len(PROTOCOL_STEPS) == 8
    elev = np.rad2deg(a.q[:, 1])
    assert elev.max() > 140  # step 2: lifted as vertical as this subject can
    assert np.rad2deg(a.q[:, 3]).max() > 100  # step 3: elbow bent
    assert np.rad2deg(a.q[:, 5]).min() < -40  # step 5: wrist bent backwards
    assert np.ptp(np.rad2deg(a.q[:, 4])) > 90  # step 7: wrist roll
    np.testing.assert_allclose(a.q[0], a.q[-1], atol=1e-12)  # step 8: back to rest
    trial_diff = np.abs(np.rad2deg(a.q - b.q)).max()
    subject_diff = np.abs(np.rad2deg(a.q - c.q)).max()
    assert 1 < trial_diff < subject_diff
    np.testing.assert_array_equal(paper_protocol(0, 0).q, a.q)


def test_min_jerk_derivatives() -> None:
    t, q, qd, qdd = min_jerk([0.0, 1.0, 2.5], np.array([[0.0], [1.0], [-0.5]]), 1000.0)
    np.testing.assert_allclose(np.gradient(q[:, 0], t), qd[:, 0], atol=2e-3)
    np.testing.assert_allclose(np.gradient(qd[:, 0], t), qdd[:, 0], atol=3e-2)
    assert qd[0, 0] == 0 and qd[1000, 0] == pytest.approx(0.0, abs=1e-12)


def test_simulation_is_seeded() -> None:
    traj = paper_protocol(0, 0)
    a = simulate_trajectory(traj, seed=3).recording
    b = simulate_trajectory(traj, seed=3).recording
    c = simulate_trajectory(traj, seed=4).recording
    for n in (1, 2, 3):
        np.testing.assert_array_equal(a.streams[n].accel, b.streams[n].accel)
    assert not np.array_equal(a.streams[2].accel, c.streams[2].accel)


def test_ideal_sensors_read_the_truth() -> None:
    traj = paper_protocol(2, 3)
    sim = simulate_trajectory(traj, err=SensorErrorModel.ideal(), seed=5)
    meas = sim.truth.calibration.apply(sim.recording)
    ole = np.rad2deg(meas.ole_angle - traj.q[:, [0, 3, 5]])
    assert np.abs(ole).max() < 0.1  # quantization only
    assert meas.present.all()
    from olearm.arm.model import ArmModel

    arm = ArmModel.default(lengths=sim.truth.calibration.lengths)
    f = np.array(
        [arm.specific_force(traj.q[i], traj.qd[i], traj.qdd[i]) for i in range(0, 1000, 50)]
    )
    np.testing.assert_allclose(meas.f_sensor[::50][: f.shape[0]], f, atol=0.02)  # 1 count = 0.0096


def test_realistic_errors_are_present_and_documented_size() -> None:
    rng = np.random.default_rng(0)
    cal, _betas = sample_subject(rng)
    sf = cal.ole["elbow_flexion"].table
    assert sf is not None and np.ptp(sf.scale_factors) > 0.01  # the true SF is not constant
    traj = paper_protocol(0, 0)
    sim = simulate_trajectory(traj, calibration=cal, seed=1)
    assert 0.98 < sim.recording.aligned().present.mean() < 1.0  # ~0.5 % loss
    nominal = sim.truth.calibration.apply(sim.recording)
    assert np.nanmax(np.abs(np.rad2deg(nominal.ole_angle - traj.q[:, [0, 3, 5]]))) < 3.0


def test_saturation_at_the_rails() -> None:
    traj = paper_protocol(0, 0)
    fast = type(traj)(traj.t, traj.q, traj.qd * 3, traj.qdd * 9, traj.joint_names)
    sim = simulate_trajectory(fast, seed=2)
    meas = sim.truth.calibration.apply(sim.recording)
    assert meas.accel_saturated.any()


def test_protocol_study_and_errors() -> None:
    study = simulate_protocol(2, 2, seed=1)
    assert len(study) == 2 and len(study[0]) == 2
    assert study[0][0].truth.calibration is study[0][1].truth.calibration
    assert study[0][0].truth.subject == "S1" and study[1][1].truth.trial == "T2"
    with pytest.raises(OlearmError, match="at least one"):
        simulate_protocol(0, 1)
