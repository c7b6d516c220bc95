"""The arm spec: the one table of joints, axes, limits, sensor modules and segments.

Everything that depends on which joints the arm has is built from :data:`JOINTS` (and
everything about where the modules sit from :data:`SENSOR_PLACEMENTS`): the URDF, the
Pinocchio model, the motion-capture IK, poses, plans and trajectories. Adding a joint means
editing this table.

Conventions (right arm; the left arm is the mirror image through the sagittal plane):

* Thorax frame ``thorax`` (the root): x anterior, y left, z up; origin on the mid-line
  at the height of the glenohumeral (GH) centres.
* At the zero pose (arm hanging at the side, elbow straight, thumb forward, palm facing
  the body, wrist neutral) every joint and segment frame is parallel to the thorax frame:
  x anterior, y left (medial for the right arm), z along the segment pointing proximally.
* Joints, in chain order (ISB, Wu et al. 2005, Y-X-Y humerus), each a rotation about an
  axis of the frame it moves in:

  ======================  ========  =================================================
  joint                   axis (R)  positive direction
  ======================  ========  =================================================
  ``shoulder_plane``      +z        plane of elevation: 0 abduction plane, +90° flexion
  ``shoulder_elevation``  -x        arm raised from hanging, in that plane
  ``shoulder_rotation``   +z        internal rotation of the humerus
  ``elbow_flexion``       -y        flexion
  ``forearm_pronation``   +z        pronation (thumb turns toward the body)
  ``wrist_flexion``       +x        flexion (hand toward the palm)
  ``wrist_deviation``     +y        ulnar deviation
  ======================  ========  =================================================

  Mirroring for the left arm maps positions ``(x, y, z) -> (x, -y, z)`` and axes
  ``a -> (-a_x, a_y, -a_z)`` so that every positive direction keeps its anatomical meaning.
* Carrying angle (``SegmentLengths.carrying_angle``, 0 by default): a fixed rotation by
  −angle about x between ``elbow_flexion`` and ``forearm_pronation``, so the extended
  forearm deviates laterally and pronation turns about the forearm's own long axis; with it,
  the forearm and hand frames at the zero pose are tilted by that angle from the thorax's.
* Sensor modules (frames ``upper_arm_sensor``, ``forearm_sensor``, ``hand_sensor``): x
  along the segment pointing proximally, z out of the skin (lateral on the upper arm,
  dorsal on the forearm and hand), y = z x x. At rest an accelerometer whose x is vertical
  reads +1 g on x, the convention of the paper's eq. 4.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from olearm.errors import OlearmError, UnknownNameError

__all__ = [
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
    "JointSpec",
    "ModuleSpec",
    "SensorPlacement",
    "joint_angles_deg",
    "joint_index",
    "joint_limits",
    "joint_spec",
    "joint_vector",
    "joint_vector_deg",
    "mirror_axis",
    "mirror_rotation",
]


@dataclass(frozen=True)
class JointSpec:
    """One revolute joint of the arm, in chain order.

    Attributes:
        name: joint name.
        axis: rotation axis of the right arm, in the frame the joint moves in (which is
            parallel to the thorax at the zero pose).
        lower: lower anatomical limit [rad].
        upper: upper anatomical limit [rad].
        paper: the paper's variable and the sensor that sees it (§IV-B).
        parent: the link the joint hangs from.
        child: the link it moves.
        offset: where its centre sits on the parent: ``"shoulder"`` (the glenohumeral
            centre, ``shoulder_half_width`` lateral of the thorax origin), the name of the
            segment whose length lies between it and the previous joint centre (along the
            parent's -z), or ``""`` (at the previous joint's centre).
    """

    name: str
    axis: tuple[float, float, float]
    lower: float
    upper: float
    paper: str
    parent: str
    child: str
    offset: str = ""


def _deg(x: float) -> float:
    return float(np.deg2rad(x))


# fmt: off
JOINTS: tuple[JointSpec, ...] = (
    JointSpec("shoulder_plane", (0, 0, 1), _deg(-90), _deg(150), "θ2 (OLE, node 1)",
              "thorax", "shoulder_plane_link", "shoulder"),
    JointSpec("shoulder_elevation", (-1, 0, 0), _deg(-30), _deg(180), "θ0/θ1 (accel., node 1)",
              "shoulder_plane_link", "shoulder_elevation_link"),
    JointSpec("shoulder_rotation", (0, 0, 1), _deg(-90), _deg(110), "θ0/θ1 (accel., node 1)",
              "shoulder_elevation_link", "upper_arm"),
    JointSpec("elbow_flexion", (0, -1, 0), _deg(-10), _deg(150), "θ3 (OLE, node 2)",
              "upper_arm", "elbow_link", "upper_arm"),
    JointSpec("forearm_pronation", (0, 0, 1), _deg(-90), _deg(90), "θ4 (from θw4, node 3)",
              "elbow_link", "forearm"),
    JointSpec("wrist_flexion", (1, 0, 0), _deg(-70), _deg(80), "θ5 (OLE, node 3)",
              "forearm", "wrist_link", "forearm"),
    JointSpec("wrist_deviation", (0, 1, 0), _deg(-25), _deg(40), "θ6 (from θw6, node 3)",
              "wrist_link", "hand"),
)
# fmt: on
JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in JOINTS)


@dataclass(frozen=True)
class ModuleSpec:
    """One body-worn module (a node of the sensor network, §III-IV).

    Attributes:
        node: its node ID on the CAN bus.
        location: the location name in its messages (§III ``<location>``).
        ole_joint: the joint its optical linear encoder spans.
        frame: its sensor frame (where its accelerometer sits; see SENSOR_PLACEMENTS).
    """

    node: int
    location: str
    ole_joint: str
    frame: str


MODULES: tuple[ModuleSpec, ...] = (
    ModuleSpec(1, "shoulder", "shoulder_plane", "upper_arm_sensor"),
    ModuleSpec(2, "elbow", "elbow_flexion", "forearm_sensor"),
    ModuleSpec(3, "wrist", "wrist_flexion", "hand_sensor"),
)
"""The three modules, in node order (upper arm, forearm, hand)."""
OLE_JOINTS: tuple[str, ...] = tuple(m.ole_joint for m in MODULES)
SENSOR_FRAMES: tuple[str, ...] = tuple(m.frame for m in MODULES)

R_SEGMENT_SENSOR = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class SensorPlacement:
    """Where a module sits on its segment (right arm, segment frame at the zero pose).

    Attributes:
        frame: sensor frame name.
        parent: link the module is strapped to.
        along: distance from the proximal joint centre, as a fraction of the segment
            length (or metres if ``along_is_fraction`` is False).
        along_is_fraction: whether ``along`` is a fraction of the segment length.
        outward: distance of the module from the segment axis, toward -y [m].
        segment: which SegmentLengths entry scales ``along``.
    """

    frame: str
    parent: str
    along: float
    along_is_fraction: bool
    outward: float
    segment: str


SENSOR_PLACEMENTS: tuple[SensorPlacement, ...] = (
    SensorPlacement("upper_arm_sensor", "upper_arm", 0.6, True, 0.045, "upper_arm"),
    SensorPlacement("forearm_sensor", "forearm", 0.7, True, 0.035, "forearm"),
    SensorPlacement("hand_sensor", "hand", 0.04, False, 0.020, "hand"),
)

MIRROR = np.diag([1.0, -1.0, 1.0])


def mirror_axis(axis: np.ndarray) -> np.ndarray:
    """Mirror a rotation axis through the sagittal plane (a pseudo-vector)."""
    return -MIRROR @ np.asarray(axis, dtype=float)


def mirror_rotation(R: np.ndarray) -> np.ndarray:
    """Mirror a rotation matrix through the sagittal plane (stays proper)."""
    return MIRROR @ np.asarray(R, dtype=float) @ MIRROR


SEGMENTS: tuple[str, ...] = tuple(sp.parent for sp in SENSOR_PLACEMENTS)
"""The segments that carry a module, proximal first (one module each)."""
SEGMENT_END_JOINT: dict[str, int] = {
    seg: next(k for k, j in enumerate(JOINTS) if j.child == seg) for seg in SEGMENTS
}
"""Segment -> index of the last joint before it (its orientation is the chain up to there)."""
SEGMENT_OF_SENSOR: dict[str, str] = {sp.frame: sp.parent for sp in SENSOR_PLACEMENTS}
"""Sensor frame -> the segment it is strapped to."""


def joint_spec(name: str) -> JointSpec:
    """The spec of a joint by name.

    Raises:
        UnknownNameError: for a name that is not a joint of the arm.
    """
    for j in JOINTS:
        if j.name == name:
            return j
    raise UnknownNameError("joint", name, list(JOINT_NAMES))


def joint_index(name: str) -> int:
    """Position of a joint in joint vectors (:data:`JOINT_NAMES` order).

    Raises:
        UnknownNameError: for a name that is not a joint of the arm.
    """
    try:
        return JOINT_NAMES.index(name)
    except ValueError:
        raise UnknownNameError("joint", name, list(JOINT_NAMES)) from None


def joint_limits() -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper joint limits [rad], (nq,) each, :data:`JOINT_NAMES` order."""
    return np.array([j.lower for j in JOINTS]), np.array([j.upper for j in JOINTS])


def joint_vector(angles: Mapping[str, float], default: float = 0.0) -> np.ndarray:
    """A joint vector from joint-name keyed values (joints not named get ``default``).

    Args:
        angles: joint name -> value (any unit; the vector has the same).
        default: value of the joints not in ``angles``.

    Returns:
        (nq,) float array in :data:`JOINT_NAMES` order.

    Raises:
        UnknownNameError: a key that is not a joint.
        OlearmError: a value that is not a finite number.
    """
    out = np.full(len(JOINT_NAMES), float(default))
    for name, value in angles.items():
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise OlearmError(f"joint {name!r}: {value!r} is not a number") from None
        if not np.isfinite(v):
            raise OlearmError(f"joint {name!r}: {value!r} is not finite")
        out[joint_index(name)] = v
    return out


def joint_vector_deg(angles_deg: Mapping[str, float]) -> np.ndarray:
    """:func:`joint_vector` of angles in degrees, returned in radians (others 0)."""
    return np.deg2rad(joint_vector(angles_deg))


def joint_angles_deg(q: np.ndarray) -> dict[str, float]:
    """A joint vector [rad] as joint name -> angle [deg]."""
    arr = np.asarray(q, float)
    if arr.shape != (len(JOINT_NAMES),):
        raise OlearmError(f"a joint vector has {len(JOINT_NAMES)} entries, got shape {arr.shape}")
    return {j: float(np.rad2deg(v)) for j, v in zip(JOINT_NAMES, arr, strict=True)}
