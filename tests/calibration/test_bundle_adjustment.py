"""The mounting refinement: Jacobians against finite differences, the structured solver
against a dense least-squares solve of the same problem."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from olearm.arm.model import ArmModel
from olearm.arm.spec import JOINTS
from olearm.calibration.bundle_adjustment import (
    HOLD_DIRECTION_SD_DEG,
    _blocks,
    _residual,
    bundle,
    gravity,
    gravity_jac,
)
from olearm.calibration.plans import POSES
from olearm.errors import OlearmError

ARM = ArmModel.default()
SIG = math.radians(HOLD_DIRECTION_SD_DEG)


def _problem(n: int, seed: int) -> tuple[np.ndarray, ...]:
    """n holds of library poses, each off by N(0, 3°); true mountings 2-4° off the initial
    ones; hold-mean gravity directions with 0.3° of noise."""
    rng = np.random.default_rng(seed)
    names = sorted(p for p in POSES if POSES[p].on_body)
    q_ref = np.array([POSES[names[i]].q for i in rng.choice(len(names), n)])
    lo, hi = np.array([j.lower for j in JOINTS]), np.array([j.upper for j in JOINTS])
    q_ref = np.clip(q_ref, lo + 0.1, hi - 0.1)
    q_sd = np.full(q_ref.shape, math.radians(3.0))
    q_act = q_ref + rng.normal(0.0, math.radians(3.0), q_ref.shape)
    R0 = Rotation.from_rotvec(rng.normal(0.0, 0.3, (3, 3))).as_matrix()
    R_true = R0 @ Rotation.from_rotvec(rng.normal(0.0, math.radians(3.0), (3, 3))).as_matrix()
    u = gravity(ARM, q_act)
    v = np.einsum("kji,nkj->nki", R_true, u)  # R_trueᵀ u
    v += rng.normal(0.0, math.radians(0.3), v.shape)
    v /= np.linalg.norm(v, axis=2, keepdims=True)
    return q_ref, q_sd, v, R0


def test_gravity_jacobian_matches_finite_differences() -> None:
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = np.array([rng.uniform(j.lower + 0.1, j.upper - 0.1) for j in JOINTS])
        u, du = gravity_jac(ARM, q)
        np.testing.assert_allclose(u, gravity(ARM, q[None])[0], atol=1e-12)
        h = 1e-6
        for c in range(q.size):
            e = np.zeros(q.size)
            e[c] = h
            fd = (gravity(ARM, (q + e)[None])[0] - gravity(ARM, (q - e)[None])[0]) / (2 * h)
            np.testing.assert_allclose(du[:, :, c], fd, atol=1e-8)


def test_bundle_jacobian_blocks_match_finite_differences() -> None:
    q_ref, _, v, R0 = _problem(6, seed=3)
    rng = np.random.default_rng(4)
    dg = rng.normal(0.0, 0.05, 9)
    dq = rng.normal(0.0, 0.05, q_ref.shape)
    d, A, B = _blocks(ARM, q_ref, v, R0, dg, dq)
    np.testing.assert_allclose(d, _residual(ARM, q_ref, v, R0, dg, dq), atol=1e-14)
    h = 1e-6
    for c in range(9):
        e = np.zeros(9)
        e[c] = h
        fd = _residual(ARM, q_ref, v, R0, dg + e, dq) - _residual(ARM, q_ref, v, R0, dg - e, dq)
        fd /= 2 * h
        k = c // 3  # only module k's rows move
        np.testing.assert_allclose(fd[:, k], A[:, k, :, c % 3], atol=1e-8)
        others = [m for m in range(3) if m != k]
        assert np.abs(fd[:, others]).max() < 1e-12
    for c in range(q_ref.shape[1]):
        e = np.zeros(q_ref.shape)
        e[:, c] = h  # each hold's rows depend on its own deviation only
        fd = _residual(ARM, q_ref, v, R0, dg, dq + e) - _residual(ARM, q_ref, v, R0, dg, dq - e)
        np.testing.assert_allclose(fd / (2 * h), B[:, :, :, c], atol=1e-8)


@pytest.mark.parametrize("seed", [1, 2])
def test_bundle_equals_a_dense_least_squares_solve(seed: int) -> None:
    q_ref, q_sd, v, R0 = _problem(12, seed)
    n, nq = q_ref.shape

    def resid(p: np.ndarray) -> np.ndarray:
        dq = p[9:].reshape(n, nq)
        d = _residual(ARM, q_ref, v, R0, p[:9], dq)
        return np.concatenate([d.ravel() / SIG, (dq / q_sd).ravel()])

    tight = {"ftol": 1e-15, "xtol": 1e-15, "gtol": 1e-15}  # the defaults stop ~3e-7 rad short
    sol = least_squares(resid, np.zeros(9 + n * nq), method="lm", jac="3-point", **tight)
    cov = np.linalg.inv(sol.jac.T @ sol.jac)[:9, :9]
    R, sd, dq = bundle(ARM, q_ref, q_sd, v, R0)
    R_dense = np.einsum(
        "kij,kjl->kil", R0, Rotation.from_rotvec(sol.x[:9].reshape(3, 3)).as_matrix()
    )
    for k in range(3):
        assert Rotation.from_matrix(R_dense[k].T @ R[k]).magnitude() < 1e-8
    np.testing.assert_allclose(dq, sol.x[9:].reshape(n, nq), atol=1e-7)
    np.testing.assert_allclose(sd, np.sqrt(np.diag(cov)).reshape(3, 3), rtol=1e-5)
    assert np.all(sd > 0) and np.all(sd < math.radians(3.0))


def test_bundle_refuses_non_finite_input_naming_it() -> None:
    q_ref, q_sd, v, R0 = _problem(4, seed=5)
    v[1, 2, 0] = np.nan
    with pytest.raises(OlearmError, match="v has non-finite values"):
        bundle(ARM, q_ref, q_sd, v, R0)
    with pytest.raises(OlearmError, match="q_sd must be > 0"):
        bundle(ARM, q_ref, np.zeros_like(q_sd), _problem(4, seed=5)[2], R0)
