"""Rotation algebra shared by the calibration fit, the motion-capture IK and the estimator:
the cross-product matrix, SO(3) Jacobians, and the best rotation between point or vector sets
(the Kabsch / Wahba solution)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["hat", "left_jacobian_inverse", "right_jacobian", "rotation_from_correlation"]


def hat(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix [v]x (3, 3) of a 3-vector: [v]x w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def right_jacobian(phi: np.ndarray) -> np.ndarray:
    """Right Jacobian J of SO(3) at the rotation vector phi [rad]: exp(phi+d) ~ exp(phi)exp(Jd)."""
    th = float(np.linalg.norm(phi))
    K = hat(phi)
    if th < 1e-8:
        return np.eye(3) - 0.5 * K
    return np.eye(3) - (1 - math.cos(th)) / th**2 * K + (th - math.sin(th)) / th**3 * K @ K


def left_jacobian_inverse(phi: np.ndarray) -> np.ndarray:
    """Inverse of the left Jacobian of SO(3) at the rotation vector phi [rad]."""
    th = float(np.linalg.norm(phi))
    k = hat(phi)
    c = 1 / 12 if th < 1e-6 else 1 / th**2 - (1 + np.cos(th)) / (2 * th * np.sin(th))
    return np.eye(3) - 0.5 * k + c * (k @ k)


def rotation_from_correlation(M: np.ndarray) -> np.ndarray:
    """The rotation R that best maps source vectors onto target vectors (Kabsch / Wahba).

    Args:
        M: (..., 3, 3) correlation ``sum_i w_i target_i source_iᵀ`` (of centred points for
            a rigid fit).

    Returns:
        (..., 3, 3) proper rotations minimising ``sum_i w_i |target_i - R source_i|²``.
    """
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    fix = np.ones((*d.shape, 3))
    fix[..., 2] = d
    return np.asarray((U * fix[..., None, :]) @ Vt)
