"""The pieces behind the flags and the reported SDs, each on its own: the health checks
(spike or slip), the reported-SD formula, the floor fit, the bounded lag window, and the
flags and rest columns of the angle file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from olearm.arm.spec import JOINT_NAMES, OLE_JOINTS
from olearm.bench.scoring import coverage, fit_floor
from olearm.calibration.uncertainty import CalibrationUncertainty
from olearm.errors import FormatError, UnknownNameError
from olearm.estimation import EkfConfig, Estimate
from olearm.estimation.health import FLAG_BITS, SensorHealth
from olearm.estimation.lag_window import LagWindow
from olearm.estimation.uncertainty import ReportedSd
from olearm.sensors.channels import DEFAULT_LAYOUT

DT = 0.01
G = np.array([0.0, 0.0, 9.81])


def _screen_series(ole_wrist_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Feed a wrist OLE series (deg) with the other channels steady and noisy, as the
    tracker does; return per step the wrist channel's use, flags and the jump carried by its
    offset state [deg]."""
    lay = DEFAULT_LAYOUT
    health = SensorHealth(lay, EkfConfig(), DT, np.arange(len(lay)) % 3)
    rng = np.random.default_rng(3)
    wrist = lay.names.index("ole_wrist")
    uses, flags, jumped = [], [], []
    n = len(lay)
    for k, a in enumerate(ole_wrist_deg):
        z = np.empty(lay.n_rows)
        z[:3] = np.deg2rad([20.0 + 0.1 * k, 40.0 + 0.05 * k, 0.0])
        z[2] = np.deg2rad(a)
        z[3:] = np.tile(G, 3) + rng.normal(0, 0.04, 9)
        ones = np.ones(n, bool)
        use, f = health.screen(z, ones, ones, np.zeros(n, bool), np.ones(3, bool), False)
        uses.append(bool(use[wrist]))
        flags.append(int(f[wrist]))
        jumped.append(float(np.rad2deg(health.jumped[wrist])))
    return np.array(uses), np.array(flags), np.array(jumped)


def test_an_ole_spike_is_left_out_and_forgotten_a_slip_is_carried_by_the_offset() -> None:
    ramp = 0.2 * np.arange(40)  # 20 deg/s, far below a jump
    spike = ramp.copy()
    spike[20] += 40.0
    use, flags, jumped = _screen_series(spike)
    assert not use[20] and flags[20] & FLAG_BITS["jump"]
    assert use[21] and flags[21] == 0  # back at the old level: nothing more to do
    assert np.all(jumped == 0.0)
    slip = ramp.copy()
    slip[20:] += 25.0
    use, flags, jumped = _screen_series(slip)
    assert not use[20] and flags[20] & FLAG_BITS["jump"]
    assert use[21] and flags[21] & FLAG_BITS["jump"]  # confirmed: its offset takes the step
    np.testing.assert_allclose(jumped[21], 25.0 + 2 * 0.2, atol=1e-6)  # from the level before
    assert np.count_nonzero(jumped) == 1
    assert np.all(use[22:]) and np.all(flags[22:] == 0)


def test_an_impossible_ole_reading_does_not_count_as_the_level_to_jump_from() -> None:
    series = 0.2 * np.arange(40)
    health = SensorHealth(DEFAULT_LAYOUT, EkfConfig(), DT, np.arange(6) % 3)
    n = len(DEFAULT_LAYOUT)
    wrist = DEFAULT_LAYOUT.names.index("ole_wrist")
    jumps = 0
    for k, a in enumerate(series):
        z = np.concatenate([np.deg2rad([20.0, 40.0, a]), np.tile(G, 3)])
        plausible = np.ones(n, bool)
        plausible[wrist] = not 10 <= k < 14
        ones = np.ones(n, bool)
        _, f = health.screen(z, ones, plausible, np.zeros(n, bool), np.ones(3, bool), False)
        jumps += bool(f[wrist] & FLAG_BITS["jump"])
        assert bool(f[wrist] & FLAG_BITS["implausible"]) == (not plausible[wrist])
    assert jumps == 0


def test_reported_sd_adds_calibration_floor_and_degraded_factor_in_quadrature() -> None:
    unc = CalibrationUncertainty(
        ole_offset_sd={j: np.deg2rad(0.5) for j in OLE_JOINTS},
        ole_gain_sd={j: 0.02 for j in OLE_JOINTS},
        mounting_sd={"upper_arm_sensor": 0.01, "forearm_sensor": 0.02, "hand_sensor": 0.03},
    )
    floors = {"ekf": {"wrist_deviation": 2.0}}
    rep = ReportedSd.build(unc, "ekf", floors)
    rng = np.random.default_rng(8)
    q = rng.uniform(-1.0, 1.5, (50, 7))
    sd = rng.uniform(0.001, 0.1, (50, 7))
    got = rep.joint_sd(q, sd)
    for k, j in enumerate(JOINT_NAMES):
        if j in OLE_JOINTS:
            add = np.deg2rad(0.5) ** 2 + (0.02 * q[:, k]) ** 2
        else:  # the mounting of the module that resolves the joint by gravity
            add = {0: 0.01, 1: 0.01, 2: 0.01, 4: 0.02, 6: 0.03}[k] ** 2 + 0 * q[:, k]
        if j == "wrist_deviation":
            add = add + np.deg2rad(2.0) ** 2
        np.testing.assert_allclose(got[:, k], np.sqrt(sd[:, k] ** 2 + add), rtol=1e-12)
    out = np.zeros((50, len(DEFAULT_LAYOUT)), bool)
    ua = DEFAULT_LAYOUT.index("accel_upper_arm")
    out[:25, ua] = True  # the upper-arm module lost for the first half
    degraded = rep.joint_sd(q, sd, out)
    e = JOINT_NAMES.index("shoulder_elevation")
    factor = rep.degraded[ua, e]
    assert factor > 1.0
    np.testing.assert_allclose(
        degraded[:25, e], np.sqrt((factor * sd[:25, e]) ** 2 + 0.01**2), rtol=1e-12
    )
    np.testing.assert_allclose(degraded[25:], got[25:], rtol=1e-12)
    with pytest.raises(UnknownNameError):
        ReportedSd.build(unc, "ekf", {"ekf": {"wrist_twist": 1.0}})
    with pytest.raises(UnknownNameError):
        ReportedSd.build(unc, "paper")


def test_the_floor_fit_recovers_a_known_missing_variance() -> None:
    """Errors drawn with an SD of √(sd² + f²) while sd alone is reported: the fitted floor
    is f (to the sampling error of a 95 % quantile of 20 000 samples)."""
    rng = np.random.default_rng(11)
    n = 20_000
    sd = rng.uniform(0.5, 1.5, (n, 3))
    f_true = np.array([0.0, 1.0, 3.0])
    err = rng.normal(size=(n, 3)) * np.sqrt(sd**2 + f_true**2)
    f = fit_floor(err, sd, 0.9545)
    assert f[0] < 0.3
    np.testing.assert_allclose(f[1:], f_true[1:], rtol=0.15)
    cov = coverage(err, np.sqrt(sd**2 + f**2), 2.0)
    assert np.all(cov >= 0.9545)
    assert coverage(err, sd, 2.0)[2] < 0.7  # without it the SD broke its promise


def test_the_lag_window_holds_lag_plus_batch_steps_at_most() -> None:
    rng = np.random.default_rng(2)
    n = 4
    F = np.eye(n) + 0.01 * rng.normal(size=(n, n))
    win: LagWindow[int] = LagWindow(F, lag_steps=10, batch=5)
    x, P, handed = np.zeros(n), np.eye(n), 0
    for k in range(3000):
        xp, Pp = F @ x, F @ P @ F.T + 0.01 * np.eye(n)
        x, P = xp + rng.normal(0, 0.01, n), 0.5 * Pp
        handed += len(win.push(xp, Pp, x, P, k))
        assert len(win) < 10 + 5
    handed += len(win.drain())
    assert handed == 3000 and len(win) == 0


def _estimate(n: int = 30) -> Estimate:
    rng = np.random.default_rng(5)
    flags = np.zeros((n, len(DEFAULT_LAYOUT)), np.uint8)
    flags[5:9, 1] = FLAG_BITS["stuck"] | FLAG_BITS["faulty"]
    flags[12, 4] = FLAG_BITS["jump"]
    rest = np.zeros(n, bool)
    rest[20:] = True
    q = rng.uniform(-1, 1, (n, 7))
    return Estimate(
        np.arange(n) * DT, q, np.full((n, 7), 0.02), np.zeros((n, 7)), JOINT_NAMES, "ekf",
        flags=flags, rest=rest,
    )  # fmt: skip


def test_flags_and_rest_survive_the_angle_file(tmp_path: Path) -> None:
    est = _estimate()
    path = tmp_path / "a.csv"
    est.to_csv(path)
    back = Estimate.read_csv(path)
    assert back.flags is not None and back.rest is not None and est.flags is not None
    np.testing.assert_array_equal(back.flags, est.flags)
    np.testing.assert_array_equal(back.rest, est.rest)
    np.testing.assert_allclose(back.q, est.q, atol=1e-6)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda h, r: (h, [*r[:-1], "300"]), "integer 0-255"),
        (lambda h, r: (h, [*r[:-7], "2", *r[-6:]]), "integer 0-1"),
        (lambda h, r: (h[:-6], r[:-6]), "rest' column needs the flag"),
        (lambda h, r: ([*h[:-1], "flags_gyro"], r), "flag columns for channels"),
    ],
)
def test_bad_flag_columns_are_refused(tmp_path: Path, edit, match: str) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "a.csv"
    _estimate().to_csv(path)
    lines = path.read_text().splitlines()
    header, row = lines[0].split(","), lines[3].split(",")
    header, row = edit(header, row)
    body = [",".join(row) if i == 3 else ",".join(x.split(",")[: len(row)]) for i, x in
            enumerate(lines[1:], 1)]  # fmt: skip
    path.write_text("\n".join([",".join(header), *body]) + "\n")
    with pytest.raises(FormatError, match=match):
        Estimate.read_csv(path)
