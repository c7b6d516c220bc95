"""Calibration fit: recovers a simulated subject's truth; refuses and flags bad sessions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from olearm import CalibrationError
from olearm.bench.calibration import effective_mounting as _effective_mount
from olearm.calibration.fit import calibrate, segment_lengths
from olearm.calibration.plans import (
    DEFAULT_SESSION,
    GESTURE_ANGLES_DEG,
    POSES,
    SESSIONS,
    TABLE_POSE,
)
from olearm.calibration.plans import GONIOMETER_GESTURE_ANGLES_DEG as GONIOMETER_GESTURES
from olearm.calibration.session import CalibrationSession, PoseHold
from olearm.calibration.subject import SubjectCalibration
from olearm.errors import OlearmError
from olearm.simulation.calibration_session import simulate_session
from olearm.simulation.synth import sample_subject


@pytest.fixture(scope="module")
def fitted() -> tuple[SubjectCalibration, SubjectCalibration, CalibrationSession, object]:
    true, _ = sample_subject(np.random.default_rng(2024))
    rec, holds, _truth = simulate_session(true, seed=7)
    session = CalibrationSession(rec, tuple(holds), "sim.csv", "sim_poses.csv")
    cal, report = calibrate(session, lengths=true.lengths)
    return true, cal, session, report


@pytest.fixture(scope="module")
def thorough() -> tuple[SubjectCalibration, SubjectCalibration, CalibrationSession, object]:
    """The session plan documented to meet the targets (SESSIONS["thorough"])."""
    poses, hold_s, move_s = SESSIONS["thorough"]
    true, _ = sample_subject(np.random.default_rng(2024))
    rec, holds, _truth = simulate_session(true, poses=poses, hold_s=hold_s, move_s=move_s, seed=7)
    session = CalibrationSession(rec, tuple(holds), "sim.csv", "sim_poses.csv")
    cal, report = calibrate(session, lengths=true.lengths)
    return true, cal, session, report


@pytest.mark.slow
def test_ole_error_at_held_out_angles_is_within_1_deg(thorough) -> None:
    true, cal, _, report = thorough
    for j, sensor in cal.ole.items():
        assert sensor.table is not None
        a = np.linspace(sensor.table.alpha_c[0], sensor.table.alpha_c[-1], 400)
        gap = np.abs(np.rad2deg(a)[:, None] - np.array(GESTURE_ANGLES_DEG[j])[None, :])
        a = a[gap.min(axis=1) > 5.0]  # between the calibration poses
        t = true.ole[j]
        counts = t.angle_to_displacement(a) * 1e3 / t.mm_per_count + t.zero_count
        err = np.rad2deg(sensor.counts_to_angle(counts, warn=False) - a)
        assert np.sqrt(np.mean(err**2)) <= 1.0, j
        assert report.ole[j].ok


def test_the_fit_states_its_uncertainty_and_the_error_is_inside_it(fitted) -> None:
    """The OLE curve's error against the truth over the calibrated range stays within 3 of
    the SDs the fit states (σ₀² + (σ_g a)²), and those SDs are neither zero nor absurd; the
    mountings' SDs are the fit's own."""
    true, cal, _, report = fitted
    unc = cal.uncertainty
    assert unc is not None and cal.trust is unc
    for j, sensor in cal.ole.items():
        assert sensor.table is not None
        a = np.linspace(sensor.table.alpha_c[0], sensor.table.alpha_c[-1], 200)
        t = true.ole[j]
        counts = t.angle_to_displacement(a) * 1e3 / t.mm_per_count + t.zero_count
        err = sensor.counts_to_angle(counts, warn=False) - a
        sd = np.hypot(unc.ole_offset_sd[j], unc.ole_gain_sd[j] * a)
        assert np.deg2rad(0.02) < unc.ole_offset_sd[j] < np.deg2rad(3.0), j
        assert 1e-4 < unc.ole_gain_sd[j] < 0.1, j
        assert np.max(np.abs(err) / sd) < 3.0, (j, np.rad2deg(np.abs(err).max()))
    for f in cal.accel:
        assert unc.mounting_sd[f] == pytest.approx(
            np.deg2rad(max(report.accel[f].mounting_sd_deg)), rel=1e-12
        )


def test_accelerometer_bias_scale_and_mounting_are_recovered(thorough) -> None:
    """Bias within 1 mg (target 5 mg), mounting within 1° (the target), and within three of
    the fit's own predicted SDs per axis."""
    true, cal, _, report = thorough
    for f, a in cal.accel.items():
        t = true.accel[f]
        dR = _effective_mount(true, f).T @ a.R_model_sensor
        err = Rotation.from_matrix(dR).as_rotvec(degrees=True)
        assert np.linalg.norm(err) <= 1.0, (f, err)
        assert np.all(np.abs(err) <= 3.0 * np.array(report.accel[f].mounting_sd_deg)), (f, err)
        np.testing.assert_allclose(a.errors.bias_g, t.errors.bias_g, atol=0.001)  # 1 mg
        G_true = t.errors.gain @ t.R_model_sensor.T
        G_fit = a.errors.gain @ a.R_model_sensor.T
        np.testing.assert_allclose(G_fit, G_true, atol=0.02)  # total gain incl. mounting
        np.testing.assert_allclose(a.errors.scale, t.errors.scale, atol=0.003)
        r = report.accel[f]
        assert r.ok and r.rms_norm_mg < 2.0 and r.rms_direction_deg < 8.0


def test_report_and_provenance(fitted) -> None:
    true, cal, session, report = fitted
    assert report.ok, report.all_warnings()
    assert len(report.holds) == len(session.holds) and all(h.ok for h in report.holds)
    assert cal.lengths == true.lengths and cal.side == true.side
    assert cal.provenance["session"] == "sim.csv" and cal.provenance["kind"] == "fitted"
    assert "olearm_version" in cal.provenance and "fitted_utc" in cal.provenance
    text = report.format()
    assert "quality: ok" in text and "elbow_flexion" in text and "hand_sensor" in text
    d = report.to_dict()
    assert d["ok"] is True and set(d["ole"]) == set(cal.ole)


def _with_holds(session: CalibrationSession, holds: list[PoseHold]) -> CalibrationSession:
    return dataclasses.replace(session, holds=tuple(holds))


def test_goniometer_gestures_pin_the_hand_and_are_missed_when_unread(fitted) -> None:
    """The deviation and pronation gestures' readings pin the hand's mounting about the
    deviation and pronation axes (its z and x); without them the fit trusts the nominal
    angle to pose_sd_deg, says so naming the holds, and its predicted SD grows."""
    true, _, session, report = fitted
    gestures = [h for h in session.holds if POSES[h.pose].read_joint in GONIOMETER_GESTURES]
    assert len(gestures) >= 8 and all(
        set(h.goniometer_deg) == {POSES[h.pose].read_joint} for h in gestures
    )
    assert not any("goniometer gesture" in w for w in report.warnings)
    unread = [PoseHold(h.t_start, h.t_end, h.pose) if h in gestures else h for h in session.holds]
    _, rep = calibrate(_with_holds(session, unread), lengths=true.lengths)
    (w,) = [w for w in rep.warnings if "goniometer gesture" in w]
    assert w.startswith(f"{len(gestures)} goniometer gesture hold(s)") and "wrist_deviation_15" in w
    sd_read = np.array(report.accel["hand_sensor"].mounting_sd_deg)
    sd_unread = np.array(rep.accel["hand_sensor"].mounting_sd_deg)
    assert sd_read[2] < 0.85 * sd_unread[2] and sd_read[0] < 0.9 * sd_unread[0], (
        sd_read,
        sd_unread,
    )
    cal2, rep2 = calibrate(session, lengths=true.lengths, goniometer_sd_deg=2.0)
    sd_2 = np.array(rep2.accel["hand_sensor"].mounting_sd_deg)  # every reading trusted less
    assert np.all(sd_2 > sd_read), (sd_read, sd_2)
    assert cal2.provenance["goniometer_sd_deg"] == "2" and cal2.provenance["pose_sd_deg"] == "3"


def test_missing_required_pose_is_named(fitted) -> None:
    _, _, session, _ = fitted
    same = [p for p in POSES if POSES[p].q_deg == POSES["palm_up"].q_deg]
    assert same == ["palm_up", "forearm_pronation_-80"]  # either one stands for the other
    holds = [h for h in session.holds if h.pose != "palm_up"]
    calibrate(_with_holds(session, holds))
    holds = [h for h in session.holds if h.pose not in same]
    with pytest.raises(CalibrationError, match="palm_up"):
        calibrate(_with_holds(session, holds))


def test_too_few_gesture_angles_names_the_joint(fitted) -> None:
    _, _, session, _ = fitted
    keep = {"wrist_flexion_0", "wrist_flexion_30"}
    holds = [h for h in session.holds if not h.pose.startswith("wrist_flexion") or h.pose in keep]
    with pytest.raises(CalibrationError, match=r"wrist_flexion: holds at only 2 distinct"):
        calibrate(_with_holds(session, holds))


def _swap_readings(session: CalibrationSession, a: str, b: str) -> list[PoseHold]:
    """Label the holds of gesture a as b and vice versa (readings follow the labels)."""
    ref = {h.pose: h.goniometer_deg for h in session.holds}
    out = []
    for h in session.holds:
        if h.pose in (a, b):
            other = b if h.pose == a else a
            h = PoseHold(h.t_start, h.t_end, other, ref[other])
        out.append(h)
    return out


def test_non_invertible_table_is_refused_naming_joint_and_angles(fitted) -> None:
    _, _, session, _ = fitted
    holds = _swap_readings(session, "elbow_flexion_60", "elbow_flexion_90")
    with pytest.raises(CalibrationError, match=r"elbow_flexion: mean count does not increase"):
        calibrate(_with_holds(session, holds), ole_fit="table")


def test_mislabelled_holds_are_flagged(fitted) -> None:
    _, _, session, _ = fitted
    holds = list(session.holds)
    k = next(i for i, h in enumerate(holds) if h.pose == "palm_up")
    holds[k] = PoseHold(holds[k].t_start, holds[k].t_end, "wrist_flexion_0", {})
    j = next(i for i, h in enumerate(holds) if h.pose == "elbow_flexion_120")
    holds[j] = dataclasses.replace(holds[j], goniometer_deg={"elbow_flexion": 100.0})
    _, report = calibrate(_with_holds(session, holds), lengths=None)
    assert not report.ok
    text = "\n".join(report.all_warnings())
    assert f"hold {k + 1} (wrist_flexion_0" in text and "wrong pose" in text
    assert f"hold {j + 1} (elbow_flexion_120" in text
    assert "segment lengths are defaults" in text
    assert not report.holds[k].ok and not report.ole["elbow_flexion"].ok


def test_moving_subject_and_missing_data_are_reported(fitted) -> None:
    _, _, session, _ = fitted
    holds = list(session.holds)
    i = 3 + next(i for i, h in enumerate(holds) if POSES[h.pose].on_body)
    for j in (i, 3):  # a body hold, a table hold
        h = holds[j]
        holds[j] = PoseHold(h.t_end - 0.5, h.t_end + 1.3, h.pose, h.goniometer_deg)  # in a move
    _, report = calibrate(_with_holds(session, holds))
    for j in (i, 3):
        assert "moved" in " ".join(report.holds[j].warnings) and not report.holds[j].ok, j
    end = float(session.recording.aligned().t[-1])
    for late in (
        PoseHold(1e4, 1e4 + 2.0, "arm_hanging"),
        PoseHold(end - 1.0, end + 100.0, "palm_up"),
    ):
        with pytest.raises(
            CalibrationError,
            match=rf"hold {len(holds) + 1} \({late.pose}.*not inside the recording",
        ):
            calibrate(_with_holds(session, [*session.holds, late]))


def test_options_are_validated(fitted) -> None:
    _, _, session, _ = fitted
    for kw in ({"ole_fit": "spline"}, {"accel_model": "full"}, {"pose_sd_deg": 0.0}):
        with pytest.raises(OlearmError):
            calibrate(session, **kw)
    calibrate(session, pose_sd_deg=np.float32(3.0), goniometer_sd_deg=np.int64(1))
    for bad in (0.0, -1.0, float("nan"), float("inf"), "1", True):
        for name in ("pose_sd_deg", "goniometer_sd_deg"):
            with pytest.raises(OlearmError, match=f"{name} must be a finite number > 0"):
                calibrate(session, **{name: bad})
    for degree in (-2, 0, 10, 2.5, True):
        with pytest.raises(OlearmError, match="ole_degree must be an integer from 1 to 9"):
            calibrate(session, ole_degree=degree)


def test_segment_lengths_from_height_or_measurements() -> None:
    lengths, how = segment_lengths(height_m=1.80)
    assert how == "height" and lengths.upper_arm == pytest.approx(0.186 * 1.80)
    lengths, how = segment_lengths(upper_arm_m=0.31, forearm_m=0.26, height_m=1.70)
    assert how == "measured" and (lengths.upper_arm, lengths.forearm) == (0.31, 0.26)
    assert segment_lengths()[1] == "default"
    lengths, how = segment_lengths(height_m=1.70, carrying_angle_deg=11.0)
    assert how == "height" and np.rad2deg(lengths.carrying_angle) == pytest.approx(11.0)
    with pytest.raises(OlearmError, match="carrying_angle"):
        segment_lengths(carrying_angle_deg=60.0)
    with pytest.raises(OlearmError, match="both"):
        segment_lengths(upper_arm_m=0.3)


@pytest.mark.slow
def test_a_subject_with_a_carrying_angle_is_fitted_on_their_own_model() -> None:
    """The carrying angle turns the forearm before pronation: fitted on the subject's model
    the mountings stay within 1°; on a model without it the forearm's would not."""
    base, _ = sample_subject(np.random.default_rng(2024))
    lengths = dataclasses.replace(base.lengths, carrying_angle=np.deg2rad(12.0))
    true = dataclasses.replace(base, lengths=lengths)
    rec, holds, _ = simulate_session(true, seed=7)
    session = CalibrationSession(rec, tuple(holds), "sim.csv", "sim_poses.csv")
    errs = {}
    for name, given in (("own", lengths), ("plain", base.lengths)):
        cal, _ = calibrate(session, lengths=given)
        errs[name] = {
            f: np.rad2deg(
                Rotation.from_matrix(_effective_mount(true, f).T @ a.R_model_sensor).magnitude()
            )
            for f, a in cal.accel.items()
        }
    assert max(errs["own"].values()) <= 1.0, errs
    assert errs["plain"]["forearm_sensor"] > 2.0, errs


@pytest.mark.slow
def test_goniometer_readings_of_any_joint_tighten_the_mountings() -> None:
    """A reading of pronation and deviation in every hold pins the mountings about those
    axes, which otherwise (the quick plan without its pronation and deviation gestures) only
    the 3° pose prior averaged over holds can."""
    true, _ = sample_subject(np.random.default_rng(2024))
    poses = [p for p in DEFAULT_SESSION if POSES[p].read_joint not in GONIOMETER_GESTURES]
    sds = {}
    for joints in ((), ("forearm_pronation", "wrist_deviation")):
        rec, holds, _ = simulate_session(true, poses=poses, seed=7, read_joints=joints)
        if joints:
            body = [h for h in holds if POSES[h.pose].on_body]
            assert all(set(joints) <= set(h.goniometer_deg) for h in body)
        session = CalibrationSession(rec, tuple(holds), "sim.csv", "sim_poses.csv")
        _, report = calibrate(session, lengths=true.lengths)
        sds[joints] = np.array(report.accel["forearm_sensor"].mounting_sd_deg)
    # the forearm module's x axis is the forearm's long axis, the pronation axis
    assert sds[("forearm_pronation", "wrist_deviation")][0] < 0.6 * sds[()][0], sds
    with pytest.raises(OlearmError, match="unknown joint"):
        simulate_session(true, read_joints=("elbow",))


@pytest.mark.slow
def test_the_carrying_angle_is_fitted_from_the_session() -> None:
    base, _ = sample_subject(np.random.default_rng(2024))
    lengths = dataclasses.replace(base.lengths, carrying_angle=np.deg2rad(12.0))
    true = dataclasses.replace(base, lengths=lengths)
    rec, holds, _ = simulate_session(true, seed=7)
    session = CalibrationSession(rec, tuple(holds), "sim.csv", "sim_poses.csv")
    cal, _ = calibrate(session, lengths=base.lengths, fit_carrying_angle=True)
    assert abs(np.rad2deg(cal.lengths.carrying_angle) - 12.0) < 1.5
    assert cal.provenance["carrying_angle"].startswith("fitted from the session")
    assert (cal.lengths.upper_arm, cal.lengths.forearm) == (
        base.lengths.upper_arm,
        base.lengths.forearm,
    )
    for f, a in cal.accel.items():
        dR = _effective_mount(true, f).T @ a.R_model_sensor
        assert np.rad2deg(Rotation.from_matrix(dR).magnitude()) <= 1.0, f


def test_the_table_holds_pin_bias_and_gain(fitted) -> None:
    """Without the table test the upper-arm z axis never points far down (the anatomy does
    not allow it), so its bias is poorly determined; on the table every axis points up and
    down, and |f| = 1 g alone fixes bias and gain."""
    true, cal, session, report = fitted
    body = [h for h in session.holds if h.pose != TABLE_POSE]
    assert len(body) < len(session.holds)
    cal_body, report_body = calibrate(_with_holds(session, body), lengths=true.lengths)
    f = "upper_arm_sensor"
    err = {
        name: np.abs(c.accel[f].errors.bias_g - true.accel[f].errors.bias_g) * 1e3
        for name, c in (("table", cal), ("body", cal_body))
    }
    assert err["table"].max() < 1.0, err  # mg
    sd_t, sd_b = (np.array(r.accel[f].bias_sd_mg) for r in (report, report_body))
    assert sd_t[2] < 0.5 * sd_b[2], (sd_t, sd_b)
    for name, c in (("table", cal), ("body", cal_body)):  # mountings come from the body
        dR = _effective_mount(true, f).T @ c.accel[f].R_model_sensor
        assert np.rad2deg(Rotation.from_matrix(dR).magnitude()) <= 1.5, name
    tables = [h for h in report.holds if h.pose == TABLE_POSE]
    assert tables and all(h.ok and np.isnan(h.direction_residual_deg).all() for h in tables)
    assert all(np.isfinite(h.direction_residual_deg).all() for h in report_body.holds)
    d = report.to_dict()  # NaN residuals of table holds become null
    assert d["holds"][0]["direction_residual_deg"] == [None, None, None]
