"""The viewer in a real browser: headless Chromium renders the exported HTML and the live page.

"Shows the arm" is measured as pixels that differ from a screenshot of the empty scene
(same stage and camera, no arm: the negative control); "moves" as pixels that differ
between two virtual times of the animation, or between two live updates. The pose
screenshot is kept as ``viewer.png`` in the test's folder; with ``OLEARM_UPDATE_DOCS=1``
it is also copied to ``docs/img/viewer.png``.
"""

from __future__ import annotations

import json
import os
import shutil
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from olearm.arm.model import ArmModel
from olearm.estimation.tracking import track_measurements
from olearm.simulation.synth import simulate_trajectory
from olearm.simulation.trajectory import paper_protocol
from olearm.viz import ArmViewer, LiveViewer, play
from olearm.viz.arrows import hold_last_valid
from olearm.viz.browser import changed_pixels, find_chromium, screenshot
from olearm.viz.scene import CameraView, offline_visualizer, set_camera, set_stage

CHROMIUM = find_chromium()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="headless Chromium not found (Debian package 'chromium', or set OLEARM_CHROMIUM)",
)
DOCS_IMG = Path(__file__).resolve().parents[2] / "docs" / "img"
SIZE = (800, 600)
MIN_ARM_PIXELS = 3000  # measured 11 000-17 000 of 480 000 at 800x600 (~11 000 at 640x480)
MIN_MOVED_PIXELS = 1000  # measured 7 000-13 000
SHOTS_MS = (30, 280, 1000, 3000)  # virtual times of the animation shots [ms]
ROUNDS = 3  # fresh Chromium runs of them before the animation counts as frozen


def _empty_scene_shot(folder: Path, size: tuple[int, int] = SIZE) -> Path:
    vis = offline_visualizer()
    set_stage(vis)
    set_camera(vis, CameraView())
    page = folder / "empty.html"
    page.write_text(vis.static_html())
    png = screenshot(page, folder / "empty.png", size=size, virtual_time_ms=500)
    from PIL import Image

    with Image.open(png) as im:
        rgb = np.asarray(im.convert("RGB"), dtype=int)
    assert np.abs(rgb[5, 5] - rgb[-5, 5]).max() > 50  # WebGL drew the background gradient
    return png


def _record(tmp_path: Path, **numbers: int) -> None:
    (tmp_path / "pixels.json").write_text(json.dumps(numbers))
    print(numbers)


def _tracked_trial() -> tuple:
    sim = simulate_trajectory(paper_protocol(0, 0), seed=1, subject="S1")
    cal = sim.truth.calibration
    arm = ArmModel.default(cal.side, lengths=cal.lengths)
    meas = cal.apply(sim.recording)
    return sim, arm, meas, track_measurements(meas, arm, "ekf")


@pytest.mark.slow
def test_exported_animation_shows_the_arm_and_moves(tmp_path: Path) -> None:
    small = (640, 480)  # every animated frame is rendered in software: fewer pixels, faster
    empty = _empty_scene_shot(tmp_path, small)
    sim, arm, meas, est = _tracked_trial()
    page = tmp_path / "motion.html"  # in real time: 10 s, longer than any page load
    play(est, sim, arm=arm, specific_force=meas, gravity=True, html=page, loop=False, speed=1)
    # On a loaded machine (the suite on two workers) a page can take so long to load that an
    # animation 10x faster than real time (1 s) had ended before the first shot: every shot
    # showed its last frame. Played in real time, and the shots taken again in fresh runs
    # before the animation counts as frozen (a frozen export is frozen every time).
    for round_ in range(ROUNDS):
        shots = [
            screenshot(page, tmp_path / f"r{round_}_{ms}.png", size=small, virtual_time_ms=ms)
            for ms in SHOTS_MS
        ]
        counts = {
            "early": changed_pixels(shots[0], empty),
            "late": min(changed_pixels(s, empty) for s in shots[1:]),
            "moved": max(changed_pixels(a, b) for a in shots for b in shots if a != b),
            "round": round_,
        }
        if counts["moved"] > MIN_MOVED_PIXELS:
            break
    _record(tmp_path, **counts)
    assert min(counts["early"], counts["late"]) > MIN_ARM_PIXELS
    assert counts["moved"] > MIN_MOVED_PIXELS


def _serves(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=2) as r:
            return r.status == 200
    except (urllib.error.URLError, OSError):
        return False


@pytest.mark.slow
def test_exported_pose_and_live_page_show_the_arm(tmp_path: Path) -> None:
    empty = _empty_scene_shot(tmp_path)
    sim, arm, meas, est = _tracked_trial()
    # One pose, at 2 s (arm raised): the estimate, the truth as the ghost, force arrows.
    i = int(np.argmin(np.abs(est.t - 2.0)))
    k = int(np.argmin(np.abs(sim.truth.traj.t - est.t[i])))
    f = hold_last_valid(meas.t, meas.f_sensor, est.t[i : i + 1])[0]
    with ArmViewer(arm) as viewer:
        viewer.show(est.q[i], sim.truth.traj.q[k], specific_force=f, gravity=True)
        pose_page = viewer.save_html(tmp_path / "pose.html")
    pose = screenshot(pose_page, tmp_path / "viewer.png", size=SIZE, virtual_time_ms=300)
    if os.environ.get("OLEARM_UPDATE_DOCS") == "1":
        DOCS_IMG.mkdir(parents=True, exist_ok=True)
        shutil.copy(pose, DOCS_IMG / "viewer.png")
    # The live viewer's page, before and after an update.
    with LiveViewer(arm) as lv:
        url = str(lv.url)
        lv.update(np.zeros(7))
        lv.flush()
        shot_rest = screenshot(url, tmp_path / "rest.png", size=SIZE, virtual_time_ms=500)
        lv.update(np.deg2rad([80, 150, 10, 90, 20, -20, 0]))
        lv.flush()
        shot_up = screenshot(url, tmp_path / "raised.png", size=SIZE, virtual_time_ms=500)
    counts = {
        "pose": changed_pixels(pose, empty),
        "live_rest": changed_pixels(shot_rest, empty),
        "live_raised": changed_pixels(shot_up, empty),
        "live_moved": changed_pixels(shot_rest, shot_up),
    }
    _record(tmp_path, **counts)
    assert min(counts["pose"], counts["live_rest"], counts["live_raised"]) > MIN_ARM_PIXELS
    assert counts["live_moved"] > MIN_MOVED_PIXELS
    assert not _serves(url)  # the server went with the viewer
