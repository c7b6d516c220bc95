"""Eq. 5 and Table I against an independent product of elementary transforms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from olearm import OlearmError
from olearm.arm.dh import DHRow, dh_urdf_string, table_i, transform
from olearm.arm.model import ArmModel


def _rot_z(t: float) -> np.ndarray:
    T = np.eye(4)
    T[:2, :2] = [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]
    return T


def _rot_x(a: float) -> np.ndarray:
    T = np.eye(4)
    T[1:3, 1:3] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return T


def _trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


angles = st.floats(-np.pi, np.pi, allow_nan=False)
lengths = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(angles, angles, lengths, lengths)
def test_eq5_is_rotz_transz_transx_rotx(theta: float, alpha: float, d: float, a: float) -> None:
    expected = _rot_z(theta) @ _trans(0, 0, d) @ _trans(a, 0, 0) @ _rot_x(alpha)
    np.testing.assert_allclose(transform(theta, alpha, d, a), expected, atol=1e-12)


def test_table_i_as_printed() -> None:
    rows = table_i(d3=0.01, a3=0.3, d4=0.02, a4=0.25)
    assert [r.name for r in rows] == [f"theta{i}" for i in range(1, 8)]
    np.testing.assert_allclose(np.rad2deg([r.alpha for r in rows]), [90, -90, 90, 0, 90, -90, -90])
    assert [r.d for r in rows] == [0, 0, 0, 0.01, 0.02, 0, 0]
    assert [r.a for r in rows] == [0, 0, 0, 0.3, 0.25, 0, 0]
    # the first three axes meet in one point: all three rotations sit at the shoulder
    T = np.eye(4)
    for r, th in zip(rows[:3], (0.3, -0.7, 1.1), strict=True):
        T = T @ r.transform(th)
    np.testing.assert_allclose(T[:3, 3], 0.0, atol=1e-15)


def test_from_dh_frames_are_products_of_rows() -> None:
    rows = table_i(0.01, 0.3, 0.02, 0.25)
    model = ArmModel.from_dh(rows)
    assert model.joint_names == tuple(r.name for r in rows)
    rng = np.random.default_rng(11)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 7)
        T = np.eye(4)
        for k, (r, th) in enumerate(zip(rows, q, strict=True)):
            T = T @ (_rot_z(th) @ _trans(0, 0, r.d) @ _trans(r.a, 0, 0) @ _rot_x(r.alpha))
            np.testing.assert_allclose(model.frame_placement(q, f"dh{k}"), T, atol=1e-12)


def test_any_dh_table_with_offsets() -> None:
    rows = [DHRow("j1", 0.3, 0.1, 0.2, theta_offset=0.5), DHRow("j2", -1.0, 0.0, 0.4)]
    model = ArmModel.from_dh(rows)
    q = np.array([0.2, -0.4])
    expected = rows[0].transform(0.2) @ rows[1].transform(-0.4)
    np.testing.assert_allclose(model.frame_placement(q, "dh1"), expected, atol=1e-12)


def test_bad_tables() -> None:
    with pytest.raises(OlearmError, match="empty"):
        dh_urdf_string([])
    with pytest.raises(OlearmError, match="non-finite"):
        dh_urdf_string([DHRow("j", np.nan, 0, 0)])
    with pytest.raises(OlearmError, match="expected DHRow"):
        dh_urdf_string([(0, 0, 0)])  # type: ignore[list-item]
