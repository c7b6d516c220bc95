"""Calibration sessions: pose library, poses CSV (strict parser, property tests), simulation."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from olearm import FormatError, OlearmError
from olearm.arm.spec import JOINT_NAMES, JOINTS, OLE_JOINTS
from olearm.calibration.fit import REQUIRED_POSES
from olearm.calibration.plans import (
    DEFAULT_SESSION,
    GESTURE_ANGLES_DEG,
    GONIOMETER_GESTURE_ANGLES_DEG,
    POSES,
    TABLE_HOLDS,
    TABLE_MOVE_S,
    TABLE_POSE,
)
from olearm.calibration.session import PoseHold, parse_poses, read_poses, write_poses
from olearm.simulation.calibration_session import simulate_session
from olearm.simulation.synth import sample_subject

HEADER = "t_start,t_end,pose,joint,angle_deg\n"


def test_pose_library_is_within_the_joint_limits() -> None:
    lo = np.rad2deg([j.lower for j in JOINTS])
    hi = np.rad2deg([j.upper for j in JOINTS])
    for p in POSES.values():
        assert len(p.q_deg) == len(JOINT_NAMES), p.name
        assert np.all(np.asarray(p.q_deg) >= lo) and np.all(np.asarray(p.q_deg) <= hi), p.name
    for joint in OLE_JOINTS:
        gestures = [p for p in POSES.values() if p.ole_joint == joint]
        assert sorted(p.q_deg[JOINT_NAMES.index(joint)] for p in gestures) == sorted(
            GESTURE_ANGLES_DEG[joint]
        )
        assert 0.0 in GESTURE_ANGLES_DEG[joint]
    assert set(DEFAULT_SESSION) <= set(POSES)
    assert set(REQUIRED_POSES) <= set(POSES)


def test_goniometer_gestures_read_their_joint_where_gravity_sees_the_hand_turn() -> None:
    """The pronation and deviation gestures carry a goniometer reading of their joint (the OLE
    gestures of theirs); in the deviation gestures the hand's z axis, which lies along the
    deviation axis, is horizontal, so a hand mounting rotation about it moves the gravity the
    module reads (with z vertical, as palm down, it would not)."""
    from olearm.arm.model import ArmModel

    for joint, angles in GONIOMETER_GESTURE_ANGLES_DEG.items():
        gestures = [p for p in POSES.values() if p.read_joint == joint]
        assert sorted(p.q_deg[JOINT_NAMES.index(joint)] for p in gestures) == sorted(angles)
        assert all(p.ole_joint is None and p.on_body for p in gestures)
    for p in POSES.values():
        assert p.ole_joint is None or p.read_joint == p.ole_joint, p.name
    assert POSES["arm_hanging"].read_joint is None and POSES[TABLE_POSE].read_joint is None
    arm = ArmModel.default()
    for a in GONIOMETER_GESTURE_ANGLES_DEG["wrist_deviation"]:
        R_world_hand = arm.frame_placement(POSES[f"wrist_deviation_{a:g}"].q, "hand_sensor")[:3, :3]
        assert abs(R_world_hand[2, 2]) < 0.05, a  # z horizontal
    R_palm_down = arm.frame_placement(POSES["palm_down"].q, "hand_sensor")[:3, :3]
    assert abs(R_palm_down[2, 2]) > 0.95


def test_goniometer_overrides_the_nominal_angle() -> None:
    h = PoseHold(1.0, 3.0, "elbow_flexion_30", {"elbow_flexion": 33.0})
    q = np.rad2deg(h.q_reference)
    assert q[JOINT_NAMES.index("elbow_flexion")] == pytest.approx(33.0, abs=1e-12)
    assert q[JOINT_NAMES.index("shoulder_elevation")] == 0.0


def test_parse_good_file_merges_readings_of_one_hold() -> None:
    text = (
        "# comment\n\n"
        + HEADER
        + "0,2,elbow_flexion_30,elbow_flexion,31.5\n"
        + "0,2,elbow_flexion_30,forearm_pronation,4\n"
        + "3,5,palm_up,,\n"
        + "6,8.5,arm_hanging\n"
    )
    holds = parse_poses(text)
    assert [h.pose for h in holds] == ["elbow_flexion_30", "palm_up", "arm_hanging"]
    assert holds[0].goniometer_deg == {"elbow_flexion": 31.5, "forearm_pronation": 4.0}
    assert holds[2].t_end == 8.5 and holds[1].goniometer_deg == {}
    assert parse_poses("t_start,t_end,pose\n1,2,palm_up\n")[0].pose == "palm_up"


@pytest.mark.parametrize(
    ("body", "line", "words"),
    [
        ("0,2,palm_upp,,\n", 2, ["palm_upp", "palm_up"]),
        ("0,x,palm_up,,\n", 2, ["t_end", "not a number"]),
        ("2,1,palm_up,,\n", 2, ["not after"]),
        ("0,2,palm_up,elbow,3\n", 2, ["unknown joint 'elbow'"]),
        ("0,2,palm_up,elbow_flexion,\n", 2, ["angle_deg"]),
        ("0,2,palm_up,elbow_flexion,400\n", 2, ["outside", "elbow_flexion"]),
        ("0,2,palm_up,elbow_flexion,nan\n", 2, ["not finite"]),
        ("0,2,palm_up,,\n1,3,palm_up,,\n", 3, ["before the previous one ends"]),
        (
            "0,2,palm_up,,\n0,2,palm_up,elbow_flexion,3\n0,2,palm_up,elbow_flexion,4\n",
            4,
            ["second"],
        ),
        ("0,2\n", 2, ["3 or 5 fields"]),
        ("1_000,1002,palm_up,,\n", 2, ["t_start", "not a number"]),
    ],
)
def test_parse_errors_name_line_and_problem(body: str, line: int, words: list[str]) -> None:
    with pytest.raises(FormatError) as exc:
        parse_poses(HEADER + body, "p.csv")
    assert exc.value.line == line
    assert exc.value.source == "p.csv"
    for w in words:
        assert w in str(exc.value)


def test_header_is_required() -> None:
    with pytest.raises(FormatError, match="header") as exc:
        parse_poses("0,2,palm_up\n")
    assert exc.value.line == 1
    with pytest.raises(FormatError, match="no header") as exc:
        parse_poses("# only a comment\n")
    assert exc.value.line is not None


def test_read_poses_accepts_a_byte_order_mark(tmp_path: Path) -> None:
    p = tmp_path / "p.csv"
    p.write_bytes(b"\xef\xbb\xbf" + HEADER.encode() + b"0,2,palm_up,,\n")
    assert [h.pose for h in read_poses(p)] == ["palm_up"]


def test_read_poses_refuses_non_utf8_with_line(tmp_path: Path) -> None:
    p = tmp_path / "p.csv"
    p.write_bytes(HEADER.encode() + b"0,2,palm_up,,\n1\xff,2,palm_up,,\n")
    with pytest.raises(FormatError, match="UTF-8") as exc:
        read_poses(p)
    assert exc.value.line == 3
    with pytest.raises(FormatError, match="cannot read"):
        read_poses(tmp_path / "missing.csv")


_CELLS = st.sampled_from(
    ["0", "1.5", "2", "-1", "1e9", "nan", "inf", "", " ", "x", "palm_up", "elbow_flexion_30",
     "arm_hanging", "elbow_flexion", "wrist_flexion", "#", '"', '"a,b"', "\x00", "é"]
)  # fmt: skip


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.one_of(
        st.text(max_size=200),
        st.lists(st.lists(_CELLS, max_size=6).map(",".join), max_size=8).map(
            lambda rows: HEADER + "\n".join(rows)
        ),
        st.lists(st.lists(_CELLS, max_size=6).map(",".join), max_size=8).map(
            lambda rows: "\r\n".join(["t_start,t_end,pose", *rows])
        ),
    )
)
def test_garbage_never_crashes_other_than_format_error_naming_the_line(text: str) -> None:
    try:
        holds = parse_poses(text)
    except FormatError as exc:
        assert isinstance(exc.line, int) and exc.line >= 1
    else:
        assert all(isinstance(h, PoseHold) for h in holds)
        assert all(a.t_end <= b.t_start or a == b for a, b in itertools.pairwise(holds))


_HOLD_STEP = st.tuples(
    st.floats(0.0, 5.0, allow_nan=False),
    st.floats(0.01, 5.0, allow_nan=False),
    st.sampled_from(sorted(POSES)),
    st.dictionaries(st.sampled_from(JOINT_NAMES), st.floats(-25.0, 55.0), max_size=3),
)


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.lists(_HOLD_STEP, max_size=10))
def test_poses_round_trip_is_exact(tmp_path: Path, steps: list) -> None:
    holds, t = [], 0.0
    for gap, dur, pose, gonio in steps:
        t0 = t + gap
        holds.append(PoseHold(t0, t0 + dur, pose, gonio if POSES[pose].on_body else {}))
        t = t0 + dur
    p = tmp_path / "poses.csv"
    write_poses(holds, p)
    assert read_poses(p) == holds


def test_simulated_session_holds_and_goniometer() -> None:
    true, _ = sample_subject(np.random.default_rng(3))
    poses = ("arm_hanging", "elbow_flexion_60", "palm_up", "wrist_deviation_15")
    rec, holds, truth = simulate_session(true, poses=poses, hold_s=1.0, move_s=1.0, seed=4)
    assert [h.pose for h in holds] == list(poses)
    assert holds[1].t_start == pytest.approx(2.0) and holds[1].t_end == pytest.approx(3.0)
    assert set(holds[1].goniometer_deg) == {"elbow_flexion"} and holds[0].goniometer_deg == {}
    assert set(holds[3].goniometer_deg) == {"wrist_deviation"}
    traj = truth.traj
    mid = np.argmin(np.abs(traj.t - 2.5))
    actual = math.degrees(traj.q[mid, JOINT_NAMES.index("elbow_flexion")])
    assert abs(actual - 60.0) < 15.0  # pose error: N(0, 3°)
    assert abs(holds[1].goniometer_deg["elbow_flexion"] - actual) < 5.0  # goniometer: N(0, 1°)
    assert np.ptp(traj.q[(traj.t > 2.0) & (traj.t < 3.0)], axis=0).max() < 1e-9  # still
    assert truth.calibration is true
    assert rec.duration_s == pytest.approx(7.0, abs=0.01)
    with pytest.raises(OlearmError, match="did you mean"):
        simulate_session(true, poses=("palm_upp",))


def test_table_holds_have_no_goniometer_reading_and_do_not_stand_for_body_poses() -> None:
    assert not POSES[TABLE_POSE].on_body and all(
        p.on_body for n, p in POSES.items() if n != TABLE_POSE
    )
    with pytest.raises(OlearmError, match="off the body"):
        PoseHold(0.0, 1.0, TABLE_POSE, {"elbow_flexion": 10.0})
    text = "t_start,t_end,pose,joint,angle_deg\n0,1,table,,\n2,3,table,elbow_flexion,5\n"
    with pytest.raises(FormatError, match="off the body") as exc:
        parse_poses(text, "p.csv")
    assert exc.value.line == 3
    assert [h.pose for h in parse_poses(text.rsplit("2,3", 1)[0])] == [TABLE_POSE]


def test_simulated_table_holds_read_one_g_in_every_direction() -> None:
    """Off the body the modules read gravity alone (no motion, no soft tissue), and over the
    twelve holds of a plan every sensor axis points both up and down."""
    true, _ = sample_subject(np.random.default_rng(3))
    poses = (TABLE_POSE,) * TABLE_HOLDS + ("arm_hanging",)
    rec, holds, _ = simulate_session(true, poses=poses, hold_s=1.0, move_s=1.0, seed=4)
    assert holds[1].t_start == pytest.approx(1.0 + TABLE_MOVE_S)
    al = rec.aligned()
    spec = rec.meta.device.accel
    for k, f in enumerate(true.accel):
        e = true.accel[f].errors
        means = []
        for h in holds[:-1]:
            sel = (al.t > h.t_start + 0.1) & (al.t < h.t_end - 0.1) & al.present[:, k]
            means.append(e.correct(spec.counts_to_g(al.accel[sel, k]).mean(axis=0)))
        means = np.array(means)
        np.testing.assert_allclose(np.linalg.norm(means, axis=1), 1.0, atol=0.003)
        assert np.all(means.max(axis=0) > 0.9) and np.all(means.min(axis=0) < -0.9), f
