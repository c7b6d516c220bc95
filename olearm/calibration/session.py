"""Calibration sessions: the pose-hold annotations and their CSV (the pose library and the
session plans are :mod:`olearm.calibration.plans`, re-exported here).

A calibration session is a :class:`~olearm.recording.Recording` plus a list of
:class:`PoseHold` intervals in which the subject holds a known pose of :data:`POSES`,
read from a poses CSV (header ``t_start,t_end,pose`` or ``t_start,t_end,pose,joint,angle_deg``)::

    # times on the recording's clock [s]; joint/angle_deg: a goniometer reading
    t_start,t_end,pose,joint,angle_deg
    0.0,2.0,elbow_flexion_0,elbow_flexion,1.2
    3.5,5.5,palm_up,,

Every pose is a full joint vector of the model (degrees, :data:`~olearm.arm.spec.JOINT_NAMES`
order); the subject is assumed to reach it within a few degrees, and a goniometer angle in the
CSV overrides the nominal value of that joint. Rows with the same interval and pose are one
hold (several goniometer readings). Blank lines and lines starting with ``#`` are ignored.
"""

from __future__ import annotations

import csv
import difflib
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from olearm._files import atomic_write_text
from olearm.arm.spec import JOINT_NAMES, JOINTS
from olearm.errors import FormatError, OlearmError
from olearm.recording.files import read_recording
from olearm.recording.model import Recording

__all__ = [
    "POSES_HEADER",
    "CalibrationSession",
    "PoseHold",
    "parse_poses",
    "read_poses",
    "read_session",
    "write_poses",
]

from olearm.calibration.plans import (
    POSES,
)

POSES_HEADER = ("t_start", "t_end", "pose", "joint", "angle_deg")
GONIOMETER_MARGIN_DEG = 20.0
"""A goniometer angle may exceed the model's joint limits by at most this much [deg]."""


@dataclass(frozen=True)
class PoseHold:
    """One annotated interval in which the subject holds a pose.

    Attributes:
        t_start: start of the hold on the recording's clock [s].
        t_end: end of the hold [s].
        pose: name of a pose in :data:`POSES`.
        goniometer_deg: joint name -> reference angle measured by goniometer [deg].
    """

    t_start: float
    t_end: float
    pose: str
    goniometer_deg: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.pose not in POSES:
            raise OlearmError(f"unknown pose '{self.pose}'{_suggest(self.pose)}")
        if not (math.isfinite(self.t_start) and math.isfinite(self.t_end)):
            raise OlearmError(f"hold '{self.pose}': times must be finite")
        if self.t_end <= self.t_start:
            raise OlearmError(f"hold '{self.pose}': t_end must be after t_start")
        if self.goniometer_deg and not POSES[self.pose].on_body:
            raise OlearmError(
                f"hold '{self.pose}' at {self.t_start:g} s: the modules are off the body, "
                "a goniometer reading means nothing"
            )
        for j, a in self.goniometer_deg.items():
            if j not in JOINT_NAMES:
                raise OlearmError(f"hold '{self.pose}': unknown joint '{j}'")
            lo, hi = _goniometer_range(j)
            if not (math.isfinite(a) and lo <= a <= hi):
                raise OlearmError(f"hold '{self.pose}': {j} {a}° outside [{lo:g}, {hi:g}]°")
        object.__setattr__(self, "goniometer_deg", dict(self.goniometer_deg))

    @property
    def q_reference(self) -> np.ndarray:
        """Reference joint vector [rad]: the nominal pose with goniometer overrides."""
        q = np.array(POSES[self.pose].q_deg, float)
        for j, a in self.goniometer_deg.items():
            q[JOINT_NAMES.index(j)] = a
        return np.deg2rad(q)


@dataclass(frozen=True)
class CalibrationSession:
    """A recording plus its pose holds.

    Attributes:
        recording: the raw recording of the session.
        holds: the annotated holds, in time order.
        recording_source: where the recording came from (file name), for provenance.
        poses_source: where the annotations came from.
    """

    recording: Recording
    holds: tuple[PoseHold, ...]
    recording_source: str = ""
    poses_source: str = ""


def _goniometer_range(joint: str) -> tuple[float, float]:
    spec = JOINTS[JOINT_NAMES.index(joint)]
    m = GONIOMETER_MARGIN_DEG
    return math.degrees(spec.lower) - m, math.degrees(spec.upper) + m


def _suggest(name: str) -> str:
    close = difflib.get_close_matches(name, list(POSES), n=3)
    return (
        f" (did you mean {', '.join(close)}?)"
        if close
        else " (see olearm.calibration.session.POSES)"
    )


def _float(text: str, source: str, line: int, name: str) -> float:
    try:
        if "_" in text:  # float() takes Python's 1_000; a CSV number does not have it
            raise ValueError
        v = float(text)
    except ValueError:
        raise FormatError(f"not a number: {text!r}", source=source, line=line, field=name) from None
    if not math.isfinite(v):
        raise FormatError(f"not finite: {text!r}", source=source, line=line, field=name)
    return v


def _parse_row(row: list[str], source: str, line: int) -> PoseHold:
    cells = [c.strip() for c in row]
    if len(cells) not in (3, 5):
        raise FormatError(f"expected 3 or 5 fields, got {len(cells)}", source=source, line=line)
    t0 = _float(cells[0], source, line, "t_start")
    t1 = _float(cells[1], source, line, "t_end")
    if t1 <= t0:
        raise FormatError(f"t_end {t1} is not after t_start {t0}", source=source, line=line)
    pose = cells[2]
    if pose not in POSES:
        raise FormatError(
            f"unknown pose {pose!r}{_suggest(pose)}", source=source, line=line, field="pose"
        )
    gonio: dict[str, float] = {}
    if len(cells) == 5 and (cells[3] or cells[4]):
        joint = cells[3]
        if joint not in JOINT_NAMES:
            raise FormatError(
                f"unknown joint {joint!r}; known: {', '.join(JOINT_NAMES)}",
                source=source,
                line=line,
                field="joint",
            )
        angle = _float(cells[4], source, line, "angle_deg")
        lo, hi = _goniometer_range(joint)
        if not lo <= angle <= hi:
            raise FormatError(
                f"{angle:g}° is outside {joint}'s range [{lo:g}, {hi:g}]°",
                source=source,
                line=line,
                field="angle_deg",
            )
        gonio[joint] = angle
        if not POSES[pose].on_body:
            raise FormatError(
                f"a {pose!r} hold has the modules off the body: no goniometer reading",
                source=source,
                line=line,
                field="joint",
            )
    return PoseHold(t0, t1, pose, gonio)


def parse_poses(text: str, source: str = "poses") -> list[PoseHold]:
    """Parse poses CSV text.

    Args:
        text: the file's text.
        source: name used in error messages.

    Returns:
        The holds in time order.

    Raises:
        FormatError: naming the line (and field) of the first problem.
    """
    reader = csv.reader(io.StringIO(text, newline=""))
    holds: list[PoseHold] = []
    header_seen = False
    try:
        for row in reader:
            line = reader.line_num
            if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                continue
            if not header_seen:
                names = tuple(c.strip() for c in row)
                if names not in (POSES_HEADER[:3], POSES_HEADER):
                    raise FormatError(
                        f"header must be {','.join(POSES_HEADER[:3])}[,joint,angle_deg], "
                        f"got {','.join(row)!r}",
                        source=source,
                        line=line,
                    )
                header_seen = True
                continue
            hold = _parse_row(row, source, line)
            prev = holds[-1] if holds else None
            if prev and (prev.t_start, prev.t_end, prev.pose) == (
                hold.t_start,
                hold.t_end,
                hold.pose,
            ):
                both = dict(prev.goniometer_deg)
                for j, a in hold.goniometer_deg.items():
                    if j in both:
                        raise FormatError(
                            f"second reading for {j} in one hold", source=source, line=line
                        )
                    both[j] = a
                holds[-1] = PoseHold(prev.t_start, prev.t_end, prev.pose, both)
            elif prev and hold.t_start < prev.t_end:
                raise FormatError(
                    f"hold starts at {hold.t_start} before the previous one ends ({prev.t_end})",
                    source=source,
                    line=line,
                    field="t_start",
                )
            else:
                holds.append(hold)
    except csv.Error as exc:
        raise FormatError(f"bad CSV: {exc}", source=source, line=reader.line_num) from None
    if not header_seen:
        raise FormatError("no header line", source=source, line=max(reader.line_num, 1))
    return holds


def read_poses(path: str | Path) -> list[PoseHold]:
    """Read a poses CSV file (UTF-8); see :func:`parse_poses`."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise FormatError(f"cannot read: {exc.strerror}", source=str(p)) from exc
    try:
        text = data.decode("utf-8-sig")  # a leading byte-order mark (Excel's "CSV UTF-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise FormatError("not UTF-8 text", source=str(p), line=line) from None
    return parse_poses(text, str(p))


def _fmt(x: float) -> str:
    return repr(float(x))


def write_poses(holds: Sequence[PoseHold], path: str | Path) -> None:
    """Write holds as a poses CSV, atomically (floats by repr, so the round trip is exact)."""
    lines = [
        "# olearm calibration session poses: times [s] on the recording clock",
        ",".join(POSES_HEADER),
    ]
    for h in holds:
        head = f"{_fmt(h.t_start)},{_fmt(h.t_end)},{h.pose}"
        if not h.goniometer_deg:
            lines.append(f"{head},,")
        for j, a in h.goniometer_deg.items():
            lines.append(f"{head},{j},{_fmt(a)}")
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_session(
    recording_path: str | Path, poses_path: str | Path, *, allow_truncated: bool = False
) -> CalibrationSession:
    """Read a session recording CSV (with its sidecar) and its poses CSV."""
    rec = read_recording(recording_path, allow_truncated=allow_truncated)
    holds = read_poses(poses_path)
    return CalibrationSession(rec, tuple(holds), str(recording_path), str(poses_path))
