"""Recordings: the paper's reply messages with a timestamp, read from and written to CSV.

File format (one reply per row, header exactly as below)::

    t,type,location,node,encoder,x,y,z
    0.000000,D,shoulder,1,-1234,1021,-3,12

``t`` host time [s]; ``type`` D (data); ``location`` shoulder|elbow|wrist with ``node``
1|2|3 respectively; ``encoder`` OLE counts; ``x,y,z`` accelerometer counts. A sidecar
``<stem>.json`` carries the rate, subject, side and device constants. The data model
(:class:`Recording`, :class:`NodeStream`, :class:`RecordingMeta`, ...) lives in
:mod:`olearm.recording.model` and is re-exported here.
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from olearm._files import atomic_write_text
from olearm.errors import FormatError, OlearmError
from olearm.recording.model import (
    LOCATIONS,
    NODES,
    NodeStream,
    Recording,
    RecordingMeta,
)
from olearm.sensors.accel import AccelSpec

__all__ = [
    "HEADER",
    "read_recording",
    "write_recording",
]

HEADER = ("t", "type", "location", "node", "encoder", "x", "y", "z")


def _parse_rows(lines: Iterable[str], source: str, spec: AccelSpec) -> dict[int, list]:
    reader = csv.reader(lines)
    try:
        header = next(reader)
    except StopIteration:
        raise FormatError("file is empty (no header)", source=source, line=1) from None
    if tuple(h.strip() for h in header) != HEADER:
        raise FormatError(
            f"header must be {','.join(HEADER)}, got {','.join(header)}", source=source, line=1
        )
    per_node: dict[int, list] = {n: [] for n in NODES}
    last_t: dict[int, float] = {}
    for row in reader:
        lineno = reader.line_num
        if not row:
            raise FormatError("empty line", source=source, line=lineno)
        if len(row) != len(HEADER):
            raise FormatError(
                f"expected {len(HEADER)} fields, got {len(row)}", source=source, line=lineno
            )
        rec = dict(zip(HEADER, (c.strip() for c in row), strict=True))
        try:
            t = float(rec["t"])
        except ValueError:
            raise FormatError(
                f"not a number: {rec['t']!r}", source=source, line=lineno, field="t"
            ) from None
        if not math.isfinite(t):
            raise FormatError(f"not finite: {rec['t']!r}", source=source, line=lineno, field="t")
        if rec["type"] != "D":
            raise FormatError(
                f"unknown message type {rec['type']!r} (expected D)",
                source=source,
                line=lineno,
                field="type",
            )
        if rec["location"] not in LOCATIONS:
            raise FormatError(
                f"unknown location {rec['location']!r} (expected {'|'.join(LOCATIONS)})",
                source=source,
                line=lineno,
                field="location",
            )
        ints = {}
        for name in ("node", "encoder", "x", "y", "z"):
            try:
                ints[name] = int(rec[name])
            except ValueError:
                raise FormatError(
                    f"not an integer: {rec[name]!r}", source=source, line=lineno, field=name
                ) from None
        node = ints["node"]
        if node not in NODES:
            raise FormatError(
                f"unknown node {node} (expected 1|2|3)", source=source, line=lineno, field="node"
            )
        if LOCATIONS[rec["location"]] != node:
            raise FormatError(
                f"location {rec['location']} belongs to node "
                f"{LOCATIONS[rec['location']]}, not {node}",
                source=source,
                line=lineno,
                field="node",
            )
        for name in ("x", "y", "z"):
            if not spec.min_count <= ints[name] <= spec.max_count:
                raise FormatError(
                    f"accelerometer count {ints[name]} outside "
                    f"[{spec.min_count}, {spec.max_count}]",
                    source=source,
                    line=lineno,
                    field=name,
                )
        if node in last_t and t <= last_t[node]:
            raise FormatError(
                f"time {t} does not increase for node {node} (previous {last_t[node]})",
                source=source,
                line=lineno,
                field="t",
            )
        last_t[node] = t
        per_node[node].append((t, ints["encoder"], ints["x"], ints["y"], ints["z"]))
    return per_node


def read_recording(
    path: str | Path, *, meta: RecordingMeta | None = None, allow_truncated: bool = False
) -> Recording:
    """Read a recording CSV (and its ``.json`` sidecar if present).

    Args:
        path: CSV file.
        meta: metadata to use instead of the sidecar.
        allow_truncated: drop a final line without its newline (what a crash mid-write
            leaves, even when what is left still parses) with a warning; by default such
            a line is an error.

    Returns:
        The recording.

    Raises:
        FormatError: naming the line and field of the first bad row.
    """
    p = Path(path)
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            text = fh.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise OlearmError(f"cannot read recording {p}: {exc}") from exc
    lines = text.splitlines(keepends=True)
    if len(lines) > 1 and not lines[-1].endswith(("\n", "\r")):
        if not allow_truncated:
            raise FormatError(
                "final line has no newline: a truncated write? (allow_truncated=True, or "
                "--allow-truncated, drops it)",
                source=str(p),
                line=len(lines),
            )
        warnings.warn(f"{p}: dropped truncated final line {len(lines)}", stacklevel=2)
        lines = lines[:-1]
    side = p.with_suffix(".json")
    if meta is None and side.exists():
        meta = RecordingMeta.from_json(side.read_text(), str(side))
    spec = meta.device.accel if meta is not None else AccelSpec()
    per_node = _parse_rows(lines, str(p), spec)
    if meta is None:
        meta = _infer_meta(per_node)
        warnings.warn(
            f"{p}: no sidecar {side.name}; rate inferred as {meta.rate_hz:g} Hz, "
            "default device constants",
            stacklevel=2,
        )
    streams = {}
    for node, rows in per_node.items():
        arr = np.array(rows, dtype=float).reshape(-1, 5)
        streams[node] = NodeStream(
            node, arr[:, 0], arr[:, 1].astype(np.int64), arr[:, 2:5].astype(np.int64)
        )
    return Recording(streams, meta)


def _infer_meta(per_node: dict[int, list]) -> RecordingMeta:
    dts = [np.diff([r[0] for r in rows]) for rows in per_node.values() if len(rows) > 2]
    if not dts:
        return RecordingMeta()
    med = float(np.median(np.concatenate(dts)))
    return RecordingMeta(rate_hz=round(1.0 / med, 3) if med > 0 else 100.0)


def write_recording(rec: Recording, path: str | Path) -> None:
    """Write a recording CSV and its sidecar, each atomically.

    Times are written with microsecond precision.
    """
    p = Path(path)
    buf = io.StringIO()
    buf.write(",".join(HEADER) + "\n")
    for r in rec.rows():
        buf.write(f"{r[0]:.6f},{r[1]},{r[2]},{r[3]},{r[4]},{r[5]},{r[6]},{r[7]}\n")
    atomic_write_text(p, buf.getvalue())
    atomic_write_text(p.with_suffix(".json"), rec.meta.to_json())
