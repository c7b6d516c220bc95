"""Rest and honest SDs: a still arm is detected as at rest and its blind joints held, their SD
growing with the time they are blind; on simulated motion the reported ±2σ covers 90 % of
the errors or more for every joint and method."""

from __future__ import annotations

import numpy as np
import pytest

from olearm.arm.model import ArmModel
from olearm.bench.still import STILL_POSES
from olearm.estimation.config import EkfConfig
from olearm.estimation.tracking import track_measurements
from olearm.simulation.synth import simulate_protocol, simulate_trajectory
from olearm.simulation.trajectory import hold


@pytest.fixture(scope="module")
def palm_down():  # type: ignore[no-untyped-def]
    sim = simulate_trajectory(hold(STILL_POSES["palm_down"], 60.0), seed=11)
    cal = sim.truth.calibration
    return sim, cal, ArmModel.default(lengths=cal.lengths)


def test_a_still_arm_is_at_rest_and_the_blind_deviation_is_held(palm_down) -> None:  # type: ignore[no-untyped-def]
    """Palm down, the wrist-deviation axis is vertical: gravity cannot see it. Without the
    rest model the estimate swept its range (the issue: ±55° over 10 min, 4.8σ)."""
    sim, cal, arm = palm_down
    meas = cal.apply(sim.recording, warn=False)
    d = arm.joint_index("wrist_deviation")
    truth = sim.truth.traj.q
    for method in ("ekf", "smoother"):
        est = track_measurements(meas, arm, method, calibration=cal)
        assert est.rest is not None
        late = est.t >= 1.0
        assert est.rest[late].mean() > 0.95, est.rest[late].mean()
        z = np.abs(est.q[late] - truth[late]) / est.q_sd[late]
        assert z.max() < 3.5, (method, z.max(axis=0))
        sd = est.q_sd[late, d]
        assert sd[-1] > sd[0]  # blind: the SD grows with the time it is blind
        assert np.ptp(np.rad2deg(est.q[late, d])) < 5.0  # held, not wandering
    plain = track_measurements(meas, arm, "ekf", EkfConfig(rest_detect=False), calibration=cal)
    assert plain.rest is not None and not plain.rest.any()
    assert np.ptp(np.rad2deg(plain.q[est.t >= 1.0, d])) > 5.0  # what the rest model prevents


def test_motion_is_not_taken_for_rest() -> None:
    sim = simulate_protocol(1, 1, seed=5)[0][0]
    cal = sim.truth.calibration
    est = track_measurements(
        cal.apply(sim.recording), ArmModel.default(lengths=cal.lengths), calibration=cal
    )
    assert est.rest is not None
    fast = sim.truth.hand_speed[: est.t.size] > 0.05
    assert est.rest[fast].mean() < 0.01


@pytest.mark.slow
def test_the_sds_cover_the_error_on_simulated_motion() -> None:
    """Protocol trials of three subjects, true calibration: every joint of every method
    within ±2σ for 90 % of the samples or more, and within ±1σ for more than half."""
    sims = [s for row in simulate_protocol(3, 1, seed=31) for s in row]
    for method in ("ekf", "fixed_lag", "smoother"):
        inside1, inside2 = [], []
        for sim in sims:
            cal = sim.truth.calibration
            arm = ArmModel.default(lengths=cal.lengths)
            est = track_measurements(cal.apply(sim.recording), arm, method, calibration=cal)
            n = min(est.t.size, sim.truth.traj.t.size)
            z = np.abs(est.q[:n] - sim.truth.traj.q[:n]) / est.q_sd[:n]
            inside1.append(z <= 1.0)
            inside2.append(z <= 2.0)
        c1 = np.concatenate(inside1).mean(axis=0)
        c2 = np.concatenate(inside2).mean(axis=0)
        assert c2.min() >= 0.90, (method, np.round(c2, 3))
        assert c1.min() >= 0.5, (method, np.round(c1, 3))
