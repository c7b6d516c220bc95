"""The pose library and the session plans of a calibration session.

Every pose is given by joint name (the joints it does not name are at 0, the zero pose's
angle) with a description of how the subject takes it, so a joint added to the arm spec
joins every pose at its zero; the plans are pose sequences with hold and move durations.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from olearm.arm.spec import joint_vector

__all__ = [
    "DEFAULT_SESSION",
    "GESTURE_ANGLES_DEG",
    "GONIOMETER_GESTURE_ANGLES_DEG",
    "POSES",
    "SESSIONS",
    "TABLE_HOLDS",
    "TABLE_MOVE_S",
    "TABLE_POSE",
    "THOROUGH_SESSION",
    "Pose",
]


@dataclass(frozen=True)
class Pose:
    """A named posture of the library.

    Attributes:
        name: pose name used in the poses CSV.
        angles_deg: nominal angles [deg] by joint name; joints not named are at 0.
        description: how the subject takes the pose.
        ole_joint: the OLE joint this pose is a gesture of (None for static postures).
        on_body: False for the table holds, in which the modules lie off the body in
            orientations nobody measures (the angles are then meaningless).
        read_joint: the joint the examiner reads with a goniometer in this pose: the OLE
            joint of an OLE gesture, the gesture's joint of a goniometer gesture
            (:data:`GONIOMETER_GESTURE_ANGLES_DEG`), None otherwise.
    """

    name: str
    angles_deg: Mapping[str, float]
    description: str
    ole_joint: str | None = None
    on_body: bool = True
    read_joint: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "angles_deg", MappingProxyType(dict(self.angles_deg)))
        joint_vector(self.angles_deg)  # refuses unknown joints and non-numbers

    @property
    def q_deg(self) -> tuple[float, ...]:
        """Nominal joint vector [deg] in :data:`~olearm.arm.spec.JOINT_NAMES` order."""
        return tuple(float(v) for v in joint_vector(self.angles_deg))

    @property
    def q(self) -> np.ndarray:
        """Nominal joint vector [rad]."""
        return np.deg2rad(np.asarray(self.q_deg, float))


GESTURE_ANGLES_DEG: dict[str, tuple[float, ...]] = {
    "shoulder_plane": (-30.0, 0.0, 30.0, 60.0, 90.0, 120.0),
    "elbow_flexion": (0.0, 30.0, 60.0, 90.0, 120.0, 150.0),
    "wrist_flexion": (-60.0, -30.0, 0.0, 30.0, 60.0),
}
"""The paper's OLE gestures (§II-A: 0°, 30°, 60°, ...) per OLE joint [deg]."""

GONIOMETER_GESTURE_ANGLES_DEG: dict[str, tuple[float, ...]] = {
    "forearm_pronation": (-80.0, -40.0, 0.0, 40.0, 80.0),
    "wrist_deviation": (-15.0, 0.0, 15.0, 30.0),
}
"""Gestures of the joints no OLE reads, taken with a goniometer reading [deg]: elbow at 90°,
upper arm at the side; the deviation gestures with the thumb up, so that the hand's
deviation axis is horizontal and gravity sees a rotation about it."""

_PLANE, _ELEV, _ROT = "shoulder_plane", "shoulder_elevation", "shoulder_rotation"
_ELBOW, _PRON, _WFLEX = "elbow_flexion", "forearm_pronation", "wrist_flexion"
_GESTURE_BASE: dict[str, tuple[dict[str, float], str]] = {
    _PLANE: ({_ELEV: 90}, "arm raised to horizontal, swung to plane {a}°"),
    _ELBOW: ({}, "upper arm hanging, elbow flexed to {a}°"),
    _WFLEX: ({_ELBOW: 90, _PRON: 80}, "elbow 90°, palm down, wrist flexed to {a}°"),
    _PRON: ({_ELBOW: 90}, "elbow 90°, forearm pronated to {a}°"),
    "wrist_deviation": ({_ELBOW: 90}, "elbow 90°, thumb up, wrist deviated to {a}°"),
}
_STATIC: dict[str, tuple[dict[str, float], str]] = {
    "arm_hanging": ({}, "arm relaxed at the side, thumb forward (zero pose)"),
    "arm_forward": ({_PLANE: 90, _ELEV: 90}, "arm raised forward to horizontal, thumb up"),
    "arm_abducted": ({_ELEV: 90}, "arm raised sideways to horizontal"),
    "arm_overhead": ({_PLANE: 90, _ELEV: 160}, "arm raised forward, near vertical"),
    "arm_forward_rotated": ({_PLANE: 90, _ELEV: 90, _ROT: 60}, "arm forward, rolled inward 60°"),
    "arm_backward": ({_PLANE: 90, _ELEV: -25}, "arm swung back 25° (extension), elbow straight"),
    "arm_abducted_elbow_up": (
        {_ELEV: 90, _ROT: -80, _ELBOW: 90},
        "arm sideways, elbow 90°, hand up",
    ),
    "elbow_90": ({_ELBOW: 90}, "upper arm at the side, elbow 90°, thumb up"),
    "palm_down": ({_ELBOW: 90, _PRON: 80}, "elbow 90°, forearm pronated, palm down"),
    "palm_up": ({_ELBOW: 90, _PRON: -80}, "elbow 90°, forearm supinated, palm up"),
    "wrist_flexed": ({_ELBOW: 90, _PRON: -80, _WFLEX: 60}, "elbow 90°, palm up, wrist flexed 60°"),
}


def _gesture_name(joint: str, angle: float) -> str:
    return f"{joint}_{angle:g}"


def _library() -> dict[str, Pose]:
    out: dict[str, Pose] = {}
    for name, (angles, text) in _STATIC.items():
        out[name] = Pose(name, angles, text)
    gestures = [(j, a, True) for j, a in GESTURE_ANGLES_DEG.items()]
    gestures += [(j, a, False) for j, a in GONIOMETER_GESTURE_ANGLES_DEG.items()]
    for joint, gesture_angles, ole in gestures:
        base, text = _GESTURE_BASE[joint]
        for a in gesture_angles:
            name = _gesture_name(joint, a)
            desc = text.format(a=f"{a:g}")
            pose: dict[str, float] = {**base, joint: a}
            out[name] = Pose(name, pose, desc, joint if ole else None, read_joint=joint)
    out[TABLE_POSE] = Pose(
        TABLE_POSE,
        {},
        "before strapping on: the three modules lie still on a table, each in a new "
        "orientation every hold (any orientation; over the holds each axis points up and down)",
        on_body=False,
    )
    return out


TABLE_POSE = "table"
"""The off-body pose: the multi-position static test of the accelerometers (bias and gain
from |f| = 1 g alone, so the orientations need not be known)."""


POSES: dict[str, Pose] = _library()
"""The pose library: static postures for the accelerometers and the OLE gestures."""


def _sweep(joint: str, order: Sequence[float]) -> list[str]:
    return [_gesture_name(joint, a) for a in order]


TABLE_HOLDS = 12
"""Table holds per session plan: the six faces and six edges of each module."""
TABLE_MOVE_S = 4.0
"""Time to turn the three modules to their next table orientation [s]."""

_STATIC_BLOCK = (
    "palm_up",
    "wrist_flexed",
    "arm_forward_rotated",
    "arm_overhead",
    "arm_abducted_elbow_up",
    "arm_backward",
    "arm_hanging",
)
_DEVIATION_SWEEP = _sweep("wrist_deviation", (0, 15, 30, 15, 0, -15, 0))
_PRONATION_SWEEP = _sweep("forearm_pronation", (0, 40, 80, 40, 0, -40, -80, -40, 0))
DEFAULT_SESSION: tuple[str, ...] = (
    *(TABLE_POSE,) * TABLE_HOLDS,
    *_sweep("elbow_flexion", (0, 30, 60, 90, 120, 150, 120, 90, 60, 30, 0)),
    *_sweep("wrist_flexion", (0, 30, 60, 30, 0, -30, -60, -30, 0)),
    *_STATIC_BLOCK,
    *_sweep("shoulder_plane", (0, 30, 60, 90, 120, 90, 60, 30, 0, -30, 0)),
    *_STATIC_BLOCK,
    *_DEVIATION_SWEEP,
    *_PRONATION_SWEEP,
    *_STATIC_BLOCK,
)
"""The quick session (80 holds, about 5 min with 2 s holds and 1.5 s moves, plus strapping
the modules on): the table test, each OLE gesture twice, the deviation and pronation
gestures once, the static block 3 times. Enough for tracking (a fitted calibration costs
under 0.2° RMSE on the bench) and for bias, gain and the OLE curves; mountings to about 1°
on average but not for every subject (use :data:`THOROUGH_SESSION` for that)."""

_THOROUGH_STATIC = tuple(_STATIC)
THOROUGH_SESSION: tuple[str, ...] = (
    *(TABLE_POSE,) * TABLE_HOLDS,
    *_sweep("elbow_flexion", (0, 30, 60, 90, 120, 150, 120, 90, 60, 30, 0)) * 3,
    *_sweep("wrist_flexion", (0, 30, 60, 30, 0, -30, -60, -30, 0)) * 3,
    *_sweep("shoulder_plane", (0, 30, 60, 90, 120, 90, 60, 30, 0, -30, 0)) * 2,
    *_DEVIATION_SWEEP * 3,
    *_PRONATION_SWEEP * 2,
    *_THOROUGH_STATIC * 6,
)
"""The session for a study (199 holds, about 9 min with 1.5 s holds and 1 s moves, plus
strapping the modules on): the table test, the elbow, wrist and deviation sweeps three
times, the shoulder and pronation sweeps twice, every static pose of the library six times.
The hand's mounting needs the readings: about its flexion and deviation axes it is, to first
order, an offset of that joint, which only goniometer readings pin; about the other axes a
module's rotation is separated from each hold's pose error by averaging over holds
(docs/calibration.md)."""

SESSIONS: dict[str, tuple[tuple[str, ...], float, float]] = {
    "default": (DEFAULT_SESSION, 2.0, 1.5),
    "thorough": (THOROUGH_SESSION, 1.5, 1.0),
}
"""Named session plans: (poses, hold duration [s], move duration [s])."""
