"""The paper's Denavit-Hartenberg kinematics (eq. 5, Table I) as data, and DH -> URDF.

Eq. 5 is the standard DH transform from frame i-1 to frame i::

    T = Rot_z(θ) · Trans_z(d) · Trans_x(a) · Rot_x(α)

Table I lists seven rows "Joint i = 0..6" with variables θ1..θ7. As printed it does not
match the paper's own text: the text calls the elbow angle θ3 (OLE of node 2) and has the
wrist rotation θ5 measured by node 3, while the table gives θ3 to row 2, a row with zero
offsets (d = a = 0) that shares its origin with rows 0 and 1, i.e. a third rotation at the
shoulder. The segment offsets (d3, a3) and (d4, a4) only appear in rows 3 and 4, so the
text's numbering (θ0..θ6 for rows 0..6) is the one that puts the elbow at an offset joint.
olearm reproduces the table exactly as printed (:func:`table_i`) and does not build its
default arm from it: the default arm (:mod:`olearm.arm.spec`) follows the ISB
recommendation, with the mapping to the paper's θ0..θ6 given in ``JointSpec.paper``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import yourdfpy

from olearm.errors import OlearmError

__all__ = ["DHRow", "dh_robot", "dh_urdf_string", "table_i", "transform"]


def transform(theta: float, alpha: float, d: float, a: float) -> np.ndarray:
    """Eq. 5: the standard DH transform T_{i-1,i}.

    Args:
        theta: joint angle about z_{i-1} [rad].
        alpha: twist about x_i [rad].
        d: offset along z_{i-1} [m].
        a: length along x_i [m].

    Returns:
        4x4 homogeneous transform.
    """
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -ca * st, sa * st, a * ct],
            [st, ca * ct, -sa * ct, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


@dataclass(frozen=True)
class DHRow:
    """One row of a standard DH table (angles in rad, lengths in m).

    Attributes:
        name: joint variable name.
        alpha: twist [rad].
        d: offset [m].
        a: length [m].
        theta_offset: constant added to the joint variable [rad].
        lower: lower joint limit [rad].
        upper: upper joint limit [rad].
    """

    name: str
    alpha: float
    d: float
    a: float
    theta_offset: float = 0.0
    lower: float = -np.pi
    upper: float = np.pi

    def transform(self, theta: float) -> np.ndarray:
        """T_{i-1,i} at joint variable theta [rad]."""
        return transform(theta + self.theta_offset, self.alpha, self.d, self.a)


def table_i(d3: float, a3: float, d4: float, a4: float) -> tuple[DHRow, ...]:
    """Table I of the paper, exactly as printed (α in the table is in degrees).

    Args:
        d3: row 3 offset [m].
        a3: row 3 length [m].
        d4: row 4 offset [m].
        a4: row 4 length [m].

    Returns:
        Seven rows, variables theta1..theta7.
    """
    alphas_deg = (90.0, -90.0, 90.0, 0.0, 90.0, -90.0, -90.0)
    ds = (0.0, 0.0, 0.0, d3, d4, 0.0, 0.0)
    as_ = (0.0, 0.0, 0.0, a3, a4, 0.0, 0.0)
    return tuple(
        DHRow(f"theta{i + 1}", float(np.deg2rad(al)), d, a)
        for i, (al, d, a) in enumerate(zip(alphas_deg, ds, as_, strict=True))
    )


def _origin(T: np.ndarray | None = None) -> np.ndarray:
    return np.eye(4) if T is None else T


def dh_robot(table: Sequence[DHRow], name: str = "dh_chain") -> yourdfpy.Robot:
    """A URDF description of a DH chain.

    Joint ``row.name`` rotates about z of frame ``dh{i-1}`` (``dh_base`` for row 0); the
    fixed frame ``dh{i}`` is then placed by Trans_z(d)·Trans_x(a)·Rot_x(α), so ``dh{i}``
    sits at the product of rows 0..i from the base.

    Raises:
        OlearmError: if the table is empty or a row is malformed.
    """
    rows = list(table)
    if not rows:
        raise OlearmError("DH table is empty")
    links = [yourdfpy.Link(name="dh_base")]
    joints = []
    parent = "dh_base"
    for i, row in enumerate(rows):
        if not isinstance(row, DHRow):
            raise OlearmError(f"DH table row {i} is {type(row).__name__}, expected DHRow")
        vals = (row.alpha, row.d, row.a, row.theta_offset)
        if not all(np.isfinite(v) for v in vals):
            raise OlearmError(f"DH table row {i} ({row.name}) has non-finite values")
        rot_link = f"dh{i}_rotor"
        links.append(yourdfpy.Link(name=rot_link))
        offset = np.eye(4)
        offset[:3, :3] = transform(row.theta_offset, 0.0, 0.0, 0.0)[:3, :3]
        joints.append(
            yourdfpy.Joint(
                name=row.name,
                type="revolute",
                parent=parent,
                child=rot_link,
                origin=offset,
                axis=np.array([0.0, 0.0, 1.0]),
                limit=yourdfpy.Limit(effort=1.0, velocity=10.0, lower=row.lower, upper=row.upper),
            )
        )
        links.append(yourdfpy.Link(name=f"dh{i}"))
        joints.append(
            yourdfpy.Joint(
                name=f"dh{i}_fixed",
                type="fixed",
                parent=rot_link,
                child=f"dh{i}",
                origin=transform(0.0, row.alpha, row.d, row.a),
            )
        )
        parent = f"dh{i}"
    return yourdfpy.Robot(name=name, links=links, joints=joints)


def dh_urdf_string(table: Sequence[DHRow], name: str = "dh_chain") -> str:
    """URDF XML of a DH chain (see :func:`dh_robot`), validated by yourdfpy."""
    urdf = yourdfpy.URDF(robot=dh_robot(table, name), build_scene_graph=False, load_meshes=False)
    if not urdf.validate():
        raise OlearmError(f"DH URDF failed validation: {urdf.errors}")
    xml = urdf.write_xml_string()
    return xml.decode() if isinstance(xml, bytes) else str(xml)
