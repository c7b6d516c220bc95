"""ArmModel: the human arm as a Pinocchio model, with joints, limits and sensor frames."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from olearm.arm.anthropometry import SegmentLengths
from olearm.arm.spec import OLE_JOINTS, SENSOR_FRAMES
from olearm.arm.urdf import arm_urdf_string
from olearm.errors import OlearmError, ShapeError, UnknownNameError

__all__ = ["GRAVITY_WORLD", "ArmModel", "SensorKinematics"]

GRAVITY_WORLD = np.array([0.0, 0.0, -9.80665])
"""Gravitational acceleration in the thorax (world) frame [m/s²]."""


@dataclass(frozen=True)
class SensorKinematics:
    """Kinematics of one sensor frame at (q, v, a), all in SI units.

    Attributes:
        p_world_sensor: origin position in the world frame [m].
        R_world_sensor: orientation (3x3).
        v_world_sensor: classical linear velocity in the world frame [m/s].
        a_world_sensor: classical linear acceleration in the world frame [m/s²].
        w_world_sensor: angular velocity in the world frame [rad/s].
    """

    p_world_sensor: np.ndarray
    R_world_sensor: np.ndarray
    v_world_sensor: np.ndarray
    a_world_sensor: np.ndarray
    w_world_sensor: np.ndarray

    @property
    def specific_force_sensor(self) -> np.ndarray:
        """What an ideal accelerometer reads, in the sensor frame [m/s²]."""
        return self.R_world_sensor.T @ (self.a_world_sensor - GRAVITY_WORLD)


class ArmModel:
    """A serial arm model on Pinocchio.

    Build it with :meth:`default` (the 7-DOF human arm), :meth:`from_urdf` or
    :meth:`from_dh`. Angles in radians, lengths in metres.

    Attributes:
        model: the Pinocchio model.
        data: a Pinocchio data object owned by this ArmModel (not thread-safe).
        urdf: the URDF text the model was built from.
        side: "right", "left" or "" for non-arm models.
        lengths: segment lengths for the default arm, else None.
    """

    def __init__(
        self,
        urdf: str,
        *,
        side: str = "",
        lengths: SegmentLengths | None = None,
    ) -> None:
        self.urdf = urdf
        self.model = pin.buildModelFromXML(urdf)
        self.data = self.model.createData()
        self.side = side
        self.lengths = lengths
        self._frame_ids = {f.name: i for i, f in enumerate(self.model.frames)}
        self.joint_names: tuple[str, ...] = tuple(self.model.names[1:])
        self.lower = np.array(self.model.lowerPositionLimit, dtype=float)
        self.upper = np.array(self.model.upperPositionLimit, dtype=float)

    @classmethod
    def default(
        cls,
        side: str = "right",
        *,
        height_m: float | None = None,
        lengths: SegmentLengths | None = None,
    ) -> ArmModel:
        """The 7-DOF human arm (see :mod:`olearm.arm.spec` for axes and signs).

        Args:
            side: "right" or "left".
            height_m: body height [m]; segment lengths by standard ratios.
            lengths: measured segment lengths; overrides height_m.

        Returns:
            The arm model.
        """
        if lengths is None:
            lengths = SegmentLengths.from_height(height_m) if height_m else SegmentLengths()
        return cls(arm_urdf_string(lengths, side), side=side, lengths=lengths)

    @classmethod
    def from_urdf(cls, path: str | Path) -> ArmModel:
        """Load any serial-chain URDF file.

        Args:
            path: URDF file.

        Returns:
            The model.
        """
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as exc:
            raise OlearmError(f"cannot read URDF {p}: {exc}") from exc
        try:
            return cls(text)
        except ValueError as exc:
            raise OlearmError(f"{p}: not a valid URDF: {exc}") from exc

    @classmethod
    def from_dh(cls, table: object) -> ArmModel:
        """A model from a standard DH table (see :func:`olearm.arm.dh.dh_urdf_string`)."""
        from olearm.arm.dh import dh_urdf_string

        return cls(dh_urdf_string(table))  # type: ignore[arg-type]

    @property
    def nq(self) -> int:
        """Number of joint coordinates."""
        return int(self.model.nq)

    @property
    def is_arm(self) -> bool:
        """Whether this is the default human arm (has the three sensor frames)."""
        return all(f in self._frame_ids for f in SENSOR_FRAMES)

    @property
    def ole_joints(self) -> tuple[str, ...]:
        """Joints spanned by an optical linear encoder."""
        return OLE_JOINTS if self.is_arm else ()

    def joint_index(self, name: str) -> int:
        """Index of a joint in q.

        Raises:
            UnknownNameError: for an unknown joint.
        """
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise UnknownNameError("joint", name, list(self.joint_names)) from None

    def frame_id(self, name: str) -> int:
        """Pinocchio frame index of a named frame.

        Raises:
            UnknownNameError: for an unknown frame.
        """
        try:
            return self._frame_ids[name]
        except KeyError:
            raise UnknownNameError("frame", name, list(self._frame_ids)) from None

    def check_q(self, q: np.ndarray, name: str = "q") -> np.ndarray:
        """Validate a joint vector: shape (nq,), finite.

        Raises:
            ShapeError: wrong shape.
            OlearmError: NaN or infinite entries.
        """
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.nq,):
            raise ShapeError(name, f"({self.nq},)", arr.shape)
        if not np.all(np.isfinite(arr)):
            bad = [self.joint_names[i] for i in np.flatnonzero(~np.isfinite(arr))]
            raise OlearmError(f"{name} has non-finite values at joints {bad}")
        return arr

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Clip joint angles into the anatomical limits [rad]."""
        return np.clip(q, self.lower, self.upper)

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether q respects the joint limits (within tol radians)."""
        q = self.check_q(q)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def frame_placement(self, q: np.ndarray, frame_name: str) -> np.ndarray:
        """Homogeneous transform T_world_frame (4x4) at joint angles q [rad]."""
        q = self.check_q(q)
        fid = self.frame_id(frame_name)
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array(self.data.oMf[fid].homogeneous)

    def frame_placements(self, q: np.ndarray, frame_names: tuple[str, ...]) -> list[np.ndarray]:
        """Several T_world_frame (4x4) from one kinematics pass."""
        q = self.check_q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return [np.array(self.data.oMf[self.frame_id(n)].homogeneous) for n in frame_names]

    def sensor_kinematics(
        self,
        q: np.ndarray,
        v: np.ndarray | None = None,
        a: np.ndarray | None = None,
        frames: tuple[str, ...] = SENSOR_FRAMES,
    ) -> dict[str, SensorKinematics]:
        """Position, orientation, velocity and classical acceleration of frames.

        Args:
            q: joint angles [rad], shape (nq,).
            v: joint rates [rad/s], zeros if None.
            a: joint accelerations [rad/s²], zeros if None.
            frames: frame names, the three sensor frames by default.

        Returns:
            Kinematics per frame, from one Pinocchio pass.
        """
        q = self.check_q(q)
        v = np.zeros(self.nq) if v is None else self.check_q(v, "v")
        a = np.zeros(self.nq) if a is None else self.check_q(a, "a")
        pin.forwardKinematics(self.model, self.data, q, v, a)
        pin.updateFramePlacements(self.model, self.data)
        out = {}
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for name in frames:
            fid = self.frame_id(name)
            M = self.data.oMf[fid]
            vel = pin.getFrameVelocity(self.model, self.data, fid, lwa)
            acc = pin.getFrameClassicalAcceleration(self.model, self.data, fid, lwa)
            out[name] = SensorKinematics(
                p_world_sensor=np.array(M.translation),
                R_world_sensor=np.array(M.rotation),
                v_world_sensor=np.array(vel.linear),
                a_world_sensor=np.array(acc.linear),
                w_world_sensor=np.array(vel.angular),
            )
        return out

    def specific_force(
        self,
        q: np.ndarray,
        v: np.ndarray | None = None,
        a: np.ndarray | None = None,
        frames: tuple[str, ...] = SENSOR_FRAMES,
    ) -> np.ndarray:
        """Ideal accelerometer readings f = R_world_sensorᵀ (a - g) per frame [m/s²].

        Returns:
            Array (len(frames), 3).
        """
        kin = self.sensor_kinematics(q, v, a, frames)
        return np.array([kin[f].specific_force_sensor for f in frames])
