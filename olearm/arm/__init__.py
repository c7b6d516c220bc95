"""The arm: the joint spec (the one table of joints, axes, limits and sensor modules),
URDF generation, the Pinocchio :class:`ArmModel`, anthropometry and the paper's DH tables.

Names load their module on first use (``import olearm.arm`` is cheap).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from olearm._package import lazy_exports

if TYPE_CHECKING:
    from olearm.arm.anthropometry import CARRYING_ANGLE_RANGE, HEIGHT_RATIOS, SegmentLengths
    from olearm.arm.dh import DHRow, dh_robot, dh_urdf_string, table_i, transform
    from olearm.arm.model import GRAVITY_WORLD, ArmModel, SensorKinematics
    from olearm.arm.rotations import (
        hat,
        left_jacobian_inverse,
        right_jacobian,
        rotation_from_correlation,
    )
    from olearm.arm.spec import (
        JOINT_NAMES,
        JOINTS,
        MIRROR,
        MODULES,
        OLE_JOINTS,
        R_SEGMENT_SENSOR,
        SEGMENT_END_JOINT,
        SEGMENT_OF_SENSOR,
        SEGMENTS,
        SENSOR_FRAMES,
        SENSOR_PLACEMENTS,
        JointSpec,
        ModuleSpec,
        SensorPlacement,
        joint_angles_deg,
        joint_index,
        joint_limits,
        joint_spec,
        joint_vector,
        joint_vector_deg,
        mirror_axis,
        mirror_rotation,
    )
    from olearm.arm.urdf import (
        CARRYING_ANGLE_JOINT,
        arm_robot,
        arm_urdf_string,
        write_default_urdfs,
    )

__all__ = [
    "CARRYING_ANGLE_JOINT",
    "CARRYING_ANGLE_RANGE",
    "GRAVITY_WORLD",
    "HEIGHT_RATIOS",
    "JOINTS",
    "JOINT_NAMES",
    "MIRROR",
    "MODULES",
    "OLE_JOINTS",
    "R_SEGMENT_SENSOR",
    "SEGMENTS",
    "SEGMENT_END_JOINT",
    "SEGMENT_OF_SENSOR",
    "SENSOR_FRAMES",
    "SENSOR_PLACEMENTS",
    "ArmModel",
    "DHRow",
    "JointSpec",
    "ModuleSpec",
    "SegmentLengths",
    "SensorKinematics",
    "SensorPlacement",
    "arm_robot",
    "arm_urdf_string",
    "dh_robot",
    "dh_urdf_string",
    "hat",
    "joint_angles_deg",
    "joint_index",
    "joint_limits",
    "joint_spec",
    "joint_vector",
    "joint_vector_deg",
    "left_jacobian_inverse",
    "mirror_axis",
    "mirror_rotation",
    "right_jacobian",
    "rotation_from_correlation",
    "table_i",
    "transform",
    "write_default_urdfs",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "ArmModel": ".model",
        "CARRYING_ANGLE_JOINT": ".urdf",
        "CARRYING_ANGLE_RANGE": ".anthropometry",
        "DHRow": ".dh",
        "GRAVITY_WORLD": ".model",
        "HEIGHT_RATIOS": ".anthropometry",
        "JOINTS": ".spec",
        "JOINT_NAMES": ".spec",
        "JointSpec": ".spec",
        "MIRROR": ".spec",
        "MODULES": ".spec",
        "ModuleSpec": ".spec",
        "OLE_JOINTS": ".spec",
        "R_SEGMENT_SENSOR": ".spec",
        "SEGMENTS": ".spec",
        "SEGMENT_END_JOINT": ".spec",
        "SEGMENT_OF_SENSOR": ".spec",
        "SENSOR_FRAMES": ".spec",
        "SENSOR_PLACEMENTS": ".spec",
        "SegmentLengths": ".anthropometry",
        "SensorKinematics": ".model",
        "SensorPlacement": ".spec",
        "arm_robot": ".urdf",
        "arm_urdf_string": ".urdf",
        "dh_robot": ".dh",
        "dh_urdf_string": ".dh",
        "hat": ".rotations",
        "joint_angles_deg": ".spec",
        "joint_index": ".spec",
        "joint_limits": ".spec",
        "joint_spec": ".spec",
        "joint_vector": ".spec",
        "joint_vector_deg": ".spec",
        "left_jacobian_inverse": ".rotations",
        "mirror_axis": ".spec",
        "mirror_rotation": ".spec",
        "right_jacobian": ".rotations",
        "rotation_from_correlation": ".rotations",
        "table_i": ".dh",
        "transform": ".dh",
        "write_default_urdfs": ".urdf",
    },
)
