"""Recording files: the reader and writer are chosen by the file's suffix.

=============  ======================================================================
suffix         format
=============  ======================================================================
``.csv``       the recording CSV (:mod:`olearm.recording.codec`), what the network
               recorder writes as replies arrive
``.csv.gz``    the same, gzip-compressed (an hour at 100 Hz: about 40 MB as CSV, 8 MB
               compressed)
=============  ======================================================================

Either has its sidecar ``<name>.json`` (the name without the suffix) with the rate, subject,
side and device constants. Writes are atomic.
"""

from __future__ import annotations

import gzip
import zlib
from collections.abc import Callable
from pathlib import Path

from olearm._files import atomic_write_bytes, atomic_write_text
from olearm.errors import FormatError, OlearmError, UnknownNameError
from olearm.recording.codec import format_recording, parse_recording
from olearm.recording.model import Recording, RecordingMeta

__all__ = [
    "RECORDING_SUFFIXES",
    "read_recording",
    "recording_suffix",
    "sidecar_path",
    "write_recording",
]


def _read_csv(p: Path) -> str:
    with open(p, newline="", encoding="utf-8") as fh:
        return fh.read()


def _read_csv_gz(p: Path) -> str:
    try:
        with gzip.open(p, "rt", newline="", encoding="utf-8") as fh:
            return fh.read()
    except (gzip.BadGzipFile, EOFError, zlib.error) as exc:
        raise FormatError(f"not a complete gzip file ({exc})", source=str(p)) from exc


def _write_csv(p: Path, text: str) -> None:
    atomic_write_text(p, text)


def _write_csv_gz(p: Path, text: str) -> None:
    atomic_write_bytes(p, gzip.compress(text.encode("utf-8"), mtime=0))


_FORMATS: dict[str, tuple[Callable[[Path], str], Callable[[Path, str], None]]] = {
    ".csv": (_read_csv, _write_csv),
    ".csv.gz": (_read_csv_gz, _write_csv_gz),
}
RECORDING_SUFFIXES: tuple[str, ...] = tuple(_FORMATS)
"""The recording file suffixes olearm reads and writes."""


def recording_suffix(path: str | Path) -> str:
    """The recording suffix of a path (``.csv.gz`` before ``.csv``).

    Raises:
        UnknownNameError: a suffix olearm has no reader for.
    """
    name = Path(path).name.lower()
    for suffix in sorted(_FORMATS, key=len, reverse=True):
        if name.endswith(suffix) and len(name) > len(suffix):
            return suffix
    raise UnknownNameError("recording file suffix", Path(path).name, list(_FORMATS))


def sidecar_path(path: str | Path) -> Path:
    """The sidecar of a recording: ``rec.csv`` and ``rec.csv.gz`` -> ``rec.json``."""
    p = Path(path)
    return p.with_name(p.name[: -len(recording_suffix(p))] + ".json")


def read_recording(
    path: str | Path, *, meta: RecordingMeta | None = None, allow_truncated: bool = False
) -> Recording:
    """Read a recording file (and its ``.json`` sidecar if present).

    Args:
        path: a ``.csv`` or ``.csv.gz`` recording.
        meta: metadata to use instead of the sidecar.
        allow_truncated: drop a final line without its newline (what a crash mid-write
            leaves, even when what is left still parses) with a warning; by default such
            a line is an error.

    Returns:
        The recording.

    Raises:
        UnknownNameError: a suffix olearm has no reader for.
        FormatError: naming the line and field of the first bad row.
        OlearmError: the file cannot be read.
    """
    p = Path(path)
    read, _ = _FORMATS[recording_suffix(p)]
    try:
        text = read(p)
    except (OSError, UnicodeDecodeError) as exc:
        raise OlearmError(f"cannot read recording {p}: {exc}") from exc
    side = sidecar_path(p)
    if meta is None and side.exists():
        meta = RecordingMeta.from_json(side.read_text(), str(side))
    return parse_recording(text, str(p), meta, allow_truncated=allow_truncated)


def write_recording(rec: Recording, path: str | Path) -> None:
    """Write a recording (format by suffix) and its sidecar, each atomically.

    Times are written with microsecond precision.
    """
    p = Path(path)
    _, write = _FORMATS[recording_suffix(p)]
    write(p, format_recording(rec))
    atomic_write_text(sidecar_path(p), rec.meta.to_json())
