"""Crash-safe append-only writer of the recording CSV (the format and its one codec are
:mod:`olearm.recording.codec`; read a recording with :func:`olearm.recording.read_recording`).

Each row is written with one ``os.write`` on an unbuffered descriptor, so a row whose
:meth:`RecordingWriter.write` returned is in the kernel's page cache and survives the
writing process being killed; with ``fsync=True`` it is also on disk before ``write``
returns (survives power loss). A write cut short (disk full, power loss without fsync) can
leave a partial last line: :func:`olearm.recording.read_recording` refuses it by default
(``allow_truncated=True`` drops it with a warning) and :class:`RecordingWriter` resumes only
after cutting it off (``truncate_partial=True``).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

from olearm.errors import FormatError, OlearmError
from olearm.network.codec import Reply
from olearm.recording.codec import HEADER_LINE, iter_rows
from olearm.recording.codec import format_row as _csv_row
from olearm.sensors.accel import AccelSpec

__all__ = [
    "HEADER",
    "RecordingContents",
    "RecordingRow",
    "RecordingWriter",
    "format_row",
    "read_recording",
]

HEADER = HEADER_LINE.rstrip("\n")
"""The recording CSV header, exactly."""

_HEADER_LINE = HEADER_LINE.encode("ascii")


def format_row(t: float, reply: Reply) -> bytes:
    """One CSV line (with newline) for ``reply`` received at ``t`` [s]."""
    return _csv_row(
        t, reply.location, reply.node, reply.encoder, reply.x, reply.y, reply.z, reply.type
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


@dataclass(frozen=True)
class RecordingRow:
    """One recorded reply (deprecated with :func:`read_recording`).

    Attributes:
        t: host timestamp (s since the client started).
        reply: the reply; its ``seq`` is not recorded and reads back as 0.
    """

    t: float
    reply: Reply


@dataclass(frozen=True)
class RecordingContents:
    """What :func:`read_recording` found (deprecated with it).

    Attributes:
        rows: every complete, valid row in file order.
        partial_tail: bytes of a last line lacking its newline (a cut-short write), or None.
    """

    rows: list[RecordingRow]
    partial_tail: bytes | None


def read_recording(path: str | os.PathLike[str]) -> RecordingContents:
    """The rows of a recording and its partial last line, as olearm 0.1 read them.

    Deprecated since 0.2: use :func:`olearm.recording.read_recording` (one reader of the
    format; ``allow_truncated=True`` for a cut-short file). This wrapper parses with the
    same codec.

    Raises:
        FormatError: wrong header, or a malformed complete line (names the line and field).
    """
    warnings.warn(
        "olearm.network.recorder.read_recording is deprecated since olearm 0.2: use "
        "olearm.recording.read_recording",
        DeprecationWarning,
        stacklevel=2,
    )
    source = str(path)
    data = Path(path).read_bytes()
    lines = data.split(b"\n")
    partial = lines.pop() or None
    if not lines:
        raise FormatError(f"no complete header line, expected {HEADER!r}", source=source, line=1)
    try:
        text = [ln.decode("ascii") + "\n" for ln in lines]
    except UnicodeDecodeError:
        raise FormatError("a line is not ASCII", source=source) from None
    rows = [
        RecordingRow(r.t, Reply(r.type, r.location, r.node, r.encoder, r.x, r.y, r.z))
        for _, r in iter_rows(text, AccelSpec(), source)
    ]
    return RecordingContents(rows, partial)
