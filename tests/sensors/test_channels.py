"""Sensor channels: the layout the filter is built from, the stacked measurements, and a
filter built from another channel list."""

from __future__ import annotations

import numpy as np
import pytest

from olearm import OlearmError, UnknownNameError
from olearm.arm import MODULES, ArmModel
from olearm.estimation.config import EkfConfig
from olearm.estimation.filter_model import FilterModel
from olearm.estimation.tracker import EkfTracker
from olearm.sensors.channels import CHANNELS, DEFAULT_LAYOUT, Channel, ChannelLayout
from olearm.simulation import simulate_protocol


def test_the_default_channels_follow_the_modules_of_the_arm_spec() -> None:
    names = [c.name for c in CHANNELS]
    assert names == [f"ole_{m.location}" for m in MODULES] + [
        "accel_upper_arm",
        "accel_forearm",
        "accel_hand",
    ]
    assert [c.target for c in CHANNELS[:3]] == [m.ole_joint for m in MODULES]
    assert DEFAULT_LAYOUT.n_rows == 12
    assert DEFAULT_LAYOUT.offsets.tolist() == [0, 1, 2, 3, 6, 9]
    assert DEFAULT_LAYOUT.kind_rows("accel") == slice(3, 12)
    mask = np.array([True, False, True, False, True, False])
    assert np.flatnonzero(DEFAULT_LAYOUT.expand(mask)).tolist() == [0, 2, 6, 7, 8]


def test_bad_layouts_are_refused() -> None:
    ole, acc = CHANNELS[0], CHANNELS[3]
    with pytest.raises(OlearmError, match="contiguous"):
        ChannelLayout([ole, acc, CHANNELS[1]])
    with pytest.raises(OlearmError, match="unique"):
        ChannelLayout([ole, ole])
    with pytest.raises(OlearmError, match="at least one"):
        ChannelLayout([])
    with pytest.raises(UnknownNameError, match="channel kind"):
        Channel("gyro_hand", "gyro", 3, "hand_sensor")
    with pytest.raises(UnknownNameError, match="ole_knee"):
        DEFAULT_LAYOUT.index("ole_knee")


def test_stacked_measurements_are_the_per_kind_arrays_in_row_order() -> None:
    sim = simulate_protocol(1, 1)[0][0]
    meas = sim.truth.calibration.apply(sim.recording)
    z, usable = meas.stacked()
    np.testing.assert_array_equal(z[:, :3], meas.ole_angle)
    np.testing.assert_array_equal(z[:, 3:].reshape(-1, 3, 3), meas.f_sensor)
    assert np.array_equal(usable[:, :3], meas.present & np.isfinite(meas.ole_angle))
    want = meas.present & ~meas.accel_saturated & np.isfinite(meas.f_sensor).all(axis=2)
    assert np.array_equal(usable[:, 3:], want)
    assert (~usable).any()  # the simulator drops replies


def test_a_filter_built_from_another_channel_list() -> None:
    """Without the wrist OLE the filter has 11 sensor rows and 5 gates, and still tracks."""
    layout = ChannelLayout([c for c in CHANNELS if c.name != "ole_wrist"])
    arm = ArmModel.default()
    fm = FilterModel(arm, EkfConfig(), 0.01, layout)
    assert fm.n_sensor == 11 and fm.block_thr.size == 5
    assert fm.ole_idx.tolist() == [
        arm.joint_index("shoulder_plane"),
        arm.joint_index("elbow_flexion"),
    ]
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(arm.lower, arm.upper) * 0.5, rng.normal(0, 0.3, fm.nx - 7)])
    hx, H = np.empty(fm.H0.shape[0]), fm.H0.copy()
    fm.measure(x, hx, H)
    np.testing.assert_allclose(hx, fm.h(x), atol=1e-12)
    np.testing.assert_allclose(H, fm.jacobian_fd(x), atol=1e-5)

    sim = simulate_protocol(1, 1)[0][0]
    cal = sim.truth.calibration
    meas = cal.apply(sim.recording)
    z, usable = meas.stacked(layout)
    tr = EkfTracker(ArmModel.default(lengths=cal.lengths), None, 0.01, layout=layout)
    tr.start(z[0], usable[0])
    for i in range(1, 300):
        tr.predict()
        tr.update(z[i], usable[i])
    err = np.rad2deg(np.abs(tr.x[:7] - sim.truth.traj.q[299]))
    assert err[arm.joint_index("elbow_flexion")] < 2.0
