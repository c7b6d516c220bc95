"""Crash-safe append-only writer (and checking reader) of the recording CSV.

The format is the project's recording file: header ``t,type,location,node,encoder,x,y,z``,
one reply per row, ``t`` in seconds. Each row is written with one ``os.write`` on an
unbuffered descriptor, so a row whose :meth:`RecordingWriter.write` returned is in the
kernel's page cache and survives the writing process being killed; with ``fsync=True`` it is
also on disk before ``write`` returns (survives power loss). A write cut short (disk full,
power loss without fsync) can leave a partial last line; :func:`read_recording` reports it
in :attr:`RecordingContents.partial_tail` instead of dropping it silently.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from olearm.errors import FormatError, OlearmError

from .codec import Reply

__all__ = [
    "HEADER",
    "RecordingContents",
    "RecordingRow",
    "RecordingWriter",
    "format_row",
    "read_recording",
]

HEADER = "t,type,location,node,encoder,x,y,z"
"""The recording CSV header, exactly."""

_HEADER_LINE = (HEADER + "\n").encode("ascii")


@dataclass(frozen=True)
class RecordingRow:
    """One recorded reply.

    Attributes:
        t: host timestamp (s since the client started).
        reply: the reply; its ``seq`` is not recorded and reads back as 0.
    """

    t: float
    reply: Reply


@dataclass(frozen=True)
class RecordingContents:
    """What :func:`read_recording` found.

    Attributes:
        rows: every complete, valid row in file order.
        partial_tail: bytes of a last line lacking its newline (a cut-short write), or None.
    """

    rows: list[RecordingRow]
    partial_tail: bytes | None


def format_row(t: float, reply: Reply) -> bytes:
    """One CSV line (with newline) for ``reply`` received at ``t`` (s)."""
    return (
        f"{t:.6f},{reply.type},{reply.location},{reply.node},"
        f"{reply.encoder},{reply.x},{reply.y},{reply.z}\n"
    ).encode("ascii")


class RecordingWriter:
    """Appends rows to a recording CSV, flushing each row as it is written.

    Args:
        path: CSV file to write.
        append: if True, resume an existing file whose header matches (creating it if
            missing); if False, the file must not exist yet.
        fsync: call ``os.fsync`` after every row (slower; survives power loss).
        truncate_partial: when resuming, cut off a partial last line instead of refusing.

    Raises:
        OlearmError: the file exists and ``append`` is False.
        FormatError: resuming a file whose header differs, or that ends in a partial line
            while ``truncate_partial`` is False.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        append: bool = False,
        fsync: bool = False,
        truncate_partial: bool = False,
    ) -> None:
        self.path = Path(path)
        self.fsync = fsync
        self.rows_written = 0
        self.truncated_bytes = 0
        if not append and self.path.exists():
            raise OlearmError(f"{self.path}: recording exists; pass append=True to resume it")
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            self._prepare(truncate_partial)
        except BaseException:
            os.close(self._fd)
            raise

    def _prepare(self, truncate_partial: bool) -> None:
        size = os.fstat(self._fd).st_size
        if size == 0:
            self._write(_HEADER_LINE)
            return
        with open(self.path, "rb") as f:
            first = f.readline()
            if first.rstrip(b"\r\n") != HEADER.encode("ascii"):
                raise FormatError(
                    f"header is {first[:80]!r}, expected {HEADER!r}; refusing to append",
                    source=str(self.path),
                    line=1,
                )
            f.seek(max(0, size - 4096))
            tail = f.read()
        if tail.endswith(b"\n"):
            return
        cut = size - (len(tail) - tail.rfind(b"\n") - 1)
        if not truncate_partial:
            raise FormatError(
                f"ends in a partial line of {size - cut} bytes; pass truncate_partial=True "
                "to cut it off before appending",
                source=str(self.path),
            )
        os.truncate(self.path, cut)
        self.truncated_bytes = size - cut

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        if self.fsync:
            os.fsync(self._fd)

    def write(self, t: float, reply: Reply) -> None:
        """Append one row; when this returns the row is in the file (see module docstring).

        Args:
            t: host timestamp (s).
            reply: the reply to record.
        """
        if self._fd < 0:
            raise OlearmError(f"{self.path}: recording writer is closed")
        self._write(format_row(t, reply))
        self.rows_written += 1

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _parse_row(text: str, source: str, line: int) -> RecordingRow:
    fields = text.split(",")
    if len(fields) != 8:
        raise FormatError(f"expected 8 fields, got {len(fields)}", source=source, line=line)
    try:
        t = float(fields[0])
    except ValueError:
        t = math.nan
    if not math.isfinite(t):
        raise FormatError(
            f"not a finite number: {fields[0]!r}", source=source, line=line, field="t"
        )
    ints = []
    for name, value in zip(("node", "encoder", "x", "y", "z"), fields[3:], strict=True):
        try:
            ints.append(int(value))
        except ValueError:
            raise FormatError(
                f"not an integer: {value!r}", source=source, line=line, field=name
            ) from None
    try:
        return RecordingRow(t, Reply(fields[1], fields[2], *ints))
    except FormatError as e:
        raise FormatError(str(e), source=source, line=line, field=e.field) from None


def read_recording(path: str | os.PathLike[str]) -> RecordingContents:
    """Read and validate a recording, reporting a partial last line.

    Raises:
        FormatError: wrong header, or a malformed complete line (names the line and field).
    """
    source = str(path)
    data = Path(path).read_bytes()
    lines = data.split(b"\n")
    partial = lines.pop() or None
    if not lines:
        raise FormatError(f"no complete header line, expected {HEADER!r}", source=source, line=1)
    if lines[0].rstrip(b"\r") != HEADER.encode("ascii"):
        raise FormatError(
            f"header is {lines[0][:80]!r}, expected {HEADER!r}", source=source, line=1
        )
    rows = []
    for number, raw in enumerate(lines[1:], start=2):
        try:
            text = raw.rstrip(b"\r").decode("ascii")
        except UnicodeDecodeError:
            raise FormatError("line is not ASCII", source=source, line=number) from None
        rows.append(_parse_row(text, source, number))
    return RecordingContents(rows, partial)
