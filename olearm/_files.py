"""Atomic file writes: readers never see a half-written file, and a failed write leaves the
old one as it was. Files get the usual permissions (the umask's, not a temporary file's 0600).
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable
from pathlib import Path

from olearm.errors import OlearmError

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text"]


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Let ``write`` fill a temporary file next to ``path``, then rename it into place.

    Args:
        path: the file to write (missing parent folders are created).
        write: called with the temporary path (same folder and suffix as ``path``, so
            writers that choose a format by suffix, like matplotlib's, work).

    Returns:
        The path written.

    Raises:
        OlearmError: ``path`` is a directory.
    """
    p = Path(path)
    if p.is_dir():
        raise OlearmError(f"cannot write {p}: it is a directory")
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.stem}.{secrets.token_hex(4)}.tmp{p.suffix}")
    try:
        write(tmp)
        os.replace(tmp, p)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return p


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write bytes atomically, flushed to disk before the rename (see :func:`atomic_write`)."""

    def write(tmp: Path) -> None:
        with tmp.open("xb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())

    return atomic_write(path, write)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 text atomically, newlines as given (see :func:`atomic_write_bytes`)."""
    return atomic_write_bytes(path, text.encode("utf-8"))
