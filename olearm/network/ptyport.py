"""A pseudo-terminal that plays the RF station's USB serial port, at a stable path.

A new pty gets a new ``/dev/pts/N``, so the port is published as a symlink in a directory
of its own; vanishing closes both ends and removes the link, reappearing opens a fresh pty
and points the link at it. A client that reopens the link path reaches the new pty.
"""

from __future__ import annotations

import os
import threading
import tty
from pathlib import Path

__all__ = ["PtyPort"]


class PtyPort:
    """Master side of a pty, published at ``directory/name`` as a symlink to the slave.

    Args:
        directory: where the symlink lives (must exist).
        name: symlink file name.
    """

    def __init__(self, directory: str | os.PathLike[str], name: str = "ttyOLE") -> None:
        self.path = Path(directory) / name
        self._lock = threading.Lock()
        self._master = -1
        self._slave = -1

    @property
    def is_open(self) -> bool:
        """Whether a pty currently exists."""
        return self._master >= 0

    @property
    def master_fd(self) -> int:
        """Master descriptor, or -1 when vanished."""
        return self._master

    def appear(self) -> None:
        """Create a fresh pty (raw, non-blocking master) and point the symlink at it."""
        with self._lock:
            if self._master >= 0:
                return
            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            tmp = self.path.with_name(self.path.name + ".new")
            if tmp.is_symlink():
                tmp.unlink()
            tmp.symlink_to(os.ttyname(slave))
            os.replace(tmp, self.path)
            self._master, self._slave = master, slave

    def vanish(self) -> None:
        """Close both ends and remove the symlink (the device is unplugged)."""
        with self._lock:
            if self.path.is_symlink():
                self.path.unlink()
            for fd in (self._master, self._slave):
                if fd >= 0:
                    os.close(fd)
            self._master = self._slave = -1

    def write(self, data: bytes) -> bool:
        """Write all of ``data`` to the master; False if vanished or the buffer is full."""
        with self._lock:
            if self._master < 0:
                return False
            try:
                n = os.write(self._master, data)
            except (BlockingIOError, OSError):
                return False
            return n == len(data)

    def read(self, size: int = 4096) -> bytes:
        """Read what the host wrote (b"" if nothing is waiting or vanished)."""
        with self._lock:
            if self._master < 0:
                return b""
            try:
                return os.read(self._master, size)
            except (BlockingIOError, OSError):
                return b""
