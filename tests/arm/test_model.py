"""Arm model: URDF <-> Pinocchio, conventions, kinematics against finite differences."""

from __future__ import annotations

import io

import numpy as np
import pytest
import yourdfpy

from olearm import OlearmError, ShapeError, UnknownNameError
from olearm.arm.anthropometry import SegmentLengths
from olearm.arm.model import GRAVITY_WORLD, ArmModel
from olearm.arm.spec import JOINT_NAMES, SENSOR_FRAMES
from olearm.arm.urdf import arm_urdf_string
from olearm.sensors.specific_force import SensorModel


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.default()


def _random_q(arm: ArmModel, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(arm.lower, arm.upper)


def test_joint_order_and_limits(arm: ArmModel) -> None:
    assert arm.joint_names == JOINT_NAMES
    assert arm.nq == 7
    assert np.all(arm.lower < 0) and np.all(arm.upper > 0)
    assert np.rad2deg(arm.upper[arm.joint_index("elbow_flexion")]) == pytest.approx(150.0)


@pytest.mark.parametrize("side", ["right", "left"])
def test_urdf_and_pinocchio_agree(side: str) -> None:
    """yourdfpy's own forward kinematics of the URDF equals Pinocchio's."""
    lengths = SegmentLengths.from_height(1.62)
    arm = ArmModel.default(side, lengths=lengths)
    urdf = yourdfpy.URDF.load(
        io.BytesIO(arm_urdf_string(lengths, side).encode()), load_meshes=False
    )
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = _random_q(arm, rng)
        urdf.update_cfg(dict(zip(JOINT_NAMES, q, strict=True)))
        for frame in (*SENSOR_FRAMES, "hand", "forearm", "upper_arm"):
            T_urdf = urdf.get_transform(frame, "thorax")
            np.testing.assert_allclose(arm.frame_placement(q, frame), T_urdf, atol=1e-12)


def test_zero_pose_geometry(arm: ArmModel) -> None:
    """Arm hanging straight down on the right (y < 0); sensors on the lateral side."""
    q = np.zeros(7)
    L = arm.lengths
    assert L is not None
    gh = arm.frame_placement(q, "upper_arm")[:3, 3]
    wrist = arm.frame_placement(q, "hand")[:3, 3]
    np.testing.assert_allclose(gh, [0, -L.shoulder_half_width, 0], atol=1e-12)
    np.testing.assert_allclose(wrist - gh, [0, 0, -(L.upper_arm + L.forearm)], atol=1e-12)
    for f in SENSOR_FRAMES:
        T = arm.frame_placement(q, f)
        np.testing.assert_allclose(T[:3, 0], [0, 0, 1], atol=1e-12)  # x proximal (up)
        np.testing.assert_allclose(T[:3, 2], [0, -1, 0], atol=1e-12)  # z lateral (out)
        assert T[1, 3] < gh[1]


def test_carrying_angle_tilts_the_extended_forearm_laterally() -> None:
    L = SegmentLengths(carrying_angle=np.deg2rad(12.0))
    for side, lateral in (("right", -1.0), ("left", 1.0)):
        arm = ArmModel.default(side, lengths=L)
        q = np.zeros(7)
        elbow = arm.frame_placement(q, "forearm")[:3, 3]
        wrist = arm.frame_placement(q, "hand")[:3, 3]
        d = (wrist - elbow) / np.linalg.norm(wrist - elbow)
        assert np.rad2deg(np.arcsin(lateral * d[1])) == pytest.approx(12.0)
        z = arm.frame_placement(q, "forearm")[:3, 2]
        np.testing.assert_allclose(z, -d, atol=1e-12)  # pronation turns about the forearm
    with pytest.raises(OlearmError, match="carrying_angle"):
        SegmentLengths(carrying_angle=np.deg2rad(50.0))
    m = SegmentLengths.measured(0.3, 0.25, carrying_angle_deg=10.0)
    assert m.carrying_angle == pytest.approx(np.deg2rad(10.0))


def test_left_arm_is_the_mirror_image() -> None:
    L = SegmentLengths(carrying_angle=np.deg2rad(10.0))
    right, left = ArmModel.default("right", lengths=L), ArmModel.default("left", lengths=L)
    M = np.diag([1.0, -1.0, 1.0])
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = _random_q(right, rng)
        for f in (*SENSOR_FRAMES, "hand"):
            Tr, Tl = right.frame_placement(q, f), left.frame_placement(q, f)
            np.testing.assert_allclose(Tl[:3, 3], M @ Tr[:3, 3], atol=1e-12)
            np.testing.assert_allclose(Tl[:3, :3], M @ Tr[:3, :3] @ M, atol=1e-12)
            assert np.linalg.det(Tl[:3, :3]) == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("joint", "moves", "expect"),
    [
        ("shoulder_elevation", "hand", lambda p: p[1] < -0.5),  # abduction: hand to the side
        ("elbow_flexion", "hand", lambda p: p[0] > 0.2),  # flexion: hand forward
        ("shoulder_rotation", "hand", lambda p: p[1] > -0.3),  # internal: hand to the belly
    ],
)
def test_positive_directions(arm: ArmModel, joint: str, moves: str, expect: object) -> None:
    q = np.zeros(7)
    if joint == "shoulder_rotation":
        q[arm.joint_index("elbow_flexion")] = np.pi / 2
    q[arm.joint_index(joint)] = np.pi / 2
    p = arm.frame_placement(q, moves)[:3, 3]
    assert expect(p), p  # type: ignore[operator]


def test_plane_of_elevation_90_is_forward_flexion(arm: ArmModel) -> None:
    q = np.zeros(7)
    q[0], q[1] = np.pi / 2, np.pi / 2
    gh = arm.frame_placement(q, "upper_arm")[:3, 3]
    elbow = arm.frame_placement(q, "forearm")[:3, 3]
    d = (elbow - gh) / np.linalg.norm(elbow - gh)
    np.testing.assert_allclose(d, [1, 0, 0], atol=1e-12)


def test_sensor_velocity_and_acceleration_match_finite_differences(arm: ArmModel) -> None:
    rng = np.random.default_rng(5)
    dt = 1e-5
    for _ in range(5):
        q0, v0, a0 = _random_q(arm, rng) * 0.8, rng.normal(0, 1.5, 7), rng.normal(0, 5, 7)

        def pos(
            t: float, q0: np.ndarray = q0, v0: np.ndarray = v0, a0: np.ndarray = a0
        ) -> dict[str, np.ndarray]:
            q = q0 + v0 * t + 0.5 * a0 * t * t
            return {f: arm.frame_placement(q, f)[:3, 3] for f in SENSOR_FRAMES}

        kin = arm.sensor_kinematics(q0, v0, a0)
        pm, p0, pp = pos(-dt), pos(0.0), pos(dt)
        for f in SENSOR_FRAMES:
            np.testing.assert_allclose(kin[f].v_world_sensor, (pp[f] - pm[f]) / (2 * dt), atol=1e-6)
            acc_fd = (pp[f] - 2 * p0[f] + pm[f]) / dt**2
            np.testing.assert_allclose(kin[f].a_world_sensor, acc_fd, atol=2e-3)


def test_accelerometer_reads_plus_one_g_on_x_at_rest(arm: ArmModel) -> None:
    f = arm.specific_force(np.zeros(7))
    np.testing.assert_allclose(f, np.tile([9.80665, 0, 0], (3, 1)), atol=1e-12)


def test_specific_force_of_a_spinning_elbow(arm: ArmModel) -> None:
    """Arm forward-horizontal, elbow turning at constant rate in a horizontal plane:
    the forearm module feels gravity plus the centripetal ω²r toward the elbow."""
    q = np.zeros(7)
    q[0], q[1] = np.pi / 2, np.pi / 2  # arm forward, horizontal
    # at this pose the elbow axis is already vertical
    q[3] = 0.5
    w = 2.0
    v = np.zeros(7)
    v[3] = w
    kin = arm.sensor_kinematics(q, v, np.zeros(7))["forearm_sensor"]
    elbow = arm.frame_placement(q, "forearm")[:3, 3]
    axis = arm.frame_placement(q, "forearm")[:3, 1]
    assert abs(axis[2]) == pytest.approx(1.0, abs=1e-9)
    r_vec = kin.p_world_sensor - elbow
    r_perp = r_vec - axis * (axis @ r_vec)
    expected_world = -(w**2) * r_perp - GRAVITY_WORLD
    np.testing.assert_allclose(
        kin.specific_force_sensor, kin.R_world_sensor.T @ expected_world, atol=1e-9
    )


def _static_measurement_jacobian(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    sm = SensorModel(arm)
    _, H = sm.specific_force_jacobian(q, np.zeros(7), np.zeros(7))
    ole = np.zeros((3, 7))
    for k, j in enumerate(("shoulder_plane", "elbow_flexion", "wrist_flexion")):
        ole[k, arm.joint_index(j)] = 1.0
    return np.vstack([ole, H[:, :7]])


def test_joint_state_observable_at_generic_poses(arm: ArmModel) -> None:
    rng = np.random.default_rng(6)
    for _ in range(20):
        q = _random_q(arm, rng)
        H = _static_measurement_jacobian(arm, q)
        s = np.linalg.svd(H, compute_uv=False)
        assert np.linalg.matrix_rank(H, tol=1e-6) == 7
        assert s[-1] > 1e-3


def test_hanging_arm_blind_to_rotation_and_pronation(arm: ArmModel) -> None:
    H = _static_measurement_jacobian(arm, np.zeros(7))
    assert np.linalg.matrix_rank(H, tol=1e-9) == 5
    null = np.linalg.svd(H)[2][5:]
    # the null space lies in shoulder_rotation / forearm_pronation / shoulder_plane
    blind = [
        arm.joint_index(j) for j in ("shoulder_plane", "shoulder_rotation", "forearm_pronation")
    ]
    assert np.abs(np.delete(null, blind, axis=1)).max() < 1e-9
    assert (
        np.abs(
            null[:, [arm.joint_index("shoulder_rotation"), arm.joint_index("forearm_pronation")]]
        ).max()
        > 0.5
    )


def test_bad_input(arm: ArmModel) -> None:
    with pytest.raises(ShapeError, match=r"expected shape \(7,\)"):
        arm.frame_placement(np.zeros(6), "hand")
    with pytest.raises(OlearmError, match="non-finite"):
        arm.frame_placement(np.full(7, np.nan), "hand")
    with pytest.raises(UnknownNameError, match="unknown frame 'elbo'"):
        arm.frame_placement(np.zeros(7), "elbo")
    with pytest.raises(UnknownNameError, match="unknown joint"):
        arm.joint_index("knee")
    with pytest.raises(UnknownNameError, match="unknown side"):
        ArmModel.default("middle")
    with pytest.raises(OlearmError, match="plausible"):
        SegmentLengths.from_height(175.0)
    with pytest.raises(OlearmError, match="metres, not mm"):
        SegmentLengths.measured(300.0, 250.0)


def test_from_urdf_file(tmp_path: object) -> None:
    from pathlib import Path

    p = Path(str(tmp_path)) / "arm.urdf"
    p.write_text(arm_urdf_string())
    m = ArmModel.from_urdf(p)
    assert m.joint_names == JOINT_NAMES and m.is_arm
    bad = Path(str(tmp_path)) / "bad.urdf"
    bad.write_text("<robot><link></robot>")
    with pytest.raises(OlearmError, match="not a valid URDF"):
        ArmModel.from_urdf(bad)
    with pytest.raises(OlearmError, match="cannot read"):
        ArmModel.from_urdf(Path(str(tmp_path)) / "missing.urdf")


def test_shipped_urdfs_are_the_generated_defaults() -> None:
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "urdf"
    for side in ("right", "left"):
        assert (root / f"olearm_{side}_arm.urdf").read_text() == arm_urdf_string(None, side)
