"""Vicon CSV marker exports: the reader and the marker data it returns (re-exported by
:mod:`olearm.mocap`). Positions in metres, times in seconds, gaps NaN."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from olearm.errors import FormatError, UnknownNameError

__all__ = ["MarkerData", "read_vicon_csv"]

FloatArray = NDArray[np.float64]

_UNITS_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
_AXES = ("X", "Y", "Z")


@dataclass(frozen=True)
class MarkerData:
    """Marker trajectories of one trial.

    Attributes:
        rate_hz: sampling rate (Hz).
        frames: ``(n,)`` frame numbers as written in the file.
        names: marker names without the ``subject:`` prefix, in file order.
        positions: marker name -> ``(n, 3)`` positions (m), NaN in gaps.
        subject: the subject prefix of the marker names ('' if none).
        source: where the data came from (file path).
    """

    rate_hz: float
    frames: NDArray[np.int64]
    names: tuple[str, ...]
    positions: Mapping[str, FloatArray]
    subject: str = ""
    source: str = ""

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.frames.shape[0])

    def marker(self, name: str) -> FloatArray:
        """Positions ``(n, 3)`` (m) of one marker, NaN in gaps."""
        if name not in self.positions:
            raise UnknownNameError("marker", name, self.names)
        return self.positions[name]

    def stack(self, names: Sequence[str]) -> FloatArray:
        """Positions ``(n, k, 3)`` (m) of several markers, in the order given."""
        return np.stack([self.marker(n) for n in names], axis=1)


def _fail(msg: str, src: str, line: int, field: str | None = None) -> FormatError:
    return FormatError(msg, source=src, line=line, field=field)


def _header(lines: list[str], src: str) -> tuple[float, list[str], str, list[float]]:
    if len(lines) < 5:
        raise _fail("file ends inside the 5-line header", src, len(lines) + 1)
    first = lines[0].split(",")[0].strip()
    if first != "Trajectories":
        raise _fail(f"expected 'Trajectories', got {first!r}", src, 1, "section")
    rate_cells = lines[1].split(",")
    try:
        rate = float(rate_cells[0])
    except ValueError:
        raise _fail(f"rate {rate_cells[0]!r} is not a number", src, 2, "rate") from None
    if not (math.isfinite(rate) and rate > 0) or any(c.strip() for c in rate_cells[1:]):
        raise _fail(f"bad rate line {lines[1]!r}", src, 2, "rate")
    cells = lines[2].split(",")
    if cells[-1] == "" and len(cells) % 3 == 0:
        cells = cells[:-1]
    if len(cells) < 5 or (len(cells) - 2) % 3 or any(cells[:2]):
        raise _fail("marker name line must be ',,' then one name per 3 columns", src, 3)
    full = cells[2::3]
    for k, name in enumerate(full):
        if not name.strip() or cells[3 + 3 * k] or cells[4 + 3 * k]:
            raise _fail(f"bad marker name cells near column {3 + 3 * k}", src, 3, name or None)
    subject = full[0].split(":")[0] if ":" in full[0] else ""
    names = [n.split(":", 1)[-1].strip() for n in full]
    if len(set(names)) != len(names):
        raise _fail("duplicate marker names", src, 3)
    width = 2 + 3 * len(names)
    head = lines[3].split(",")[:width]
    want = ["Frame", "Sub Frame", *(_AXES * len(names))]
    for j, (got, exp) in enumerate(zip(head + [""] * (width - len(head)), want, strict=True)):
        if got.strip() != exp:
            fld = exp if j < 2 else f"{names[(j - 2) // 3]}.{exp}"
            raise _fail(f"expected column {exp!r}, got {got!r}", src, 4, fld)
    units = lines[4].split(",")[:width]
    scale: list[float] = []
    for j in range(2, width):
        u = units[j].strip() if j < len(units) else ""
        if u not in _UNITS_M:
            fld = f"{names[(j - 2) // 3]}.{_AXES[(j - 2) % 3]}"
            raise _fail(f"unknown unit {u!r} (known: mm, cm, m)", src, 5, fld)
        scale.append(_UNITS_M[u])
    return rate, names, subject, scale


def read_vicon_csv(path: str | Path) -> MarkerData:
    """Read the Trajectories section of a Vicon Nexus CSV export.

    Layout: line 1 ``Trajectories``, line 2 the rate (Hz), line 3 marker names (one per three
    columns, optionally ``subject:NAME``), line 4 ``Frame,Sub Frame,X,Y,Z,...``, line 5 units,
    then one row per frame until a blank line or the end. Empty cells are gaps.

    Args:
        path: CSV file.

    Returns:
        The trajectories in metres, NaN for gaps.

    Raises:
        FormatError: malformed header or row (the message names the line and field), a
            partially empty X/Y/Z triplet, a non-finite value, frames not increasing, or no
            data rows.
    """
    src = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(f"cannot read: {exc}", source=src) from exc
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    rate, names, subject, scale = _header(lines, src)
    width = 2 + 3 * len(names)
    frames: list[int] = []
    rows: list[list[float]] = []
    for i in range(5, len(lines)):
        line = lines[i]
        if not line.strip():
            break
        cells = line.split(",")
        if len(cells) == width + 1 and cells[-1] == "":
            cells.pop()
        if len(cells) != width:
            raise _fail(f"{len(cells)} columns, expected {width}", src, i + 1)
        for j, fld in enumerate(("Frame", "Sub Frame")):
            if not cells[j].strip().isdigit():
                raise _fail(f"{cells[j]!r} is not a frame number", src, i + 1, fld)
        frame = int(cells[0])
        if frames and frame <= frames[-1]:
            raise _fail(f"frame {frame} does not follow {frames[-1]}", src, i + 1, "Frame")
        row = [math.nan] * (width - 2)
        for k, name in enumerate(names):
            trip = cells[2 + 3 * k : 5 + 3 * k]
            empty = [not c.strip() for c in trip]
            if all(empty):
                continue
            for a in range(3):
                fld = f"{name}.{_AXES[a]}"
                if empty[a]:
                    raise _fail("partial X/Y/Z triplet", src, i + 1, fld)
                try:
                    v = float(trip[a])
                except ValueError:
                    raise _fail(f"{trip[a]!r} is not a number", src, i + 1, fld) from None
                if not math.isfinite(v):
                    raise _fail(f"non-finite value {trip[a]!r}", src, i + 1, fld)
                row[3 * k + a] = v * scale[3 * k + a]
        frames.append(frame)
        rows.append(row)
    if not rows:
        raise _fail("no data rows", src, 6)
    arr = np.asarray(rows, dtype=np.float64).reshape(len(rows), len(names), 3)
    positions = {n: arr[:, k, :].copy() for k, n in enumerate(names)}
    return MarkerData(rate, np.asarray(frames, np.int64), tuple(names), positions, subject, src)
