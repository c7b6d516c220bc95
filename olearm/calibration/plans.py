"""The pose library and the session plans of a calibration session.

Every pose is a full joint vector of the model (degrees, :data:`~olearm.arm.spec.JOINT_NAMES`
order) with a description of how the subject takes it; the plans are pose sequences with hold
and move durations. :mod:`olearm.calibration.session` re-exports all of it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from olearm.arm.spec import JOINT_NAMES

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
        q_deg: nominal joint vector [deg], JOINT_NAMES order.
        description: how the subject takes the pose.
        ole_joint: the OLE joint this pose is a gesture of (None for static postures).
        on_body: False for the table holds, in which the modules lie off the body in
            orientations nobody measures (q_deg is then meaningless).
        read_joint: the joint the examiner reads with a goniometer in this pose: the OLE
            joint of an OLE gesture, the gesture's joint of a goniometer gesture
            (:data:`GONIOMETER_GESTURE_ANGLES_DEG`), None otherwise.
    """

    name: str
    q_deg: tuple[float, ...]
    description: str
    ole_joint: str | None = None
    on_body: bool = True
    read_joint: str | None = None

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

_GESTURE_BASE = {
    "shoulder_plane": ((0, 90, 0, 0, 0, 0, 0), "arm raised to horizontal, swung to plane {a}°"),
    "elbow_flexion": ((0, 0, 0, 0, 0, 0, 0), "upper arm hanging, elbow flexed to {a}°"),
    "wrist_flexion": ((0, 0, 0, 90, 80, 0, 0), "elbow 90°, palm down, wrist flexed to {a}°"),
    "forearm_pronation": ((0, 0, 0, 90, 0, 0, 0), "elbow 90°, forearm pronated to {a}°"),
    "wrist_deviation": ((0, 0, 0, 90, 0, 0, 0), "elbow 90°, thumb up, wrist deviated to {a}°"),
}
_STATIC = {
    "arm_hanging": ((0, 0, 0, 0, 0, 0, 0), "arm relaxed at the side, thumb forward (zero pose)"),
    "arm_forward": ((90, 90, 0, 0, 0, 0, 0), "arm raised forward to horizontal, thumb up"),
    "arm_abducted": ((0, 90, 0, 0, 0, 0, 0), "arm raised sideways to horizontal"),
    "arm_overhead": ((90, 160, 0, 0, 0, 0, 0), "arm raised forward, near vertical"),
    "arm_forward_rotated": ((90, 90, 60, 0, 0, 0, 0), "arm forward, rolled inward 60°"),
    "arm_backward": ((90, -25, 0, 0, 0, 0, 0), "arm swung back 25° (extension), elbow straight"),
    "arm_abducted_elbow_up": ((0, 90, -80, 90, 0, 0, 0), "arm sideways, elbow 90°, hand up"),
    "elbow_90": ((0, 0, 0, 90, 0, 0, 0), "upper arm at the side, elbow 90°, thumb up"),
    "palm_down": ((0, 0, 0, 90, 80, 0, 0), "elbow 90°, forearm pronated, palm down"),
    "palm_up": ((0, 0, 0, 90, -80, 0, 0), "elbow 90°, forearm supinated, palm up"),
    "wrist_flexed": ((0, 0, 0, 90, -80, 60, 0), "elbow 90°, palm up, wrist flexed 60°"),
}


def _gesture_name(joint: str, angle: float) -> str:
    return f"{joint}_{angle:g}"


def _library() -> dict[str, Pose]:
    out: dict[str, Pose] = {}
    for name, (q, text) in _STATIC.items():
        out[name] = Pose(name, tuple(float(v) for v in q), text)
    gestures = [(j, a, True) for j, a in GESTURE_ANGLES_DEG.items()]
    gestures += [(j, a, False) for j, a in GONIOMETER_GESTURE_ANGLES_DEG.items()]
    for joint, angles, ole in gestures:
        base, text = _GESTURE_BASE[joint]
        for a in angles:
            vec = [float(v) for v in base]
            vec[JOINT_NAMES.index(joint)] = a
            name = _gesture_name(joint, a)
            desc = text.format(a=f"{a:g}")
            out[name] = Pose(name, tuple(vec), desc, joint if ole else None, read_joint=joint)
    out[TABLE_POSE] = Pose(
        TABLE_POSE,
        (0.0,) * len(JOINT_NAMES),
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
