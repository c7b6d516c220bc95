"""Tests of olearm.mocap: Vicon CSV reader, gaps, rigid clusters, joint centres, filters."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from olearm.errors import FormatError, OlearmError, ShapeError, UnknownNameError
from olearm.mocap.markers import (
    RigidCluster,
    differentiate,
    fill_gaps,
    fill_marker_gaps,
    find_gaps,
    functional_joint_centre,
    lowpass,
    reconstruct,
)
from olearm.mocap.vicon import MarkerData, read_vicon_csv

RAW = Path(__file__).parents[1] / "data" / "ue_adl_raw"
EXCERPT = RAW / "ADL001DR1_excerpt.csv"
STATIC = RAW / "ADL001_static.csv"


def _write_csv(path: Path, names: list[str], frames: np.ndarray, pos_mm: np.ndarray) -> None:
    """Vicon-style CSV of positions ``(n, k, 3)`` in mm, NaN written as empty cells."""
    head = [
        "Trajectories",
        "100",
        ",," + ",".join(f"S:{n},," for n in names),
        "Frame,Sub Frame," + ",".join("X,Y,Z" for _ in names),
        ",," + ",".join("mm,mm,mm" for _ in names),
    ]
    rows = [
        f"{f},0," + ",".join("" if np.isnan(v) else repr(float(v)) for v in p.reshape(-1))
        for f, p in zip(frames, pos_mm, strict=True)
    ]
    path.write_text("\n".join(head + rows) + "\n\n")


def test_read_excerpt() -> None:
    d = read_vicon_csv(EXCERPT)
    assert d.rate_hz == 100.0
    assert d.n_frames == 100
    assert d.frames[0] == 151 and np.all(np.diff(d.frames) == 1)
    assert d.subject == "ADL001"
    assert len(d.names) == 49 and d.names[:2] == ("RSHO1", "RSHO2")
    first = EXCERPT.read_text().split("\n")[5].split(",")
    np.testing.assert_allclose(d.marker("RSHO1")[0], np.array(first[2:5], float) / 1e3, rtol=1e-15)
    assert np.isnan(d.marker("RGTH")).all()
    assert np.isfinite(d.stack(["RUAR1", "RUAR2"])).all()
    with pytest.raises(UnknownNameError, match="NOPE"):
        d.marker("NOPE")


def test_read_static_has_landmarks() -> None:
    s = read_vicon_csv(STATIC)
    assert s.n_frames == 41
    for m in ("RGTH", "RLEP", "RMEP", "RSPR", "RSPU"):
        assert np.isfinite(s.marker(m)).all()
    assert 0.05 < np.linalg.norm(s.marker("RLEP") - s.marker("RMEP"), axis=1).mean() < 0.12


def test_round_trip_with_gaps(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    pos = rng.uniform(-1000, 1000, size=(30, 3, 3))
    pos[rng.random((30, 3)) < 0.2] = np.nan
    _write_csv(tmp_path / "t.csv", ["A", "B", "C"], np.arange(5, 35), pos)
    d = read_vicon_csv(tmp_path / "t.csv")
    assert d.names == ("A", "B", "C") and d.subject == "S"
    np.testing.assert_allclose(d.stack(d.names), pos / 1e3, rtol=1e-15, atol=0)


def _corrupt(tmp_path: Path, line: int, old: str, new: str) -> Path:
    lines = EXCERPT.read_text().split("\n")
    assert old in lines[line - 1]
    lines[line - 1] = lines[line - 1].replace(old, new, 1)
    out = tmp_path / "bad.csv"
    out.write_text("\n".join(lines))
    return out


@pytest.mark.parametrize(
    ("line", "old", "new", "field", "match"),
    [
        (1, "Trajectories", "Devices", "section", "Trajectories"),
        (2, "100", "fast", "rate", "not a number"),
        (2, "100", "-100", "rate", "bad rate"),
        (3, "ADL001:RSHO2,,", "ADL001:RSHO1,,", None, "duplicate"),
        (4, "Sub Frame", "SubFrame", "Sub Frame", "expected column"),
        (4, "X,Y,Z,X,Y,Z", "X,Y,Z,X,Z,Y", "RSHO2.Y", "expected column"),
        (5, ",,mm,", ",,inch,", "RSHO1.X", "unknown unit"),
        (8, "153,0,", "153,0,abc", "RSHO1.X", "not a number"),
        (8, "153,0,", "x153,0,", "Frame", "frame number"),
        (8, "153,0,", "150,0,", "Frame", "does not follow"),
        (8, "153,0,", "153,0,nan,", None, "columns"),
    ],
)
def test_malformed(
    tmp_path: Path, line: int, old: str, new: str, field: str | None, match: str
) -> None:
    with pytest.raises(FormatError, match=match) as err:
        read_vicon_csv(_corrupt(tmp_path, line, old, new))
    assert err.value.line == line
    assert err.value.field == field


def test_malformed_cells(tmp_path: Path) -> None:
    lines = EXCERPT.read_text().split("\n")
    cells = lines[9].split(",")
    cells[6] = "1e999"
    lines[9] = ",".join(cells)
    (tmp_path / "inf.csv").write_text("\n".join(lines))
    with pytest.raises(FormatError, match="non-finite") as err:
        read_vicon_csv(tmp_path / "inf.csv")
    assert (err.value.line, err.value.field) == (10, "RSHO2.Y")
    cells[6], cells[7] = "1.0", ""
    lines[9] = ",".join(cells)
    (tmp_path / "partial.csv").write_text("\n".join(lines))
    with pytest.raises(FormatError, match="partial") as err:
        read_vicon_csv(tmp_path / "partial.csv")
    assert (err.value.line, err.value.field) == (10, "RSHO2.Z")
    (tmp_path / "short.csv").write_text("\n".join(lines[:3]))
    with pytest.raises(FormatError, match="header"):
        read_vicon_csv(tmp_path / "short.csv")
    (tmp_path / "empty.csv").write_text("\n".join(lines[:5]) + "\n")
    with pytest.raises(FormatError, match="no data rows"):
        read_vicon_csv(tmp_path / "empty.csv")
    with pytest.raises(FormatError, match="cannot read"):
        read_vicon_csv(tmp_path / "missing.csv")


def test_gaps() -> None:
    t = np.arange(200) / 100.0
    x = np.stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * 0.5 * t), t**2], axis=1)
    y = x.copy()
    y[0:3] = np.nan
    y[50:55, 1] = np.nan
    y[100:130] = np.nan
    assert find_gaps(y) == [(0, 3), (50, 55), (100, 130)]
    for method, tol in (("pchip", 1e-3), ("cubic", 1e-5)):
        filled, gaps = fill_gaps(y, max_gap=10, method=method, marker="M")
        assert [(g.start, g.stop, g.filled, g.length) for g in gaps] == [
            (0, 3, False, 3),
            (50, 55, True, 5),
            (100, 130, False, 30),
        ]
        assert gaps[0].marker == "M"
        np.testing.assert_allclose(filled[50:55], x[50:55], atol=tol)
        assert np.isnan(filled[0:3]).all() and np.isnan(filled[100:130]).all()
    with pytest.raises(OlearmError, match="method"):
        fill_gaps(y, 10, method="linear")
    with pytest.raises(OlearmError, match="max_gap"):
        fill_gaps(y, -1)


def test_fill_marker_gaps() -> None:
    t = np.arange(50) / 100.0
    a = np.stack([t, t**2, np.ones_like(t)], axis=1)
    b = a.copy()
    b[10:12] = np.nan
    data = MarkerData(100.0, np.arange(50), ("A", "B", "E"), {"A": a, "B": b, "E": a * np.nan})
    new, gaps = fill_marker_gaps(data, max_gap_frames=5)
    assert [(g.marker, g.start, g.filled) for g in gaps] == [("B", 10, True)]
    np.testing.assert_allclose(new.marker("B"), a, atol=1e-4)
    assert np.isnan(new.marker("E")).all()
    assert np.isnan(data.marker("B")[10]).all()


def _cluster_motion(
    rng: np.random.Generator, n: int, noise_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    local = rng.uniform(-0.05, 0.05, size=(4, 3))
    rot = Rotation.random(n, random_state=rng).as_matrix()
    org = rng.uniform(-1, 1, size=(n, 3))
    markers = np.einsum("nij,kj->nki", rot, local) + org[:, None]
    return local, rot, org, markers + rng.normal(0, noise_m, markers.shape)


def test_cluster_recovers_rigid_motion() -> None:
    rng = np.random.default_rng(2)
    _, rot, _, markers = _cluster_motion(rng, 200, 0.0)
    cl = RigidCluster.from_markers(list("abcd"), markers[:20])
    r_est, o_est, rms = cl.pose(markers)
    rel_true = np.einsum("nij,kj->nik", rot, rot[0])
    rel_est = np.einsum("nij,kj->nik", r_est, r_est[0])
    np.testing.assert_allclose(rel_est, rel_true, atol=1e-10)
    np.testing.assert_allclose(np.linalg.det(r_est), 1.0, atol=1e-12)
    assert rms.max() < 1e-12
    fit = np.einsum("nij,kj->nki", r_est, cl.local) + o_est[:, None]
    np.testing.assert_allclose(fit, markers, atol=1e-12)
    gappy = markers.copy()
    gappy[5, 2] = np.nan
    gappy[6, :2] = np.nan
    r_gap, _, rms_gap = cl.pose(gappy)
    np.testing.assert_allclose(r_gap[5], r_est[5], atol=1e-10)
    assert np.isnan(r_gap[6]).all() and np.isnan(rms_gap[6])


def test_cluster_with_noise_and_errors() -> None:
    rng = np.random.default_rng(3)
    _, rot, _, markers = _cluster_motion(rng, 300, 0.0005)
    cl = RigidCluster.from_markers(list("abcd"), markers[:30])
    r_est, _, rms = cl.pose(markers)
    rel_true = Rotation.from_matrix(np.einsum("nij,kj->nik", rot, rot[0]))
    rel_est = Rotation.from_matrix(np.einsum("nij,kj->nik", r_est, r_est[0]))
    err_deg = np.rad2deg((rel_true.inv() * rel_est).magnitude())
    assert err_deg.mean() < 2.0 and err_deg.max() < 5.0
    assert 0.0002 < np.median(rms) < 0.0008
    with pytest.raises(ShapeError):
        cl.pose(markers[:, :3])
    with pytest.raises(OlearmError, match="collinear"):
        line = np.tile(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], float), (3, 1, 1))
        RigidCluster.from_markers(list("abcd"), line)
    with pytest.raises(OlearmError, match="no frame"):
        RigidCluster.from_markers(list("abcd"), markers[:2] * np.nan)


def test_landmark_reconstruction() -> None:
    rng = np.random.default_rng(4)
    _, rot, org, markers = _cluster_motion(rng, 100, 0.0)
    landmark_true_local = np.array([0.03, -0.12, 0.02])
    landmark = reconstruct(rot, org, landmark_true_local)
    cl = RigidCluster.from_markers(list("abcd"), markers[:10])
    r_est, o_est, _ = cl.pose(markers)
    static_points = landmark[:10].copy()
    static_points[3] = np.nan
    loc = cl.to_local(r_est[:10], o_est[:10], static_points)
    np.testing.assert_allclose(reconstruct(r_est, o_est, loc), landmark, atol=1e-12)
    with pytest.raises(OlearmError, match="no frame"):
        cl.to_local(r_est[:2], o_est[:2], landmark[:2] * np.nan)


def test_functional_joint_centre() -> None:
    rng = np.random.default_rng(5)
    n = 400
    centre = np.array([0.1, 0.2, 0.3])
    rot_a = Rotation.from_rotvec(0.05 * rng.normal(size=(n, 3))).as_matrix()
    c_a_true, c_b_true = np.array([0.0, 0.04, -0.05]), np.array([-0.03, -0.12, -0.07])
    org_a = centre - np.einsum("nij,j->ni", rot_a, c_a_true)
    t = np.linspace(0, 4 * np.pi, n)
    rot_b = Rotation.from_rotvec(np.stack([t / 8, np.sin(t), 0.6 * np.cos(t)], 1)).as_matrix()
    org_b = centre - np.einsum("nij,j->ni", rot_b, c_b_true)
    org_b = org_b + rng.normal(0, 0.0005, org_b.shape)
    c_a, c_b, dist = functional_joint_centre(rot_a, org_a, rot_b, org_b)
    assert np.linalg.norm(c_a - c_a_true) < 0.002
    assert np.linalg.norm(c_b - c_b_true) < 0.002
    assert dist.mean() < 0.002
    with pytest.raises(OlearmError, match=">= 10 frames"):
        functional_joint_centre(rot_a[:5], org_a[:5], rot_b[:5], org_b[:5])
    fixed = np.repeat(rot_b[:1], n, axis=0)
    with pytest.raises(OlearmError, match="too little"):
        functional_joint_centre(fixed, org_a, fixed, org_b)


def test_acceleration_of_circular_motion() -> None:
    fs, r, f = 100.0, 0.3, 0.5
    w = 2 * np.pi * f
    t = np.arange(0, 6, 1 / fs)
    p = r * np.stack([np.cos(w * t), np.sin(w * t), np.zeros_like(t)], axis=1)
    rng = np.random.default_rng(6)
    noisy = p + rng.normal(0, 0.0002, p.shape)
    a = differentiate(differentiate(lowpass(noisy, fs, 6.0), fs), fs)
    inner = slice(100, -100)
    expected = -(w**2) * p
    assert np.abs(a[inner] - expected[inner]).max() < 0.1 * r * w**2
    exact = differentiate(differentiate(p, fs), fs)
    np.testing.assert_allclose(exact[inner], expected[inner], atol=2e-3 * r * w**2)
    raw = differentiate(differentiate(noisy, fs), fs)
    assert np.abs(raw - expected).std() > 5 * np.abs(a[inner] - expected[inner]).std()
    with pytest.raises(OlearmError, match="finite"):
        lowpass(np.full((50, 3), np.nan), fs, 6.0)
    with pytest.raises(OlearmError, match="cutoff"):
        lowpass(p, fs, 60.0)
    with pytest.raises(OlearmError, match="too short"):
        lowpass(p[:10], fs, 6.0)
