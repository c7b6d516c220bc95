"""The default 7-DOF human arm as a URDF, generated from one parameter source.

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

from dataclasses import dataclass

import numpy as np
import yourdfpy

from olearm.anthropometry import SegmentLengths
from olearm.errors import UnknownNameError

__all__ = [
    "JOINTS",
    "JOINT_NAMES",
    "OLE_JOINTS",
    "SENSOR_FRAMES",
    "SENSOR_PLACEMENTS",
    "JointSpec",
    "SensorPlacement",
    "arm_robot",
    "arm_urdf_string",
    "joint_spec",
    "mirror_axis",
    "mirror_rotation",
    "write_default_urdfs",
]


@dataclass(frozen=True)
class JointSpec:
    """One revolute joint of the arm (right-arm axis; limits in radians)."""

    name: str
    axis: tuple[float, float, float]
    lower: float
    upper: float
    paper: str


def _deg(x: float) -> float:
    return float(np.deg2rad(x))


JOINTS: tuple[JointSpec, ...] = (
    JointSpec("shoulder_plane", (0, 0, 1), _deg(-90), _deg(150), "θ2 (OLE, node 1)"),
    JointSpec("shoulder_elevation", (-1, 0, 0), _deg(-30), _deg(180), "θ0/θ1 (accel., node 1)"),
    JointSpec("shoulder_rotation", (0, 0, 1), _deg(-90), _deg(110), "θ0/θ1 (accel., node 1)"),
    JointSpec("elbow_flexion", (0, -1, 0), _deg(-10), _deg(150), "θ3 (OLE, node 2)"),
    JointSpec("forearm_pronation", (0, 0, 1), _deg(-90), _deg(90), "θ4 (from θw4, node 3)"),
    JointSpec("wrist_flexion", (1, 0, 0), _deg(-70), _deg(80), "θ5 (OLE, node 3)"),
    JointSpec("wrist_deviation", (0, 1, 0), _deg(-25), _deg(40), "θ6 (from θw6, node 3)"),
)
JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in JOINTS)
OLE_JOINTS: tuple[str, ...] = ("shoulder_plane", "elbow_flexion", "wrist_flexion")
SENSOR_FRAMES: tuple[str, ...] = ("upper_arm_sensor", "forearm_sensor", "hand_sensor")

_R_SEGMENT_SENSOR = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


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

_MIRROR = np.diag([1.0, -1.0, 1.0])


def mirror_axis(axis: np.ndarray) -> np.ndarray:
    """Mirror a rotation axis through the sagittal plane (a pseudo-vector)."""
    return -_MIRROR @ np.asarray(axis, dtype=float)


def mirror_rotation(R: np.ndarray) -> np.ndarray:
    """Mirror a rotation matrix through the sagittal plane (stays proper)."""
    return _MIRROR @ np.asarray(R, dtype=float) @ _MIRROR


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _origin(p: np.ndarray, R: np.ndarray | None = None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = p
    return T


_COLORS = {
    "skin": (0.93, 0.76, 0.62, 1.0),
    "torso": (0.55, 0.60, 0.68, 1.0),
    "joint": (0.35, 0.35, 0.40, 1.0),
    "module": (0.10, 0.45, 0.85, 1.0),
}


def _material(name: str) -> yourdfpy.Material:
    return yourdfpy.Material(name=name, color=yourdfpy.Color(rgba=np.array(_COLORS[name])))


def _cylinder(radius: float, length: float, center: np.ndarray) -> yourdfpy.Visual:
    return yourdfpy.Visual(
        origin=_origin(center),
        geometry=yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=radius, length=length)),
        material=_material("skin"),
    )


def _sphere(radius: float, name: str = "joint") -> yourdfpy.Visual:
    return yourdfpy.Visual(
        origin=np.eye(4),
        geometry=yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=radius)),
        material=_material(name),
    )


def _box(size: tuple[float, float, float], center: np.ndarray, name: str) -> yourdfpy.Visual:
    return yourdfpy.Visual(
        origin=_origin(center),
        geometry=yourdfpy.Geometry(box=yourdfpy.Box(size=np.array(size))),
        material=_material(name),
    )


def arm_robot(lengths: SegmentLengths | None = None, side: str = "right") -> yourdfpy.Robot:
    """The arm as a yourdfpy Robot description.

    Args:
        lengths: segment lengths [m]; defaults to a 1.75 m adult.
        side: "right" or "left".

    Returns:
        The URDF robot (links ``thorax`` ... ``hand`` and the three sensor links).

    Raises:
        UnknownNameError: if side is not "right" or "left".
    """
    if side not in ("right", "left"):
        raise UnknownNameError("side", side, ["right", "left"])
    L = lengths or SegmentLengths()
    mirror = side == "left"

    def pos(p: tuple[float, float, float]) -> np.ndarray:
        v = np.asarray(p, dtype=float)
        return _MIRROR @ v if mirror else v

    lateral = -1.0
    links = [
        yourdfpy.Link(
            name="thorax",
            visuals=[
                _box(
                    (0.20, 2 * L.shoulder_half_width - 0.06, 0.50),
                    pos((0.0, 0.0, -0.22)),
                    "torso",
                )
            ],
        )
    ]
    joints = []
    chain = [
        (
            "shoulder_plane",
            "thorax",
            "shoulder_plane_link",
            (0, lateral * L.shoulder_half_width, 0),
        ),
        ("shoulder_elevation", "shoulder_plane_link", "shoulder_elevation_link", (0, 0, 0)),
        ("shoulder_rotation", "shoulder_elevation_link", "upper_arm", (0, 0, 0)),
        ("elbow_flexion", "upper_arm", "elbow_link", (0, 0, -L.upper_arm)),
        ("forearm_pronation", "elbow_link", "forearm", (0, 0, 0)),
        ("wrist_flexion", "forearm", "wrist_link", (0, 0, -L.forearm)),
        ("wrist_deviation", "wrist_link", "hand", (0, 0, 0)),
    ]
    segment_visuals = {
        "upper_arm": [_sphere(0.045), _cylinder(0.04, L.upper_arm, pos((0, 0, -L.upper_arm / 2)))],
        "forearm": [_sphere(0.035), _cylinder(0.03, L.forearm, pos((0, 0, -L.forearm / 2)))],
        "hand": [
            _sphere(0.025),
            _box((0.075, 0.03, 0.8 * L.hand), pos((0.0, 0.0, -0.4 * L.hand)), "skin"),
        ],
    }
    R_carry = _rot_x(-L.carrying_angle)  # the forearm's distal end turns lateral (-y)
    for spec, (name, parent, child, offset) in zip(JOINTS, chain, strict=True):
        axis = np.asarray(spec.axis, dtype=float)
        R_origin = None
        if name == "forearm_pronation" and L.carrying_angle != 0.0:
            R_origin = mirror_rotation(R_carry) if mirror else R_carry
        joints.append(
            yourdfpy.Joint(
                name=name,
                type="revolute",
                parent=parent,
                child=child,
                origin=_origin(pos(offset), R_origin),
                axis=mirror_axis(axis) if mirror else axis,
                limit=yourdfpy.Limit(
                    effort=100.0, velocity=20.0, lower=spec.lower, upper=spec.upper
                ),
            )
        )
        links.append(yourdfpy.Link(name=child, visuals=segment_visuals.get(child, [])))
    R_seg_sensor = mirror_rotation(_R_SEGMENT_SENSOR) if mirror else _R_SEGMENT_SENSOR
    for sp in SENSOR_PLACEMENTS:
        seg_len = getattr(L, sp.segment)
        along = sp.along * seg_len if sp.along_is_fraction else sp.along
        p = pos((0.0, lateral * sp.outward, -along))
        joints.append(
            yourdfpy.Joint(
                name=f"{sp.frame}_mount",
                type="fixed",
                parent=sp.parent,
                child=sp.frame,
                origin=_origin(p, R_seg_sensor),
            )
        )
        links.append(
            yourdfpy.Link(
                name=sp.frame,
                visuals=[_box((0.045, 0.030, 0.015), np.array([0.0, 0.0, 0.0]), "module")],
            )
        )
    return yourdfpy.Robot(name=f"olearm_{side}_arm", links=links, joints=joints)


def arm_urdf_string(lengths: SegmentLengths | None = None, side: str = "right") -> str:
    """The arm URDF as XML text, validated by yourdfpy.

    Args:
        lengths: segment lengths [m].
        side: "right" or "left".

    Returns:
        URDF XML.
    """
    urdf = yourdfpy.URDF(robot=arm_robot(lengths, side), build_scene_graph=False, load_meshes=False)
    if not urdf.validate():
        raise ValueError(f"generated URDF failed validation: {urdf.errors}")
    xml = urdf.write_xml_string()
    return xml.decode() if isinstance(xml, bytes) else str(xml)


def joint_spec(name: str) -> JointSpec:
    """The spec of a joint by name."""
    for j in JOINTS:
        if j.name == name:
            return j
    raise UnknownNameError("joint", name, list(JOINT_NAMES))


def write_default_urdfs(folder: str) -> list[str]:
    """Write the default right and left arm URDFs (1.75 m adult) into folder."""
    from pathlib import Path

    from olearm.recording import atomic_write_text

    out = []
    for side in ("right", "left"):
        p = Path(folder) / f"olearm_{side}_arm.urdf"
        atomic_write_text(p, arm_urdf_string(None, side))
        out.append(str(p))
    return out


if __name__ == "__main__":
    import sys

    for path in write_default_urdfs(sys.argv[1] if len(sys.argv) > 1 else "urdf"):
        print(path)
