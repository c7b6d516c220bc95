"""Rotation algebra: the Kabsch / Wahba solution and the SO(3) Jacobians, against independent
constructions (scipy's rotations, finite differences)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from olearm.arm.rotations import (
    hat,
    left_jacobian_inverse,
    right_jacobian,
    rotation_from_correlation,
)


def test_hat_is_the_cross_product() -> None:
    rng = np.random.default_rng(0)
    v, w = rng.normal(size=(2, 3))
    np.testing.assert_allclose(hat(v) @ w, np.cross(v, w), atol=1e-15)


def test_the_best_rotation_recovers_a_known_one_from_noisy_points() -> None:
    rng = np.random.default_rng(1)
    R_true = Rotation.random(5, random_state=2).as_matrix()
    src = rng.normal(size=(20, 3))
    tgt = np.einsum("nij,kj->nki", R_true, src) + rng.normal(0, 1e-3, (5, 20, 3))
    R = rotation_from_correlation(np.einsum("nki,kj->nij", tgt, src))
    err = Rotation.from_matrix(np.einsum("nji,njk->nik", R, R_true)).magnitude()
    assert np.all(err < 1e-3)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_the_best_rotation_is_proper_where_a_reflection_fits_better() -> None:
    src = np.eye(3)
    tgt = np.diag([1.0, 1.0, -1.0])  # a mirror: the best proper rotation is still det +1
    R = rotation_from_correlation(tgt @ src.T)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_right_jacobian_against_finite_differences() -> None:
    rng = np.random.default_rng(3)
    for phi in (rng.normal(size=3), np.array([1e-10, 0.0, 0.0]), np.array([0.0, 2.5, 0.3])):
        J = right_jacobian(phi)
        eps = 1e-6
        R0 = Rotation.from_rotvec(phi)
        for k in range(3):
            d = np.zeros(3)
            d[k] = eps
            fd = (R0.inv() * Rotation.from_rotvec(phi + d)).as_rotvec() / eps
            np.testing.assert_allclose(J[:, k], fd, atol=1e-5)


def test_left_jacobian_inverse_against_finite_differences() -> None:
    rng = np.random.default_rng(4)
    phi = rng.normal(size=3)
    eps = 1e-6
    R0 = Rotation.from_rotvec(phi)
    Jl = np.empty((3, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        Jl[:, k] = (Rotation.from_rotvec(phi + d) * R0.inv()).as_rotvec() / eps
    np.testing.assert_allclose(left_jacobian_inverse(phi) @ Jl, np.eye(3), atol=1e-5)
