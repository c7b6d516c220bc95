"""Tests of olearm.mocap.ue_adl: joint chain, IK, shipped UE_ADL data, raw processing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from olearm.arm.anthropometry import SegmentLengths
from olearm.arm.spec import JOINT_NAMES, SEGMENTS
from olearm.errors import OlearmError, ShapeError, UnknownNameError
from olearm.mocap.ik import JOINT_LIMITS_DEG, fit_joint_angles, segment_rotations, sensor_points
from olearm.mocap.markers import differentiate, lowpass
from olearm.mocap.trial import MocapTrial, available_trials, load_trial, save_trial
from olearm.mocap.ue_adl import R_LAB_THORAX, process_trial, read_adlinfo

RAW = Path(__file__).parents[1] / "data" / "ue_adl_raw"
SHARED = Path("/work/shared/data/ue_adl")
TRIALS = ("ADL001AR1", "ADL001CR1", "ADL001DR1", "ADL001FR1", "ADL002DR1")
LO, HI = np.deg2rad(JOINT_LIMITS_DEG).T


def _rot(axis: ArrayLike, angle: float) -> np.ndarray:
    return Rotation.from_rotvec(np.asarray(axis, float) * angle).as_matrix()


def _chain_by_hand(q: np.ndarray) -> dict[str, np.ndarray]:
    x, y, z = np.eye(3)
    hum = _rot(z, q[0]) @ _rot(-x, q[1]) @ _rot(z, q[2])
    fore = hum @ _rot(-y, q[3]) @ _rot(z, q[4])
    return {"upper_arm": hum, "forearm": fore, "hand": fore @ _rot(x, q[5]) @ _rot(y, q[6])}


def _random_q(rng: np.random.Generator, n: int, margin_deg: float = 5.0) -> np.ndarray:
    m = np.deg2rad(margin_deg)
    q = rng.uniform(LO + m, HI - m, size=(n, 7))
    q[:, 1] = rng.uniform(np.deg2rad(20), np.deg2rad(160), size=n)
    return q


def _angle_err(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(np.einsum("...ji,...jk->...ik", a, b)).magnitude()


def test_segment_rotations_match_chain() -> None:
    rng = np.random.default_rng(10)
    q = _random_q(rng, 20)
    batch = segment_rotations(q)
    for i in range(20):
        single = segment_rotations(q[i])
        for s, r in _chain_by_hand(q[i]).items():
            np.testing.assert_allclose(batch[s][i], r, atol=1e-12)
            np.testing.assert_allclose(single[s], r, atol=1e-12)
    assert all(np.allclose(r, np.eye(3)) for r in segment_rotations(np.zeros(7)).values())
    with pytest.raises(ShapeError):
        segment_rotations(np.zeros(6))


def test_joint_signs() -> None:
    distal = np.array([0.0, 0.0, -1.0])
    q = np.zeros(7)

    def seg(s: str, k: int, deg: float) -> np.ndarray:
        qq = q.copy()
        qq[k] = np.deg2rad(deg)
        return segment_rotations(qq)[s]

    np.testing.assert_allclose(seg("upper_arm", 1, 90) @ distal, [0, -1, 0], atol=1e-12)
    qq = np.deg2rad([90, 90, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(segment_rotations(qq)["upper_arm"] @ distal, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(seg("forearm", 3, 90) @ distal, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(seg("forearm", 4, 90) @ [0, 1, 0], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(seg("hand", 5, 90) @ distal, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(seg("hand", 6, 90) @ distal, [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(R_LAB_THORAX.T @ [0, 1, 0], [1, 0, 0])
    np.testing.assert_allclose(R_LAB_THORAX.T @ [1, 0, 0], [0, -1, 0])
    pts = sensor_points(0.3, 0.25)
    np.testing.assert_allclose(pts["upper_arm"], [0, -0.045, -0.18])
    np.testing.assert_allclose(pts["forearm"], [0, -0.035, -0.175])
    np.testing.assert_allclose(pts["hand"], [0, -0.02, -0.04])


def test_ik_recovers_smooth_trajectory() -> None:
    rng = np.random.default_rng(11)
    ends = _random_q(rng, 2, margin_deg=10)
    s = np.linspace(0, 1, 40)[:, None]
    q_true = ends[0] + (ends[1] - ends[0]) * (3 * s**2 - 2 * s**3)
    q, resid = fit_joint_angles(segment_rotations(q_true))
    assert np.abs(q - q_true).max() < 1e-6
    assert resid.max() < 1e-4


def test_ik_recovers_independent_random_frames() -> None:
    rng = np.random.default_rng(12)
    for q_true in _random_q(rng, 15):
        q, _ = fit_joint_angles({k: v[None] for k, v in segment_rotations(q_true).items()})
        assert np.abs(q[0] - q_true).max() < 1e-6


def test_ik_near_gimbal_lock() -> None:
    rng = np.random.default_rng(13)
    q_true = _random_q(rng, 10)
    q_true[:, 1] = rng.uniform(-1e-4, 1e-4, 10)
    q_true[:, 0] = rng.uniform(0.0, 1.0, 10)
    q_true[:, 2] = rng.uniform(-1.0, 0.5, 10)
    meas = segment_rotations(q_true)
    q, resid = fit_joint_angles(meas)
    fit = segment_rotations(q)
    for s in SEGMENTS:
        assert _angle_err(fit[s], meas[s]).max() < 1e-6
    assert resid.max() < 1e-4
    assert np.all((q >= LO - 1e-12) & (q <= HI + 1e-12))


def test_ik_noise_bounds_and_gaps() -> None:
    rng = np.random.default_rng(14)
    q_true = _random_q(rng, 1, margin_deg=10).repeat(20, axis=0)
    noise = np.deg2rad(2.0)
    meas = {
        s: Rotation.from_rotvec(rng.normal(0, noise / np.sqrt(3), (20, 3))).as_matrix() @ r
        for s, r in segment_rotations(q_true).items()
    }
    meas["hand"][7] = np.nan
    q, resid = fit_joint_angles(meas)
    assert np.isnan(q[7]).all() and np.isnan(resid[7]).all()
    ok = np.arange(20) != 7
    assert 0.3 < np.nanmean(resid) < 3.0
    assert np.abs(q[ok] - q_true[ok]).max() < np.deg2rad(8)
    beyond = q_true[:1].copy()
    beyond[0, 3] = np.deg2rad(170)
    q_b, resid_b = fit_joint_angles({k: v[None] for k, v in segment_rotations(beyond[0]).items()})
    assert q_b[0, 3] == pytest.approx(HI[3], abs=1e-9)
    assert resid_b[0, 1] > 5
    with pytest.raises(OlearmError, match="lacks"):
        fit_joint_angles({"upper_arm": meas["upper_arm"]})
    with pytest.raises(ShapeError):
        fit_joint_angles({s: np.zeros((3, 3)) for s in SEGMENTS})
    with pytest.raises(ShapeError, match="hand"):
        fit_joint_angles({**meas, "hand": meas["hand"][:5]})
    with pytest.raises(ShapeError, match="q_init"):
        fit_joint_angles(meas, q_init=np.zeros(6))


def test_shipped_trials() -> None:
    assert available_trials() == TRIALS
    folder = Path(__file__).parents[2] / "olearm" / "data" / "ue_adl"
    assert sum(p.stat().st_size for p in folder.iterdir()) < 2e6
    assert "Mia Huang" in (folder / "README.md").read_text()
    assert "MIT License" in (folder / "LICENSE").read_text()
    for name in TRIALS:
        tr = load_trial(name)
        n = tr.t.shape[0]
        assert tr.name == name and tr.rate_hz == 100.0 and n > 300
        np.testing.assert_allclose(np.diff(tr.t), 0.01, atol=1e-12)
        for arr in (tr.q, tr.qd, tr.qdd):
            assert arr.shape == (n, 7) and np.isfinite(arr).all()
        assert np.all((tr.q >= LO - 1e-6) & (tr.q <= HI + 1e-6))
        for s in SEGMENTS:
            r = tr.R_thorax_segment[s]
            assert r.shape == (n, 3, 3)
            np.testing.assert_allclose(
                np.einsum("nji,njk->nik", r, r), np.broadcast_to(np.eye(3), r.shape), atol=1e-12
            )
            assert tr.p_thorax_sensor[s].shape == tr.a_thorax_sensor[s].shape == (n, 3)
            assert np.linalg.norm(tr.p_thorax_sensor[s], axis=1).max() < 0.8
            assert np.linalg.norm(tr.a_thorax_sensor[s], axis=1).max() < 20.0
        assert tr.gh_centre.shape == (n, 3)
        np.testing.assert_allclose(tr.gh_centre.mean(axis=0), 0.0, atol=1e-6)
        assert np.linalg.norm(tr.gh_centre, axis=1).max() < 0.06
        assert 0.2 < tr.lengths["upper_arm"] < 0.35 and 0.2 < tr.lengths["forearm"] < 0.3
        assert tr.ik_residual_deg.shape == (n, 3) and tr.ik_residual_deg.mean() < 10
        assert np.deg2rad(5.0) < tr.carrying_angle < np.deg2rad(15.0)  # fitted per subject
        model = segment_rotations(tr.q, tr.carrying_angle)
        for k, s in enumerate(SEGMENTS):
            err = np.rad2deg(_angle_err(model[s], tr.R_thorax_segment[s]))
            np.testing.assert_allclose(err, tr.ik_residual_deg[:, k], atol=1e-3)
        qd = differentiate(lowpass(tr.q, tr.rate_hz, tr.cutoff_hz), tr.rate_hz)
        np.testing.assert_allclose(tr.qd, qd, atol=1e-4)
        assert tr.cutoff_hz == 6.0
        # rest labels: the hand still on the table at the start and at the end, not between
        assert tr.rest is not None and tr.rest.dtype == bool and tr.rest.shape == (n,)
        assert tr.rest[:10].all() and tr.rest[-10:].all()
        edges = np.diff(np.concatenate([[0], (~tr.rest).astype(int), [0]]))
        moving = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
        assert 0.1 < tr.rest.mean() < 0.7 and moving.max() >= 100  # the task: >= 1 s
    drink = np.rad2deg(np.ptp(load_trial("ADL001DR1").q, axis=0))
    assert drink[JOINT_NAMES.index("elbow_flexion")] > 60
    comb = np.rad2deg(load_trial("ADL001CR1").q.max(axis=0))
    assert comb[JOINT_NAMES.index("shoulder_elevation")] > 80
    with pytest.raises(UnknownNameError, match="ADL009"):
        load_trial("ADL009DR1")


def test_save_load_round_trip(tmp_path: Path) -> None:
    from olearm.mocap.trial import _load_npz

    tr = load_trial("ADL001FR1")
    save_trial(tr, tmp_path / "x.npz", dtype=np.float64)
    back = _load_npz(tmp_path / "x.npz")
    assert isinstance(back, MocapTrial) and back.lengths == tr.lengths
    np.testing.assert_array_equal(back.q, tr.q)
    np.testing.assert_allclose(
        back.R_thorax_segment["hand"], tr.R_thorax_segment["hand"], atol=1e-15
    )


@pytest.mark.slow
def test_process_raw_excerpt() -> None:
    tr = process_trial(RAW / "ADL001DR1_excerpt.csv", RAW / "ADL001_static.csv")
    assert tr.name == "ADL001DR1_excerpt" and tr.q.shape == (100, 7)
    assert np.isfinite(tr.q).all() and np.isnan(tr.lengths["height"])
    shipped = load_trial("ADL001DR1")
    elbow = JOINT_NAMES.index("elbow_flexion")
    assert np.abs(tr.q[:, elbow] - shipped.q[150:250, elbow]).max() < np.deg2rad(4)
    assert tr.ik_residual_deg.mean() < 10


@pytest.mark.slow
@pytest.mark.skipif(not SHARED.is_dir(), reason="needs /work/shared/data/ue_adl")
def test_process_reproduces_shipped() -> None:
    """The shipped clip is process_trial's output with the calibration over all 20 raw trials
    of the subject (as tools/make_ue_adl_data.py makes it), up to float32 storage."""
    subj = SHARED / "ADL001"
    others = sorted(p for p in subj.glob("ADL001?R?.csv") if p.stem != "ADL001FR1")
    assert len(others) == 19
    tr = process_trial(
        subj / "ADL001FR1.csv",
        subj / "ADL001_static.csv",
        functional_csvs=others,
        adlinfo_xlsx=SHARED / "ADLinfo.xlsx",
    )
    shipped = load_trial("ADL001FR1")
    assert tr.lengths == pytest.approx(shipped.lengths, abs=1e-6)
    assert tr.carrying_angle == pytest.approx(shipped.carrying_angle, abs=1e-9)  # float64 kept
    assert tr.cutoff_hz == shipped.cutoff_hz == 6.0
    # float32 storage: |q| < 3 rad, |a| < 20 m/s² -> rounding < 2e-7 and < 1.2e-6
    np.testing.assert_allclose(tr.q, shipped.q, atol=1e-6)
    np.testing.assert_allclose(tr.ik_residual_deg, shipped.ik_residual_deg, atol=1e-5)
    for s in SEGMENTS:
        np.testing.assert_allclose(tr.a_thorax_sensor[s], shipped.a_thorax_sensor[s], atol=1e-5)
        np.testing.assert_allclose(tr.p_thorax_sensor[s], shipped.p_thorax_sensor[s], atol=1e-7)
    np.testing.assert_array_equal(tr.rest, shipped.rest)
    info = read_adlinfo(SHARED / "ADLinfo.xlsx")
    assert set(info) == {f"ADL{i:03d}" for i in range(1, 17)}
    assert info["ADL002"].forearm_m["R"] == pytest.approx(0.225)


def test_scipy_convention_matches_the_pinocchio_model() -> None:
    """olearm.mocap.ik (scipy, used to fit the real clips) and ArmModel agree."""
    from olearm.arm.model import ArmModel
    from olearm.arm.spec import JOINT_NAMES
    from olearm.mocap.ik import JOINT_LIMITS_DEG, segment_rotations

    arm = ArmModel.default()
    assert tuple(JOINT_NAMES) == arm.joint_names
    np.testing.assert_allclose(np.deg2rad(JOINT_LIMITS_DEG[:, 0]), arm.lower, atol=1e-12)
    np.testing.assert_allclose(np.deg2rad(JOINT_LIMITS_DEG[:, 1]), arm.upper, atol=1e-12)
    carried = ArmModel.default(lengths=SegmentLengths(carrying_angle=np.deg2rad(12.0)))
    rng = np.random.default_rng(41)
    for _ in range(10):
        q = rng.uniform(arm.lower, arm.upper)
        R = segment_rotations(q)
        Rc = segment_rotations(q, np.deg2rad(12.0))
        for seg in ("upper_arm", "forearm", "hand"):
            np.testing.assert_allclose(R[seg], arm.frame_placement(q, seg)[:3, :3], atol=1e-12)
            np.testing.assert_allclose(Rc[seg], carried.frame_placement(q, seg)[:3, :3], atol=1e-12)


@pytest.mark.slow
def test_carrying_angle_is_recovered_from_orientations() -> None:
    """A smooth motion made with a 9° carrying angle, 0.6° orientation noise: the fit finds it."""
    from olearm.mocap.ik import fit_carrying_angle, fit_joint_angles

    rng = np.random.default_rng(43)
    n = 200
    t = np.linspace(0.0, 4.0, n)[:, None]
    phase = 2 * np.pi * rng.uniform(0.2, 0.6, 7) * t + rng.uniform(0, 2 * np.pi, 7)
    q = (LO + HI) / 2 + (HI - LO) / 4 * np.sin(phase)
    R = segment_rotations(q, np.deg2rad(9.0))
    noise = {s: Rotation.from_rotvec(rng.normal(0, 0.01, (n, 3))).as_matrix() for s in R}
    noisy = {s: np.einsum("nij,njk->nik", r, noise[s]) for s, r in R.items()}
    c = fit_carrying_angle(noisy, every=2)
    assert abs(np.rad2deg(c) - 9.0) < 0.5
    _, with_c = fit_joint_angles(noisy, carrying_angle=c)
    _, without = fit_joint_angles(noisy)
    assert with_c.mean() < 0.5 * without.mean()
    with pytest.raises(OlearmError, match="no frame"):
        fit_carrying_angle({s: np.full((3, 3, 3), np.nan) for s in SEGMENTS})
