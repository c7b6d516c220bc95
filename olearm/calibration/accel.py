"""The accelerometer part of the calibration fit: bias and gain per module, mounting
rotation by Wahba/Kabsch, then the joint refinement of the three mountings with per-hold pose
deviations (:mod:`olearm.calibration.bundle_adjustment`); :mod:`olearm.calibration.fit` uses these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from olearm.arm.model import ArmModel
from olearm.arm.rotations import rotation_from_correlation
from olearm.arm.spec import SENSOR_FRAMES
from olearm.calibration.bundle_adjustment import HOLD_DIRECTION_SD_DEG, bundle, gravity
from olearm.errors import CalibrationError

__all__ = [
    "ChainFit",
    "fit_chain",
    "rms",
]


def rms(x: np.ndarray) -> float:
    """Root mean square of all entries (NaN for none), in the unit of x."""
    return float(np.sqrt(np.mean(np.square(x)))) if np.size(x) else float("nan")


_NAMES_DIAG = ("bias_x", "bias_y", "bias_z", "scale_x", "scale_y", "scale_z")
_NAMES_SYM = (*_NAMES_DIAG, "k_xy", "k_xz", "k_yz")


def _gain(p: np.ndarray, symmetric: bool) -> np.ndarray:
    K = np.diag(p[3:6])
    if symmetric:
        K[0, 1] = K[1, 0] = p[6]
        K[0, 2] = K[2, 0] = p[7]
        K[1, 2] = K[2, 1] = p[8]
    return K


def _fit_module(
    frame: str, r: np.ndarray, u: np.ndarray, model: str, r_table: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Bias, gain K and mounting of one module; returns (b, K, R, bias SD [g]).

    Args:
        frame: sensor frame name (for messages).
        r: hold-mean readings on the body (m, 3) [g].
        u: model gravity direction at those holds (m, 3).
        model: "symmetric" or "diagonal".
        r_table: hold-mean readings on the table (m_t, 3) [g]: only |f| = 1 g is known.
    """
    sym = model == "symmetric"
    n_k = 9 if sym else 6
    r_all = np.concatenate([r, r_table])
    m, m_t = r.shape[0], r_table.shape[0]

    def norm_resid(p: np.ndarray) -> np.ndarray:
        return np.linalg.norm((r_all - p[:3]) / p[3:6], axis=1) - 1.0

    a = least_squares(norm_resid, np.r_[np.zeros(3), np.ones(3)], method="lm")
    v = (r - a.x[:3]) / a.x[3:6]
    R0 = rotation_from_correlation(u.T @ (v / np.linalg.norm(v, axis=1, keepdims=True)))
    sig = np.array([0.003, 0.003, math.radians(3.0)])  # |f| on body, on table; direction

    def resid(p: np.ndarray) -> np.ndarray:
        f = np.linalg.solve(_gain(p, sym), (r_all - p[:3]).T).T
        nf = np.linalg.norm(f, axis=1)
        d = (f[:m] / nf[:m, None]) @ (R0 @ Rotation.from_rotvec(p[n_k:]).as_matrix()).T - u
        return np.concatenate(
            [(nf[:m] - 1.0) / sig[0], (nf[m:] - 1.0) / sig[1], d.ravel() / sig[2]]
        )

    p = np.r_[a.x, np.zeros(n_k - 3)]
    dof = max(m_t + 3 * m - p.size, 1) / (m_t + 3 * m)
    for _ in range(4):  # reweight each residual kind by its observed spread
        sol = least_squares(resid, p, method="lm")
        p = sol.x
        e = sol.fun * np.repeat(sig, [m, m_t, 3 * m])
        new = np.array(
            [
                max(rms(e[:m]) / math.sqrt(dof), 5e-4) if m else sig[0],
                max(rms(e[m : m + m_t]) / math.sqrt(dof), 5e-4) if m_t else sig[1],
                max(rms(e[m + m_t :]) * math.sqrt(1.5 / dof), 2e-3),
            ]
        )
        if np.allclose(new, sig, rtol=0.05):
            break
        sig = new
    sol = least_squares(resid, p, method="lm")
    jtj = sol.jac.T @ sol.jac
    w, V = np.linalg.eigh(jtj)
    if w[0] <= 1e-9 * w[-1]:
        names = (*(_NAMES_SYM if sym else _NAMES_DIAG), "mount_x", "mount_y", "mount_z")
        raise CalibrationError(
            f"{frame}: the holds do not determine {names[int(np.argmax(np.abs(V[:, 0])))]} "
            "(its axes must be turned through gravity in several directions; see REQUIRED_POSES)"
        )
    sd = np.sqrt(np.diag(np.linalg.inv(jtj)))
    R = R0 @ Rotation.from_rotvec(sol.x[n_k:]).as_matrix()
    return sol.x[:3], _gain(sol.x, sym), R, sd[:3]


@dataclass(frozen=True)
class ChainFit:
    """The accelerometer fit of all three modules on one arm model.

    Attributes:
        fits: per module (bias [g], gain K, initial mounting, bias SD [g]).
        v: corrected unit gravity per hold and module (n, 3, 3).
        norm_mg: |K⁻¹(r − b)| − 1 g per hold and module [mg] (n, 3).
        table_norm_mg: the same at the table holds (n_t, 3).
        R: refined mountings (3, 3, 3).
        mount_sd: their SD per axis [rad] (3, 3).
        dq: per-hold joint deviations [rad] (n, nq).
        u: model gravity at the reference poses (n, 3, 3).
        cost: the refinement's weighted sum of squares at its optimum.
    """

    fits: list[tuple[np.ndarray, ...]]
    v: np.ndarray
    norm_mg: np.ndarray
    table_norm_mg: np.ndarray
    R: np.ndarray
    mount_sd: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    cost: float


def fit_chain(
    arm: ArmModel,
    q_ref: np.ndarray,
    q_sd: np.ndarray,
    r: np.ndarray,
    accel_model: str,
    r_table: np.ndarray | None = None,
) -> ChainFit:
    """Bias, gain and mounting per module, then the joint refinement of the mountings.

    Args:
        arm: the subject's arm model.
        q_ref: reference joint vectors (n, nq) [rad].
        q_sd: their prior SDs (n, nq) [rad].
        r: hold-mean accelerometer readings on the body (n, 3, 3) [g].
        accel_model: "symmetric" or "diagonal".
        r_table: hold-mean readings of table holds (n_t, 3, 3) [g] (none if None).
    """
    rt = np.zeros((0, 3, 3)) if r_table is None else np.asarray(r_table, float)
    u = gravity(arm, q_ref)
    fits = [
        _fit_module(f, r[:, k], u[:, k], accel_model, rt[:, k]) for k, f in enumerate(SENSOR_FRAMES)
    ]

    def corrected(x: np.ndarray) -> np.ndarray:
        return np.stack(
            [np.linalg.solve(K, (x[:, k] - b).T).T for k, (b, K, _, _) in enumerate(fits)], 1
        )

    v = corrected(r)
    norm_mg = (np.linalg.norm(v, axis=2) - 1.0) * 1e3
    table_norm_mg = (np.linalg.norm(corrected(rt), axis=2) - 1.0) * 1e3
    v /= np.linalg.norm(v, axis=2, keepdims=True)
    R, mount_sd, dq = bundle(arm, q_ref, q_sd, v, np.array([f[2] for f in fits]))
    d = np.einsum("kij,nkj->nki", R, v) - gravity(arm, q_ref + dq)
    sig = math.radians(HOLD_DIRECTION_SD_DEG)
    cost = float(np.sum(d**2) / sig**2 + np.sum((dq / q_sd) ** 2))
    return ChainFit(fits, v, norm_mg, table_norm_mg, R, mount_sd, dq, u, cost)
