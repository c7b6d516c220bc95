"""The default 7-DOF human arm as a URDF, generated from one parameter source (the segment
lengths) and the arm spec (:mod:`olearm.arm.spec`: joints, axes, limits, sensor modules).

Right arm by default; the left arm is the mirror image through the sagittal plane
(:func:`~olearm.arm.spec.mirror_axis`). Regenerate the shipped defaults with
``python -m olearm.arm.urdf urdf/``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yourdfpy

from olearm._files import atomic_write_text
from olearm.arm.anthropometry import SegmentLengths
from olearm.arm.spec import (
    JOINTS,
    MIRROR,
    R_SEGMENT_SENSOR,
    SENSOR_PLACEMENTS,
    mirror_axis,
    mirror_rotation,
)
from olearm.errors import UnknownNameError

__all__ = ["CARRYING_ANGLE_JOINT", "arm_robot", "arm_urdf_string", "write_default_urdfs"]

CARRYING_ANGLE_JOINT = "forearm_pronation"
"""The joint whose origin carries the elbow's carrying angle (a fixed rotation by -angle about
x after the flexion, so that pronation turns about the forearm's own long axis)."""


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
        return MIRROR @ v if mirror else v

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

    def offset(spec_offset: str) -> tuple[float, float, float]:
        if spec_offset == "shoulder":
            return (0.0, lateral * L.shoulder_half_width, 0.0)
        if spec_offset:
            return (0.0, 0.0, -float(getattr(L, spec_offset)))
        return (0.0, 0.0, 0.0)

    segment_visuals = {
        "upper_arm": [_sphere(0.045), _cylinder(0.04, L.upper_arm, pos((0, 0, -L.upper_arm / 2)))],
        "forearm": [_sphere(0.035), _cylinder(0.03, L.forearm, pos((0, 0, -L.forearm / 2)))],
        "hand": [
            _sphere(0.025),
            _box((0.075, 0.03, 0.8 * L.hand), pos((0.0, 0.0, -0.4 * L.hand)), "skin"),
        ],
    }
    R_carry = _rot_x(-L.carrying_angle)  # the forearm's distal end turns lateral (-y)
    for spec in JOINTS:
        name, child = spec.name, spec.child
        axis = np.asarray(spec.axis, dtype=float)
        R_origin = None
        if name == CARRYING_ANGLE_JOINT and L.carrying_angle != 0.0:
            R_origin = mirror_rotation(R_carry) if mirror else R_carry
        joints.append(
            yourdfpy.Joint(
                name=name,
                type="revolute",
                parent=spec.parent,
                child=child,
                origin=_origin(pos(offset(spec.offset)), R_origin),
                axis=mirror_axis(axis) if mirror else axis,
                limit=yourdfpy.Limit(
                    effort=100.0, velocity=20.0, lower=spec.lower, upper=spec.upper
                ),
            )
        )
        links.append(yourdfpy.Link(name=child, visuals=segment_visuals.get(child, [])))
    R_seg_sensor = mirror_rotation(R_SEGMENT_SENSOR) if mirror else R_SEGMENT_SENSOR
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


def write_default_urdfs(folder: str) -> list[str]:
    """Write the default right and left arm URDFs (1.75 m adult) into folder."""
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
