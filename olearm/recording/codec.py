"""The recording CSV: the paper's reply messages with a timestamp, one per row. The one codec of
the format, shared by the file reader and writer here and the network's crash-safe recorder
(:class:`olearm.network.recorder.RecordingWriter`).

Format (header exactly as below)::

    t,type,location,node,encoder,x,y,z
    0.000000,D,shoulder,1,-1234,1021,-3,12

``t`` host time [s]; ``type`` D (data); ``location`` shoulder|elbow|wrist with ``node``
1|2|3 respectively; ``encoder`` OLE counts; ``x,y,z`` accelerometer counts. A sidecar
``<stem>.json`` carries the rate, subject, side and device constants
(:class:`~olearm.recording.model.RecordingMeta`).
"""

from __future__ import annotations

import csv
import math
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from olearm.errors import FormatError
from olearm.recording.model import LOCATIONS, NODES, NodeStream, Recording, RecordingMeta
from olearm.sensors.accel import AccelSpec

__all__ = [
    "HEADER",
    "HEADER_LINE",
    "ReplyRow",
    "format_recording",
    "format_row",
    "iter_rows",
    "parse_recording",
    "parse_row",
]

HEADER = ("t", "type", "location", "node", "encoder", "x", "y", "z")
"""The columns, in order."""
HEADER_LINE = ",".join(HEADER) + "\n"
"""The header line, with its newline."""


@dataclass(frozen=True)
class ReplyRow:
    """One recorded reply.

    Attributes:
        t: host time [s].
        type: message type ("D").
        location: node location (shoulder, elbow, wrist).
        node: node id (1, 2, 3).
        encoder: OLE counts.
        x, y, z: accelerometer counts.
    """

    t: float
    type: str
    location: str
    node: int
    encoder: int
    x: int
    y: int
    z: int


def format_row(
    t: float, location: str, node: int, encoder: int, x: int, y: int, z: int, type: str = "D"
) -> str:
    """One CSV line, with its newline; the time with microsecond precision."""
    return f"{t:.6f},{type},{location},{node},{encoder},{x},{y},{z}\n"


def parse_row(fields: list[str], spec: AccelSpec, source: str, line: int) -> ReplyRow:
    """Check and convert one row's fields.

    Raises:
        FormatError: naming the line and the field.
    """
    if len(fields) != len(HEADER):
        raise FormatError(
            f"expected {len(HEADER)} fields, got {len(fields)}", source=source, line=line
        )
    cells = dict(zip(HEADER, (c.strip() for c in fields), strict=True))
    try:
        t = float(cells["t"])
    except ValueError:
        raise FormatError(
            f"not a number: {cells['t']!r}", source=source, line=line, field="t"
        ) from None
    if not math.isfinite(t):
        raise FormatError(f"not finite: {cells['t']!r}", source=source, line=line, field="t")
    if cells["type"] != "D":
        raise FormatError(
            f"unknown message type {cells['type']!r} (expected D)",
            source=source,
            line=line,
            field="type",
        )
    location = cells["location"]
    if location not in LOCATIONS:
        raise FormatError(
            f"unknown location {location!r} (expected {'|'.join(LOCATIONS)})",
            source=source,
            line=line,
            field="location",
        )
    ints = {}
    for name in ("node", "encoder", "x", "y", "z"):
        try:
            ints[name] = int(cells[name])
        except ValueError:
            raise FormatError(
                f"not an integer: {cells[name]!r}", source=source, line=line, field=name
            ) from None
    node = ints["node"]
    if node not in NODES:
        raise FormatError(
            f"unknown node {node} (expected 1|2|3)", source=source, line=line, field="node"
        )
    if LOCATIONS[location] != node:
        raise FormatError(
            f"location {location} belongs to node {LOCATIONS[location]}, not {node}",
            source=source,
            line=line,
            field="node",
        )
    for name in ("x", "y", "z"):
        if not spec.min_count <= ints[name] <= spec.max_count:
            raise FormatError(
                f"accelerometer count {ints[name]} outside [{spec.min_count}, {spec.max_count}]",
                source=source,
                line=line,
                field=name,
            )
    return ReplyRow(t, "D", location, node, ints["encoder"], ints["x"], ints["y"], ints["z"])


def iter_rows(lines: Iterable[str], spec: AccelSpec, source: str) -> Iterator[tuple[int, ReplyRow]]:
    """(line number, row) of every reply in a recording's lines, header checked first.

    Raises:
        FormatError: a wrong header, an empty or malformed line, or a node's time that does
            not increase, naming the line and field.
    """
    reader = csv.reader(lines)
    try:
        header = next(reader)
    except StopIteration:
        raise FormatError("file is empty (no header)", source=source, line=1) from None
    if tuple(h.strip() for h in header) != HEADER:
        raise FormatError(
            f"header must be {','.join(HEADER)}, got {','.join(header)}", source=source, line=1
        )
    last_t: dict[int, float] = {}
    for fields in reader:
        line = reader.line_num
        if not fields:
            raise FormatError("empty line", source=source, line=line)
        row = parse_row(fields, spec, source, line)
        if row.node in last_t and row.t <= last_t[row.node]:
            raise FormatError(
                f"time {row.t} does not increase for node {row.node} (previous {last_t[row.node]})",
                source=source,
                line=line,
                field="t",
            )
        last_t[row.node] = row.t
        yield line, row


def parse_recording(
    text: str, source: str, meta: RecordingMeta | None, *, allow_truncated: bool = False
) -> Recording:
    """A recording from its CSV text.

    Args:
        text: the file's text.
        source: where it came from (for messages).
        meta: its metadata; without it the rate is inferred from the times and the device
            constants are the defaults, with a warning.
        allow_truncated: drop a final line without its newline (what a crash mid-write
            leaves, even when what is left still parses) with a warning; by default such a
            line is an error.

    Raises:
        FormatError: naming the line and field of the first bad row.
    """
    lines = text.splitlines(keepends=True)
    if len(lines) > 1 and not lines[-1].endswith(("\n", "\r")):
        if not allow_truncated:
            raise FormatError(
                "final line has no newline: a truncated write? (allow_truncated=True, or "
                "--allow-truncated, drops it)",
                source=source,
                line=len(lines),
            )
        warnings.warn(f"{source}: dropped truncated final line {len(lines)}", stacklevel=3)
        lines = lines[:-1]
    spec = meta.device.accel if meta is not None else AccelSpec()
    per_node: dict[int, list[tuple[float, int, int, int, int]]] = {n: [] for n in NODES}
    for _, r in iter_rows(lines, spec, source):
        per_node[r.node].append((r.t, r.encoder, r.x, r.y, r.z))
    if meta is None:
        meta = _infer_meta(per_node)
        warnings.warn(
            f"{source}: no sidecar; rate inferred as {meta.rate_hz:g} Hz, default device constants",
            stacklevel=3,
        )
    streams = {}
    for node, rows in per_node.items():
        arr = np.array(rows, dtype=float).reshape(-1, 5)
        streams[node] = NodeStream(
            node, arr[:, 0], arr[:, 1].astype(np.int64), arr[:, 2:5].astype(np.int64)
        )
    return Recording(streams, meta)


def _infer_meta(per_node: dict[int, list[tuple[float, int, int, int, int]]]) -> RecordingMeta:
    dts = [np.diff([r[0] for r in rows]) for rows in per_node.values() if len(rows) > 2]
    if not dts:
        return RecordingMeta()
    med = float(np.median(np.concatenate(dts)))
    return RecordingMeta(rate_hz=round(1.0 / med, 3) if med > 0 else 100.0)


def format_recording(rec: Recording) -> str:
    """A recording as CSV text, its replies in time order (ties by node)."""
    return HEADER_LINE + "".join(format_row(r[0], *r[2:], type=r[1]) for r in rec.rows())
