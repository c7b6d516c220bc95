"""Headless Chromium screenshots of viewer pages, and a pixel comparison (tests, docs).

Chromium renders WebGL in software (SwiftShader) with ``--use-angle=swiftshader``;
``--virtual-time-budget`` lets a page (and a meshcat animation) run for that much
virtual time before the screenshot (see :data:`CHROMIUM_FLAGS`). Each call uses a fresh
profile, config and cache in a short temporary folder (a long one makes Chromium abort:
its socket path gets too long), runs Chromium in its own process session and, when done,
kills that session and any process still naming the private folder, by PID, so nothing
is left running.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from olearm.errors import OlearmError

__all__ = ["CHROMIUM_FLAGS", "changed_pixels", "find_chromium", "screenshot"]

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-gpu",
    "--run-all-compositor-stages-before-draw",
    "--hide-scrollbars",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
)
"""Flags that render meshcat's WebGL headless.

``--use-gl=swiftshader`` instead of ``--use-angle=swiftshader`` gives a blank page. Without
``--run-all-compositor-stages-before-draw`` a page that stops drawing (a static scene)
left the screenshot waiting forever in 12 of 60 runs here (0 of 60 with it).
"""

_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """The Chromium executable: ``$OLEARM_CHROMIUM``, else the first on PATH, else None."""
    env = os.environ.get("OLEARM_CHROMIUM")
    if env:
        return env if Path(env).exists() else shutil.which(env)
    for name in _NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


def _short_tmp() -> str:
    base = "/tmp" if Path("/tmp").is_dir() else None
    return tempfile.mkdtemp(prefix="olc", dir=base)


def _kill_session(pid: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pid, signal.SIGKILL)


def _kill_leftovers(tmp: str) -> None:
    """Kill, by PID, processes that still name our private temporary folder.

    Chromium's crash handlers start their own sessions, so the session kill misses them;
    they carry the profile path (unique to this call) on their command line.
    """
    proc = Path("/proc")
    if not proc.is_dir():
        return
    me = os.getpid()
    needle = (tmp.rstrip("/") + "/").encode()
    for entry in proc.iterdir():
        if not entry.name.isdigit() or int(entry.name) == me:
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if needle in cmdline:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(int(entry.name), signal.SIGKILL)


def _one_shot(
    exe: str, url: str, out: Path, size: tuple[int, int], vt_ms: int, timeout_s: float
) -> bool:
    """One Chromium run; False on a timeout (the run is killed)."""
    tmp = _short_tmp()
    try:
        shot = Path(tmp) / "shot.png"
        env = {
            "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
            "HOME": f"{tmp}/home",
            "XDG_CONFIG_HOME": f"{tmp}/config",
            "XDG_CACHE_HOME": f"{tmp}/cache",
            "TMPDIR": tmp,
        }
        args = [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={tmp}/profile",
            f"--window-size={size[0]},{size[1]}",
            f"--virtual-time-budget={int(vt_ms)}",
            f"--screenshot={shot}",
            url,
        ]
        proc = subprocess.Popen(
            args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, start_new_session=True
        )
        try:
            _, err = proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            _kill_session(proc.pid)
            proc.communicate()
            return False
        finally:
            _kill_session(proc.pid)
            _kill_leftovers(tmp)
        if not shot.exists():
            tail = err.decode(errors="replace")[-800:]
            raise OlearmError(
                f"Chromium wrote no screenshot of {url} (exit {proc.returncode}): {tail}"
            )
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(shot), out)
        return True
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def screenshot(
    target: str | Path,
    png: str | Path,
    *,
    size: tuple[int, int] = (800, 600),
    virtual_time_ms: int = 1000,
    timeout_s: float = 30.0,
    attempts: int = 2,
    chromium: str | None = None,
) -> Path:
    """Open a page in headless Chromium and save a PNG screenshot.

    Args:
        target: an http(s)/file URL, or an HTML file.
        png: the PNG to write.
        size: window width and height [px].
        virtual_time_ms: virtual time the page runs before the shot [ms].
        timeout_s: wall-clock limit of one attempt [s].
        attempts: runs to try before giving up on timeouts (a fresh profile each).
        chromium: the executable; :func:`find_chromium` if None.

    Returns:
        The PNG path.

    Raises:
        OlearmError: no Chromium, every attempt timed out, or no screenshot written.
    """
    exe = chromium or find_chromium()
    if exe is None:
        raise OlearmError("no Chromium found (install Debian's 'chromium' or set OLEARM_CHROMIUM)")
    text = str(target)
    url = (
        text if text.startswith(("http://", "https://", "file:")) else Path(text).resolve().as_uri()
    )
    out = Path(png)
    for _ in range(max(1, attempts)):
        if _one_shot(exe, url, out, size, virtual_time_ms, timeout_s):
            return out
    raise OlearmError(f"Chromium timed out ({attempts} x {timeout_s} s) on {url}")


def _rgb(path: str | Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"), dtype=np.int16)


def changed_pixels(a: str | Path, b: str | Path, tolerance: int = 24) -> int:
    """How many pixels of two same-size images differ by more than ``tolerance``.

    Args:
        a: first PNG.
        b: second PNG.
        tolerance: largest per-channel difference (0-255) still counted as equal.

    Returns:
        The number of differing pixels.

    Raises:
        OlearmError: the images differ in size.
    """
    x, y = _rgb(a), _rgb(b)
    if x.shape != y.shape:
        raise OlearmError(f"images differ in size: {a} {x.shape[:2]}, {b} {y.shape[:2]}")
    return int(np.count_nonzero(np.abs(x - y).max(axis=2) > tolerance))
