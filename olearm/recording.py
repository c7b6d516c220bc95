"""Recordings: the paper's reply messages with a timestamp, read from and written to CSV.

File format (one reply per row, header exactly as below)::

    t,type,location,node,encoder,x,y,z
    0.000000,D,shoulder,1,-1234,1021,-3,12

``t`` host time [s]; ``type`` D (data); ``location`` shoulder|elbow|wrist with ``node``
1|2|3 respectively; ``encoder`` OLE counts; ``x,y,z`` accelerometer counts. A sidecar
``<stem>.json`` carries the rate, subject, side and device constants.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
import warnings
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from olearm.errors import FormatError, OlearmError, ShapeError, UnknownNameError
from olearm.sensors.accel import AccelSpec
from olearm.sensors.ole import DEFAULT_OLE_MM_PER_COUNT

__all__ = [
    "HEADER",
    "LOCATIONS",
    "NODES",
    "AlignedSamples",
    "DeviceConstants",
    "NodeStream",
    "Recording",
    "RecordingMeta",
    "atomic_write_text",
    "read_recording",
    "write_recording",
]

HEADER = ("t", "type", "location", "node", "encoder", "x", "y", "z")
NODES: dict[int, str] = {1: "shoulder", 2: "elbow", 3: "wrist"}
LOCATIONS: dict[str, int] = {v: k for k, v in NODES.items()}
_FORMAT = "olearm-recording"
_VERSION = 1


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write text to path atomically (temporary file in the same folder, then rename)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@dataclass(frozen=True)
class DeviceConstants:
    """Constants of the hardware, carried in the recording's sidecar.

    Attributes:
        ole_mm_per_count: encoder resolution [mm/count].
        accel_counts_per_g: accelerometer sensitivity [counts/g].
        accel_bits: accelerometer ADC bits.
    """

    ole_mm_per_count: float = DEFAULT_OLE_MM_PER_COUNT
    accel_counts_per_g: float = 1024.0
    accel_bits: int = 12

    @property
    def accel(self) -> AccelSpec:
        """The accelerometer spec."""
        return AccelSpec(self.accel_counts_per_g, self.accel_bits)


@dataclass(frozen=True)
class RecordingMeta:
    """Sidecar metadata.

    Attributes:
        rate_hz: nominal polling rate per node [Hz].
        subject: subject identifier.
        side: "right" or "left".
        device: device constants.
        notes: free-form provenance.
    """

    rate_hz: float = 100.0
    subject: str = ""
    side: str = "right"
    device: DeviceConstants = field(default_factory=DeviceConstants)
    notes: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (isinstance(self.rate_hz, (int, float)) and math.isfinite(self.rate_hz)):
            raise OlearmError(f"rate_hz must be a finite number, got {self.rate_hz!r}")
        if self.rate_hz <= 0:
            raise OlearmError(f"rate_hz must be > 0, got {self.rate_hz}")
        if self.side not in ("right", "left"):
            raise UnknownNameError("side", self.side, ["right", "left"])

    def to_json(self) -> str:
        """Sidecar JSON text."""
        d = {"format": _FORMAT, "version": _VERSION, **asdict(self)}
        return json.dumps(d, indent=2) + "\n"

    @classmethod
    def from_json(cls, text: str, source: str = "sidecar") -> RecordingMeta:
        """Parse sidecar JSON; refuses other formats and versions."""
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise FormatError(
                f"not valid JSON ({exc.msg})", source=source, line=exc.lineno
            ) from exc
        if not isinstance(d, dict) or d.get("format") != _FORMAT:
            raise FormatError(f"not an {_FORMAT} sidecar", source=source, field="format")
        if d.get("version") != _VERSION:
            raise FormatError(
                f"unsupported version {d.get('version')!r} (this olearm reads {_VERSION})",
                source=source,
                field="version",
            )
        try:
            dev = DeviceConstants(**d.get("device", {}))
            return cls(
                rate_hz=float(d["rate_hz"]),
                subject=str(d.get("subject", "")),
                side=str(d.get("side", "right")),
                device=dev,
                notes=dict(d.get("notes", {})),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise FormatError(f"bad sidecar content: {exc}", source=source) from exc


@dataclass(frozen=True)
class NodeStream:
    """All replies of one node, in time order.

    Attributes:
        node: node id (1, 2, 3).
        t: host timestamps [s], shape (n,).
        encoder: OLE counts, shape (n,), int64.
        accel: accelerometer counts, shape (n, 3), int64.
    """

    node: int
    t: np.ndarray
    encoder: np.ndarray
    accel: np.ndarray

    @property
    def location(self) -> str:
        """Body location of the node."""
        return NODES[self.node]

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass(frozen=True)
class AlignedSamples:
    """Replies binned onto the polling grid: one step per polling cycle.

    Attributes:
        t: step times [s], shape (m,).
        present: whether node k answered in step i, shape (m, 3) (columns nodes 1, 2, 3).
        encoder: OLE counts, NaN where absent, shape (m, 3).
        accel: accelerometer counts, NaN where absent, shape (m, 3, 3).
        duplicates: replies that fell into an already filled bin (the later one is kept).
    """

    t: np.ndarray
    present: np.ndarray
    encoder: np.ndarray
    accel: np.ndarray
    duplicates: int = 0


class Recording:
    """A tracker recording: three node streams plus metadata.

    Args:
        streams: node id -> stream; missing nodes get empty streams.
        meta: sidecar metadata.
    """

    def __init__(self, streams: dict[int, NodeStream], meta: RecordingMeta | None = None) -> None:
        self.meta = meta or RecordingMeta()
        self.streams: dict[int, NodeStream] = {}
        for node in NODES:
            s = streams.get(node)
            if s is None:
                s = NodeStream(node, np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3), np.int64))
            if s.t.ndim != 1 or s.encoder.shape != s.t.shape or s.accel.shape != (s.t.size, 3):
                raise ShapeError(
                    f"node {node} stream", "t (n,), encoder (n,), accel (n, 3)", s.accel.shape
                )
            if s.t.size and (not np.all(np.isfinite(s.t)) or np.any(np.diff(s.t) <= 0)):
                raise OlearmError(f"node {node}: timestamps must be finite and strictly increasing")
            self.streams[node] = s
        unknown = set(streams) - set(NODES)
        if unknown:
            raise UnknownNameError("node", str(sorted(unknown)[0]), [str(n) for n in NODES])

    @classmethod
    def from_arrays(
        cls,
        t: np.ndarray,
        encoder: np.ndarray,
        accel: np.ndarray,
        present: np.ndarray | None = None,
        meta: RecordingMeta | None = None,
    ) -> Recording:
        """Build from step-aligned arrays (what the simulator produces).

        Args:
            t: reply times [s], (m,) shared by the nodes or (m, 3) per node.
            encoder: counts, (m, 3).
            accel: counts, (m, 3, 3).
            present: mask (m, 3) of replies that exist; all if None.
            meta: metadata.
        """
        t = np.asarray(t, float)
        m = t.shape[0] if t.ndim else 0
        if t.ndim == 1:
            t = np.repeat(t[:, None], 3, axis=1)
        if t.shape != (m, 3):
            raise ShapeError("t", f"({m},) or ({m}, 3)", t.shape)
        enc = np.asarray(encoder)
        acc = np.asarray(accel)
        if enc.shape != (m, 3):
            raise ShapeError("encoder", f"({m}, 3)", enc.shape)
        if acc.shape != (m, 3, 3):
            raise ShapeError("accel", f"({m}, 3, 3)", acc.shape)
        pres = np.ones((m, 3), bool) if present is None else np.asarray(present, bool)
        if pres.shape != (m, 3):
            raise ShapeError("present", f"({m}, 3)", pres.shape)
        streams = {}
        for k, node in enumerate(NODES):
            sel = pres[:, k]
            streams[node] = NodeStream(
                node,
                t[sel, k],
                np.rint(enc[sel, k]).astype(np.int64),
                np.rint(acc[sel, k, :]).astype(np.int64),
            )
        return cls(streams, meta)

    def __len__(self) -> int:
        return sum(len(s) for s in self.streams.values())

    @property
    def duration_s(self) -> float:
        """Time from the first to the last reply [s]."""
        ts = [s.t for s in self.streams.values() if len(s)]
        if not ts:
            return 0.0
        return float(max(x[-1] for x in ts) - min(x[0] for x in ts))

    def rows(self) -> list[tuple[float, str, str, int, int, int, int, int]]:
        """All replies as rows in time order (ties by node)."""
        out = []
        for node, s in self.streams.items():
            for i in range(len(s)):
                a = s.accel[i]
                out.append(
                    (
                        float(s.t[i]),
                        "D",
                        NODES[node],
                        node,
                        int(s.encoder[i]),
                        int(a[0]),
                        int(a[1]),
                        int(a[2]),
                    )
                )
        out.sort(key=lambda r: (r[0], r[3]))
        return out

    def aligned(self) -> AlignedSamples:
        """Bin replies onto the polling grid of ``meta.rate_hz`` (one bin per cycle).

        The grid's phase is the circular mean of the replies' phases, so the replies of
        one polling cycle (a few ms apart, with jitter) sit in the middle of their bin
        rather than straddling a boundary.
        """
        dt = 1.0 / self.meta.rate_hz
        times = [s.t for s in self.streams.values() if len(s)]
        if not times:
            raise OlearmError("recording is empty: no replies from any node")
        t_min = min(float(x[0]) for x in times)
        t_max = max(float(x[-1]) for x in times)
        phases = 2 * np.pi * ((np.concatenate(times) - t_min) / dt % 1.0)
        center = float(np.angle(np.mean(np.exp(1j * phases)))) / (2 * np.pi) % 1.0 * dt
        if center > 0.5 * dt:
            center -= dt
        t0 = t_min + center
        m = int(np.floor((t_max - t0) / dt + 0.5)) + 1
        present = np.zeros((m, 3), bool)
        enc = np.full((m, 3), np.nan)
        acc = np.full((m, 3, 3), np.nan)
        dup = 0
        for k, s in enumerate(self.streams.values()):
            if not len(s):
                continue
            idx = _assign_bins(s.t, t0, dt, m)
            dup += int(idx.size - np.unique(idx).size)
            present[idx, k] = True
            enc[idx, k] = s.encoder
            acc[idx, k, :] = s.accel
        return AlignedSamples(t0 + dt * np.arange(m), present, enc, acc, dup)


def _assign_bins(t: np.ndarray, t0: float, dt: float, m: int) -> np.ndarray:
    """Nearest polling bin per reply; where jitter puts two replies of one node into one
    bin, the one closer to a free neighbouring bin moves there."""
    idx = np.floor((t - t0) / dt + 0.5).astype(np.int64)
    for i in np.flatnonzero(np.diff(idx) == 0):
        b = idx[i + 1]
        prev_free = b - 1 >= 0 and (i == 0 or idx[i - 1] < b - 1)
        next_free = b + 1 < m and (i + 2 >= idx.size or idx[i + 2] > b + 1)
        cost_prev = abs(t[i] - (t0 + (b - 1) * dt)) if prev_free else np.inf
        cost_next = abs(t[i + 1] - (t0 + (b + 1) * dt)) if next_free else np.inf
        if cost_prev <= cost_next and np.isfinite(cost_prev):
            idx[i] = b - 1
        elif np.isfinite(cost_next):
            idx[i + 1] = b + 1
    return idx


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
