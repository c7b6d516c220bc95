"""Tests of the reworked real-motion pieces: thorax heading, humerus blend, ulnar carrying
angle (olearm.mocap.frames), batch IK (olearm.mocap.ik_batch), rest labels
(olearm.mocap.rest) and MocapTrial.rest storage."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from olearm.arm.spec import SEGMENTS
from olearm.errors import OlearmError
from olearm.mocap.frames import (
    R_lab_thorax_from_heading,
    blend_weight,
    humerus_forearm_plane_axis,
    lab_to_thorax,
    static_ulnar_carrying_angle,
    thorax_heading,
)
from olearm.mocap.ik import JOINT_LIMITS_DEG, fit_joint_angles, segment_rotations
from olearm.mocap.ik_batch import batch_ik
from olearm.mocap.markers import RigidCluster
from olearm.mocap.rest import detect_rest
from olearm.mocap.trial import MocapTrial, load_trial, load_trial_file, save_trial
from olearm.mocap.ue_adl import R_LAB_THORAX
from olearm.mocap.vicon import MarkerData

LO, HI = np.deg2rad(JOINT_LIMITS_DEG).T
FS = 100.0


def _markers(positions: dict[str, np.ndarray]) -> MarkerData:
    n = next(iter(positions.values())).shape[0]
    return MarkerData(FS, np.arange(1, n + 1), tuple(positions), positions, "S", "synthetic")


def _cluster_track(
    rng: np.random.Generator, prefix: str, rot: np.ndarray, origin: np.ndarray, noise: float
) -> dict[str, np.ndarray]:
    """Four markers rigid with a segment (rot (n, 3, 3), origin (n, 3)), offsets of zero mean."""
    local = rng.normal(0.0, 0.04, (4, 3))
    local -= local.mean(axis=0)
    return {
        f"{prefix}{k + 1}": origin
        + np.einsum("nij,j->ni", rot, local[k])
        + rng.normal(0.0, noise, origin.shape)
        for k in range(4)
    }


# --- thorax heading ------------------------------------------------------------------------


@pytest.mark.parametrize("heading_deg", [-120.0, -2.8, 0.0, 2.9, 35.0])
def test_thorax_heading_from_rotated_acromion_clusters(heading_deg: float) -> None:
    rng = np.random.default_rng(101)
    n, h = 50, np.deg2rad(heading_deg)
    R = R_lab_thorax_from_heading(h)
    centre = np.array([0.3, -0.2, 1.35])
    pos: dict[str, np.ndarray] = {}
    # right shoulder lower than the left (a tilted shoulder line must not change the heading)
    for prefix, side in (("RSHO", -1.0), ("LSHO", 1.0)):
        c = centre + R @ np.array([0.01, side * 0.15, 0.02 * side])
        orient = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
        pos |= _cluster_track(
            rng, prefix, np.broadcast_to(orient, (n, 3, 3)), np.tile(c, (n, 1)), 5e-4
        )
    got = thorax_heading(_markers(pos))
    assert np.rad2deg(got) == pytest.approx(heading_deg, abs=0.05)
    # the heading's thorax frame: x the facing direction, z up, right-handed
    Rg = R_lab_thorax_from_heading(got)
    np.testing.assert_allclose(Rg.T @ Rg, np.eye(3), atol=1e-12)
    assert np.linalg.det(Rg) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(Rg[:, 0], [-np.sin(h), np.cos(h), 0.0], atol=1e-3)
    # a point on the left acromion line is on the thorax +y side
    left = lab_to_thorax(Rg, pts=np.nanmean(pos["LSHO1"], axis=0)[None], origin=centre)
    assert left[0, 1] > 0.05


def test_heading_zero_is_the_fixed_lab_frame_and_errors() -> None:
    np.testing.assert_allclose(R_lab_thorax_from_heading(0.0), R_LAB_THORAX, atol=1e-15)
    rng = np.random.default_rng(102)
    rot = np.broadcast_to(np.eye(3), (5, 3, 3))
    only_right = _cluster_track(rng, "RSHO", rot, np.zeros((5, 3)), 0.0)
    with pytest.raises(OlearmError, match="acromion"):
        thorax_heading(_markers(only_right))
    both_same = only_right | {f"LSHO{k}": v for k, v in enumerate(only_right.values(), 1)}
    with pytest.raises(OlearmError, match="shoulder line"):
        thorax_heading(_markers(both_same))


# --- humerus blend -------------------------------------------------------------------------


def test_blend_weight_endpoints_and_monotone() -> None:
    lo, hi = 40.0, 70.0
    assert blend_weight(np.array([lo]), lo, hi)[0] == 0.0
    assert blend_weight(np.array([hi]), lo, hi)[0] == 1.0
    assert blend_weight(np.array([55.0]), lo, hi)[0] == pytest.approx(0.5, abs=1e-12)
    rng = np.random.default_rng(103)
    below = rng.uniform(-10.0, lo, 50)
    above = rng.uniform(hi, 180.0, 50)
    np.testing.assert_array_equal(blend_weight(below, lo, hi), 0.0)
    np.testing.assert_array_equal(blend_weight(above, lo, hi), 1.0)
    grid = np.sort(rng.uniform(lo - 5, hi + 5, 2000))
    w = blend_weight(grid, lo, hi)
    assert np.all(np.diff(w) >= 0.0) and np.all((w >= 0) & (w <= 1))
    inside = (grid > lo + 0.5) & (grid < hi - 0.5)
    assert np.all(np.diff(w[inside]) > 0.0)  # strictly increasing inside the window
    # C1: the slope vanishes at both ends (no kink in the humerus rotation)
    eps = 1e-4
    assert blend_weight(np.array([lo + eps]), lo, hi)[0] / eps < 1e-4
    assert (1.0 - blend_weight(np.array([hi - eps]), lo, hi)[0]) / eps < 1e-4


def test_forearm_plane_axis_reproduces_the_model_flexion_axis() -> None:
    """On a model arm with carrying angle c, option 2 corrected by c gives the humerus' y."""
    rng = np.random.default_rng(104)
    c = np.deg2rad(12.0)
    q = rng.uniform(LO + 0.1, HI - 0.1, (40, 7))
    q[:, 3] = rng.uniform(np.deg2rad(30), np.deg2rad(140), 40)  # flexed enough
    rot = segment_rotations(q, c)
    z_h = rot["upper_arm"][:, :, 2]
    d = -rot["forearm"][:, :, 2]  # elbow -> wrist on the model's forearm axis
    np.testing.assert_allclose(
        humerus_forearm_plane_axis(z_h, d, c), rot["upper_arm"][:, :, 1], atol=1e-12
    )
    # uncorrected (ISB, c = 0) is off by about atan(tan c / sin(flexion)) about the long axis
    y0 = humerus_forearm_plane_axis(z_h, d, 0.0)
    off = np.arccos(np.clip(np.einsum("ni,ni->n", y0, rot["upper_arm"][:, :, 1]), -1, 1))
    np.testing.assert_allclose(off, np.arctan(np.tan(c) / np.sin(q[:, 3])), atol=1e-9)


# --- ulnar carrying angle of the static trial ---------------------------------------------


@pytest.mark.parametrize("carry_deg", [-4.0, 3.7, 10.0, 16.4])
def test_static_ulnar_carrying_angle_known(carry_deg: float) -> None:
    """A model arm (chain with carrying angle c) whose ulnar styloid lies on the forearm axis."""
    rng = np.random.default_rng(105)
    n, c = 30, np.deg2rad(carry_deg)
    q = np.deg2rad([80.0, 75.0, -40.0, 20.0, -10.0, 5.0, 0.0])
    rot = segment_rotations(q, c)
    body = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()  # any lab frame
    R = {s: body @ r for s, r in rot.items()}
    gh = np.array([0.1, 0.4, 1.3])
    ejc = gh - 0.28 * R["upper_arm"][:, 2]
    spu = ejc - 0.24 * R["forearm"][:, 2]
    spr = spu + 0.05 * R["forearm"][:, 0]
    points = {
        "RLEP": ejc - 0.03 * R["upper_arm"][:, 1],
        "RMEP": ejc + 0.03 * R["upper_arm"][:, 1],
        "RSPU": spu,
        "RSPR": spr,
    }
    seg_origin = {"RUAR": gh - 0.12 * R["upper_arm"][:, 2], "RLAR": ejc - 0.13 * R["forearm"][:, 2]}
    seg_origin["RHAN"] = spu + 0.05 * R["hand"][:, 0] - 0.05 * R["hand"][:, 2]
    seg_rot = {"RUAR": R["upper_arm"], "RLAR": R["forearm"], "RHAN": R["hand"]}
    pos = {k: np.tile(v, (n, 1)) + rng.normal(0, 1e-5, (n, 3)) for k, v in points.items()}
    for cl, o in seg_origin.items():
        pos |= _cluster_track(
            rng, cl, np.broadcast_to(seg_rot[cl], (n, 3, 3)), np.tile(o, (n, 1)), 1e-5
        )
    static = _markers(pos)
    clusters = {
        cl: RigidCluster.from_markers(
            [f"{cl}{k}" for k in range(1, 5)], static.stack([f"{cl}{k}" for k in range(1, 5)])
        )
        for cl in seg_rot
    }
    poses = {cl: clusters[cl].pose(static.stack(list(clusters[cl].names))) for cl in clusters}
    lm = {
        f"{m}/{cl}": clusters[cl].to_local(poses[cl][0], poses[cl][1], static.marker(m))
        for m, cls in (
            ("RLEP", ("RUAR",)),
            ("RMEP", ("RUAR",)),
            ("RSPR", ("RHAN", "RLAR")),
            ("RSPU", ("RHAN", "RLAR")),
        )
        for cl in cls
    }
    gh_u = clusters["RUAR"].to_local(poses["RUAR"][0], poses["RUAR"][1], np.tile(gh, (n, 1)))
    got = static_ulnar_carrying_angle(static, clusters, lm, gh_u)
    assert np.rad2deg(got) == pytest.approx(carry_deg, abs=0.01)


# --- batch IK ------------------------------------------------------------------------------


def test_batch_ik_equals_per_frame_fit_on_random_frames() -> None:
    rng = np.random.default_rng(106)
    n, c = 40, np.deg2rad(10.0)
    m = np.deg2rad(8.0)
    q_true = rng.uniform(LO + m, HI - m, (n, 7))
    q_true[:, 1] = rng.uniform(np.deg2rad(20), np.deg2rad(140), n)
    noisy = {
        s: np.einsum(
            "nij,njk->nik", r, Rotation.from_rotvec(rng.normal(0, 0.02, (n, 3))).as_matrix()
        )
        for s, r in segment_rotations(q_true, c).items()
    }
    noisy["forearm"][5] = np.nan
    q_b, res_b = batch_ik(noisy, c)
    assert np.isnan(q_b[5]).all() and np.isnan(res_b[5]).all()
    for i in range(n):  # each frame on its own: the same Euler start as the batch
        if i == 5:
            continue
        q_i, res_i = fit_joint_angles({s: r[i : i + 1] for s, r in noisy.items()}, carrying_angle=c)
        np.testing.assert_allclose(q_b[i], q_i[0], atol=np.deg2rad(1e-4))
        np.testing.assert_allclose(res_b[i], res_i[0], atol=1e-4)
    assert 0.3 < np.nanmean(res_b) < 3.0  # the noise is there, and fitted, not reproduced
    # weights: the upper arm first fits the humerus almost exactly
    _, res_w = batch_ik(noisy, c, weights=(10.0, 1.0, 1.0))
    assert np.nanmean(res_w[:, 0]) < 0.3 * np.nanmean(res_b[:, 0])
    with pytest.raises(OlearmError, match="lacks"):
        batch_ik({"upper_arm": noisy["upper_arm"]})


def test_batch_ik_recovers_exact_frames_and_holds_bounds() -> None:
    rng = np.random.default_rng(107)
    q_true = rng.uniform(LO + 0.1, HI - 0.1, (25, 7))
    q_true[:, 1] = rng.uniform(0.3, 2.5, 25)
    q, res = batch_ik(segment_rotations(q_true, 0.15), 0.15)
    np.testing.assert_allclose(q, q_true, atol=1e-7)
    assert res.max() < 1e-5
    beyond = q_true[:1].copy()
    beyond[0, 3] = np.deg2rad(170.0)  # elbow past its limit
    q_b, res_b = batch_ik({k: v[None] for k, v in segment_rotations(beyond[0]).items()})
    assert q_b[0, 3] == pytest.approx(HI[3], abs=1e-8)  # held 1e-9 inside the bound
    assert np.all((q_b >= LO - 1e-12) & (q_b <= HI + 1e-12)) and res_b[0, 1] > 5.0


# --- rest labels ---------------------------------------------------------------------------


def _min_jerk(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _track(
    rng: np.random.Generator, segments: list[tuple[str, int]]
) -> tuple[np.ndarray, np.ndarray]:
    """Hand positions and orientations: 'still', 'move' (0.3 m and 57° in min-jerk) or
    'shift' (the hand settling: 10 mm, no turn)."""
    p, ang = [np.zeros(3)], [np.zeros(3)]
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for kind, n in segments:
        s = _min_jerk(n)[:, None] if kind != "still" else np.zeros((n, 1))
        dist, turn = {"still": (0.0, 0.0), "move": (0.3, 1.0), "shift": (0.01, 0.0)}[kind]
        p += list(p[-1] + s * dist * np.array([0.6, 0.8, 0.0]))
        ang += list(ang[-1] + s * turn * axis)
    pos = np.asarray(p[1:]) + rng.normal(0, 2e-4, (len(p) - 1, 3))
    rv = np.asarray(ang[1:]) + rng.normal(0, np.deg2rad(0.2), (len(ang) - 1, 3))
    return pos, Rotation.from_rotvec(rv).as_matrix()


def test_detect_rest_on_a_still_moving_still_track() -> None:
    rng = np.random.default_rng(108)
    p, R = _track(
        rng,
        [("still", 60), ("shift", 12), ("still", 60), ("move", 150), ("still", 20),
         ("move", 150), ("still", 150)],
    )  # fmt: skip
    rest = detect_rest(p, R, FS)
    assert rest.shape == (602,) and rest.dtype == bool
    assert rest[:50].all()  # start rest
    assert not rest[57:75].any()  # the hand settling (12 frames): not still, not the task
    assert rest[80:130].all()  # still again after it, before the task
    assert not rest[160:420].any()  # the movement, its 20-frame pause included
    assert rest[480:].all()  # end rest
    assert 0.3 < rest.mean() < 0.5


def test_detect_rest_without_rest() -> None:
    rng = np.random.default_rng(109)
    p, R = _track(rng, [("move", 200), ("move", 200)])
    assert not detect_rest(p, R, FS)[30:370].any()
    p_still, R_still = _track(rng, [("still", 300)])
    assert not detect_rest(p_still, R_still, FS).any()  # no movement: no start or end rest
    assert not detect_rest(p[:20], R[:20], FS).any()


# --- MocapTrial.rest storage ---------------------------------------------------------------


def test_rest_survives_save_and_load(tmp_path: Path) -> None:
    rng = np.random.default_rng(110)
    tr = load_trial("ADL001FR1")
    mask = np.asarray(rng.random(tr.t.shape[0]) < 0.4, dtype=bool)
    tr2 = replace(tr, rest=mask)
    save_trial(tr2, tmp_path / "x.npz")
    back = load_trial_file(tmp_path / "x.npz")
    assert back.rest is not None and back.rest.dtype == bool
    np.testing.assert_array_equal(back.rest, mask)
    # a file written before rest labels existed loads with no rest
    with np.load(tmp_path / "x.npz") as z:
        old = {k: z[k] for k in z.files if k != "rest"}
    np.savez_compressed(tmp_path / "old.npz", **old)
    assert not np.any(load_trial_file(tmp_path / "old.npz").rest)
    bare = MocapTrial(
        "x", FS, tr.t, tr.q, tr.qd, tr.qdd, tr.R_thorax_segment, tr.p_thorax_sensor,
        tr.a_thorax_sensor, tr.gh_centre, tr.lengths, tr.ik_residual_deg, tr.cutoff_hz,
    )  # fmt: skip
    assert bare.rest is not None and bare.rest.shape == tr.t.shape and not bare.rest.any()
    assert set(SEGMENTS) == set(back.R_thorax_segment)
