"""Viewer without a browser: motions, the offline scene, animation, HTML, CLI, live view."""

from __future__ import annotations

import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from olearm import OlearmError, ShapeError, UnknownNameError
from olearm.arm.model import ArmModel
from olearm.arm.spec import JOINT_NAMES, SENSOR_FRAMES
from olearm.cli.view import main_view
from olearm.estimation.estimate import Estimate
from olearm.estimation.tracking import track_measurements
from olearm.simulation.synth import Simulation, simulate_trajectory
from olearm.simulation.trajectory import paper_protocol
from olearm.viz import ArmViewer, LiveViewer, Motion, as_motion, play, read_motion_csv, show
from olearm.viz.arrows import arrow_placements, hold_last_valid
from olearm.viz.demo import write_demo_outputs

DEG = np.pi / 180


def _column_major(cmd: dict) -> np.ndarray:
    return np.array(cmd["matrix"], float).reshape(4, 4).T


@pytest.fixture(scope="module")
def tracked() -> tuple[Simulation, Estimate, ArmModel]:
    """A 3 s reaching trial, tracked by the EKF with the true calibration."""
    sim = simulate_trajectory(paper_protocol(0, 0, duration_s=3.0), seed=1, subject="S1")
    cal = sim.truth.calibration
    arm = ArmModel.default(cal.side, lengths=cal.lengths)
    est = track_measurements(cal.apply(sim.recording), arm, "ekf")
    return sim, est, arm


def test_as_motion_accepts_estimates_trajectories_truths_simulations(tracked) -> None:
    sim, est, _ = tracked
    m = as_motion(est)
    assert m.label == "ekf" and m.joint_names == JOINT_NAMES and m.has_sd
    np.testing.assert_array_equal(m.q, est.q)
    for obj in (sim, sim.truth, sim.truth.traj):
        t = as_motion(obj)
        assert t.label == "truth" and not t.has_sd
        np.testing.assert_array_equal(t.q, sim.truth.traj.q)
    with pytest.raises(OlearmError, match="cannot use a dict"):
        as_motion({"t": 1})


def test_motion_validation_names_the_problem() -> None:
    t = np.arange(5) * 0.1
    with pytest.raises(ShapeError, match=r"q: expected shape \(5, 2\)"):
        Motion(t, np.zeros((5, 3)), ("a", "b"))
    q = np.zeros((5, 2))
    q[3, 1] = np.nan
    with pytest.raises(OlearmError, match=r"non-finite angle.*\['b'\]"):
        Motion(t, q, ("a", "b"))
    with pytest.raises(OlearmError, match="strictly increasing"):
        Motion(t[::-1], np.zeros((5, 2)), ("a", "b"))
    with pytest.raises(UnknownNameError, match="unknown joint 'c'"):
        Motion(t, np.zeros((5, 2)), ("a", "b")).select(["c"])
    m = Motion(t, np.column_stack([t, -t]), ("a", "b"))
    np.testing.assert_allclose(m.at(np.array([0.05, 9.0])), [[0.05, -0.05], [0.4, -0.4]])


def test_csv_round_trip_and_bad_joint_names(tmp_path: Path, tracked) -> None:
    _, est, arm = tracked
    est.to_csv(tmp_path / "angles.csv")
    m = read_motion_csv(tmp_path / "angles.csv")
    assert m.label == "angles.csv" and m.joint_names == arm.joint_names
    np.testing.assert_allclose(m.q, est.q, atol=1e-6 * DEG * 10)
    knee = tmp_path / "knee.csv"
    knee.write_text(
        "t,knee_deg," + ",".join(f"{j}_deg" for j in JOINT_NAMES[1:]) + "\n0,1" + ",0" * 6 + "\n"
    )
    with pytest.raises(UnknownNameError, match="unknown joint 'knee'"):
        ArmViewer(arm).animate(read_motion_csv(knee))
    few = tmp_path / "few.csv"
    few.write_text("t,elbow_flexion_deg\n0,10\n0.1,20\n")
    with pytest.raises(OlearmError, match=r"lacks joints \['shoulder_plane'"):
        ArmViewer(arm).animate(read_motion_csv(few))
    bad = tmp_path / "bad.csv"
    bad.write_text("t,elbow_flexion_deg\n0,10,3\n")
    with pytest.raises(OlearmError, match=r"bad\.csv line 2: 3 fields, the header has 2"):
        read_motion_csv(bad)


def test_show_places_segments_modules_ghost_and_arrows(tracked) -> None:
    _, _, arm = tracked
    q = np.array([30, 60, 10, 90, 20, -10, 5]) * DEG
    q_truth = q + 5 * DEG
    f = np.array([[9.8, 0.0, 0.0], [0.0, 9.8, 0.0], [0.0, 0.0, 9.8]])
    v = ArmViewer(arm)
    v.show(q, q_truth, specific_force=f, gravity=True)
    scene = v.scene
    assert scene is not None and v.has_ghost and v.url is None
    visuals = scene.node("/meshcat/estimate/visuals")["children"]
    for frame in SENSOR_FRAMES:  # the three modules are drawn, at their sensor frames
        assert f"{frame}_0" in visuals
        T = _column_major(scene.node(f"/meshcat/estimate/visuals/{frame}_0")["transform"])
        np.testing.assert_allclose(T, arm.frame_placement(q, frame), atol=1e-9)
        Tg = _column_major(scene.node(f"/meshcat/truth/visuals/{frame}_0")["transform"])
        np.testing.assert_allclose(Tg, arm.frame_placement(q_truth, frame), atol=1e-9)
    ghost = scene.node("/meshcat/truth/visuals/upper_arm_1")["object"]["object"]
    assert ghost["materials"][0]["opacity"] < 0.5  # translucent
    thorax = scene.node("/meshcat/truth/visuals/thorax_0")["properties"]
    assert {"property": "visible", "value": False}.items() <= thorax[-1].items()
    T_hand = arm.frame_placement(q, "hand_sensor")
    arrow = _column_major(scene.node("/meshcat/arrows/specific_force/hand_sensor")["transform"])
    np.testing.assert_allclose(arrow[:3, 3], T_hand[:3, 3], atol=1e-9)
    direction = T_hand[:3, :3] @ f[2] / 9.8
    np.testing.assert_allclose(arrow[:3, 1], direction, atol=1e-9)  # arrow +y along force
    gravity = _column_major(scene.node("/meshcat/arrows/gravity/forearm_sensor")["transform"])
    np.testing.assert_allclose(gravity[:3, 1], [0, 0, -1], atol=1e-9)


def test_bad_poses_and_forces_raise() -> None:
    v = ArmViewer()
    with pytest.raises(ShapeError, match=r"q: expected shape \(7,\)"):
        v.show(np.zeros(6))
    with pytest.raises(ShapeError, match="specific_force"):
        v.show(np.zeros(7), specific_force=np.zeros((3, 2)))
    with pytest.raises(OlearmError, match="non-finite"):
        v.show(np.full(7, np.nan))
    m = Motion(np.arange(3) * 0.1, np.zeros((3, 7)), JOINT_NAMES)
    with pytest.raises(OlearmError, match="fps and speed must be positive"):
        v.animate(m, fps=0)
    with pytest.raises(ShapeError, match=r"specific_force: expected shape \(3, 3, 3\)"):
        v.animate(m, specific_force=np.zeros((2, 3, 3)))


def test_animation_keys_follow_the_motion_and_truth(tracked) -> None:
    sim, est, arm = tracked
    meas = sim.truth.calibration.apply(sim.recording)
    v = ArmViewer(arm)
    n = v.animate(est, sim.truth, specific_force=meas, gravity=True, fps=10, loop=False)
    assert n == int(np.floor((est.t[-1] - est.t[0]) * 10 + 1e-9)) + 1
    anim = v.scene.node("/")["animation"]
    assert anim["options"] == {"play": True, "repetitions": 1}
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    hand = clips["/meshcat/estimate/visuals/hand_sensor_0"]
    pos = {t["name"]: t for t in hand["tracks"]}[".position"]["keys"]
    assert hand["fps"] == 10 and len(pos) == n
    k = n // 2
    q_k = as_motion(est).at(np.array([est.t[0] + k / 10]))[0]
    np.testing.assert_allclose(pos[k]["value"], arm.frame_placement(q_k, "hand_sensor")[:3, 3])
    truth_k = as_motion(sim).at(np.array([est.t[0] + k / 10]))[0]
    ghost = clips["/meshcat/truth/visuals/hand_sensor_0"]["tracks"][0]["keys"][k]["value"]
    np.testing.assert_allclose(ghost, arm.frame_placement(truth_k, "hand_sensor")[:3, 3])
    shaft = clips["/meshcat/arrows/specific_force/upper_arm_sensor/shaft"]
    assert ".scale" in {t["name"] for t in shaft["tracks"]}
    html = v.html()
    assert "<script src" not in html and "MeshCat.Viewer" in html and len(html) > 500_000


def test_show_and_play_write_html(tmp_path: Path, tracked) -> None:
    _, est, arm = tracked
    show(np.zeros(7), html=tmp_path / "pose.html")
    v = play(est, arm=arm, html=tmp_path / "motion.html", fps=5)
    assert v.url is None and v.duration_s == pytest.approx(2.8, abs=0.21)
    for name in ("pose.html", "motion.html"):
        assert (tmp_path / name).read_text().startswith("<!DOCTYPE html>")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["motion.html", "pose.html"]


def test_arrow_placement_and_dropout_hold() -> None:
    T, gs, _, ss = arrow_placements(np.array([1.0, 2.0, 3.0]), np.array([0.0, -0.2, 0.0]))
    np.testing.assert_allclose(T[:3, 1], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(T[:3, :3]), 1.0)
    assert gs == (1.0, 1.0, 1.0) and ss[1] == pytest.approx(0.2 - 0.03)
    _, gs0, _, _ = arrow_placements(np.zeros(3), np.zeros(3))
    assert max(gs0) < 1e-5  # a zero vector vanishes
    t = np.arange(4.0)
    f = np.ones((4, 3, 3)) * np.arange(4.0)[:, None, None]
    f[2, 1] = np.nan
    f[0, 2] = np.nan
    out = hold_last_valid(t, f, np.array([-1.0, 0.0, 2.5, 9.0]))
    assert np.isnan(out[0]).all() and np.isnan(out[1, 2]).all()
    assert out[2, 1, 0] == 1.0 and out[2, 0, 0] == 2.0 and out[3, 2, 0] == 3.0


def _truth_csv(path: Path, sim: Simulation) -> None:
    tr = sim.truth.traj  # the format of 'olearm simulate'
    rows = np.column_stack([tr.t, np.rad2deg(tr.q)])
    header = "t," + ",".join(f"{j}_deg" for j in tr.joint_names)
    path.write_text(header + "\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in rows))


def test_main_view_html_and_errors(tmp_path: Path, tracked, capsys) -> None:
    sim, est, _ = tracked
    est.to_csv(tmp_path / "angles.csv")
    _truth_csv(tmp_path / "truth.csv", sim)
    out = tmp_path / "view.html"
    args = [str(tmp_path / "angles.csv"), "--truth", str(tmp_path / "truth.csv")]
    assert main_view([*args, "--html", str(out), "--fps", "5"]) == 0
    assert "ghost arm" in capsys.readouterr().out
    assert "/meshcat/truth/visuals" in _decoded_paths(out)
    (tmp_path / "knee.csv").write_text("t,knee_deg\n0,1\n0.1,2\n")
    assert main_view([str(tmp_path / "knee.csv"), "--html", str(out)]) == 2
    assert "unknown joint 'knee'" in capsys.readouterr().err
    assert main_view([str(tmp_path / "missing.csv"), "--html", str(out)]) == 2


def _decoded_paths(html_file: Path) -> str:
    import base64
    import re

    blobs = re.findall(r"base64,([A-Za-z0-9+/=]+)", html_file.read_text())
    return " ".join(base64.b64decode(b).decode("latin-1") for b in blobs)


def _serves(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=2) as r:
            return r.status == 200
    except (urllib.error.URLError, OSError):
        return False


def test_main_view_serves_then_stops_its_server(tmp_path: Path, tracked, capsys) -> None:
    _, est, _ = tracked
    est.to_csv(tmp_path / "angles.csv")
    assert main_view([str(tmp_path / "angles.csv"), "--serve-for", "0.2", "--fps", "5"]) == 0
    url = capsys.readouterr().out.split("open ")[1].split()[0]
    assert url.startswith("http://127.0.0.1:") and not _serves(url)


def test_live_viewer_rate_limits_paces_and_stops_its_server(tracked) -> None:
    sim, _, arm = tracked
    now = [0.0]
    slept: list[float] = []

    def sleep(dt: float) -> None:
        slept.append(dt)
        now[0] += dt

    lv = LiveViewer(arm, max_rate_hz=10, pace=True, clock=lambda: now[0], sleep=sleep)
    url = str(lv.url)
    assert _serves(url)
    meas = sim.truth.calibration.apply(sim.recording)
    est = track_measurements(meas, arm, "ekf", on_step=lv.step_callback(meas.t))
    assert lv.received == est.t.size
    duration = float(meas.t[-1] - meas.t[0])
    assert sum(slept) == pytest.approx(duration, abs=1e-6)  # paced to the recording clock
    assert lv.drawn == pytest.approx(duration * 10, abs=2)  # at most 10 Hz
    lv.close()
    assert lv.drawn == pytest.approx(duration * 10, abs=2) and not _serves(url)
    with pytest.raises(OlearmError, match="max_rate_hz"):
        LiveViewer(arm, max_rate_hz=0)


@pytest.mark.slow
def test_write_demo_outputs(tmp_path: Path) -> None:
    items = []
    for k in range(2):
        sim = simulate_trajectory(
            paper_protocol(0, k, duration_s=2.0), seed=k, subject="S1", trial=f"T{k + 1}"
        )
        cal = sim.truth.calibration
        arm = ArmModel.default(cal.side, lengths=cal.lengths)
        meas = cal.apply(sim.recording)
        ests = {m: track_measurements(meas, arm, m) for m in ("ekf", "smoother")}
        items.append((f"S1 T{k + 1}", sim, ests))
    paths = write_demo_outputs(tmp_path / "demo", items, fps=5, max_animations=1)
    names = [p.name for p in paths]
    assert names == [
        "S1_T1.html",
        "S1_T1_angles.png",
        "S1_T1_vs_truth.png",
        "S1_T1_rom.png",
        "S1_T2_angles.png",
        "S1_T2_vs_truth.png",
        "S1_T2_rom.png",
        "repeatability_trial_averages.png",
        "repeatability_range_sd.png",
        "index.html",
    ]
    assert all(p.stat().st_size > 10_000 for p in paths[:-1])
    assert 'href="S1_T1.html"' in (tmp_path / "demo" / "index.html").read_text()
    with pytest.raises(OlearmError, match="same file names"):
        write_demo_outputs(tmp_path / "x", [items[0], ("S1_T1", items[1][1], items[1][2])])
    with pytest.raises(OlearmError, match="no estimates"):
        write_demo_outputs(tmp_path / "x", [("a", items[0][1], {})])


def test_ghost_beside_the_estimate_keeps_its_thorax() -> None:
    v = ArmViewer(ghost_offset_m=(0.0, 0.6, 0.0))
    v.show(np.zeros(7), np.zeros(7))
    T = _column_major(v.scene.node("/meshcat/truth")["transform"])
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.6, 0.0])
    assert v.scene.node("/meshcat/truth/visuals/thorax_0")["properties"] == []


def test_import_is_lazy_and_every_public_name_resolves() -> None:
    import subprocess
    import sys

    import olearm.viz

    missing = [n for n in olearm.viz.__all__ if getattr(olearm.viz, n, None) is None]
    assert not missing
    code = "import sys, olearm.viz\nassert not {'meshcat', 'matplotlib'} & set(sys.modules)\n"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr


def test_changed_pixels_and_find_chromium(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from PIL import Image

    from olearm.viz.browser import changed_pixels, find_chromium

    a = np.zeros((10, 20, 3), np.uint8)
    b = a.copy()
    b[2:4, 5:8] = 200  # 6 pixels clearly different
    b[5, 5] = 10  # within the tolerance
    Image.fromarray(a).save(tmp_path / "a.png")
    Image.fromarray(b).save(tmp_path / "b.png")
    Image.fromarray(a[:5]).save(tmp_path / "small.png")
    assert changed_pixels(tmp_path / "a.png", tmp_path / "b.png") == 6
    with pytest.raises(OlearmError, match="differ in size"):
        changed_pixels(tmp_path / "a.png", tmp_path / "small.png")
    monkeypatch.setenv("OLEARM_CHROMIUM", str(tmp_path / "a.png"))
    assert find_chromium() == str(tmp_path / "a.png")
