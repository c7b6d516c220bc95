"""Arrows in a meshcat scene: a cylinder shaft and a cone head, for force vectors.

An arrow is a group node placed at the tail and turned so that its local +y (the axis of
meshcat cylinders) points along the vector; its ``shaft`` child is stretched to the
length and its ``head`` child sits at the tip. The same placements drive a live scene
(:func:`draw_arrow`) and an animation frame (:func:`draw_arrow_frame`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from olearm.arm.spec import SENSOR_FRAMES
from olearm.errors import ShapeError

__all__ = [
    "ARROW_COLORS",
    "add_arrow",
    "arrow_placements",
    "draw_arrow",
    "draw_arrow_frame",
    "force_samples",
    "hold_last_valid",
]

ARROW_COLORS = {"gravity": 0x2E9E44, "specific_force": 0xE8541C}
"""Colours (0xRRGGBB) of the gravity and the measured specific-force arrows."""

_HEAD_LEN_M = 0.03
_SHAFT_RADIUS_M = 0.005
_MIN_LEN_M = 1e-4


def add_arrow(node: Any, color: int) -> None:
    """Create the shaft and head geometry under a meshcat node."""
    import meshcat.geometry as mg

    material = mg.MeshPhongMaterial(color=color)
    node["shaft"].set_object(mg.Cylinder(1.0, _SHAFT_RADIUS_M), material)
    node["head"].set_object(
        mg.Cylinder(_HEAD_LEN_M, radiusTop=0.0, radiusBottom=2.5 * _SHAFT_RADIUS_M), material
    )


def _rotation_y_to(d: np.ndarray) -> np.ndarray:
    """Rotation taking +y to the unit vector d."""
    y = np.array([0.0, 1.0, 0.0])
    c = float(np.dot(y, d))
    if c < -1.0 + 1e-9:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(y, d)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def arrow_placements(
    tail_m: np.ndarray, vector_m: np.ndarray
) -> tuple[np.ndarray, tuple[float, float, float], np.ndarray, tuple[float, float, float]]:
    """Placements of an arrow from ``tail_m`` along ``vector_m`` (both in metres).

    Returns:
        (T_group, group scale, T_shaft, shaft scale); the head's placement is the shaft's
        translated to the tip. A zero (or non-finite) vector gives a vanishing arrow.
    """
    v = np.asarray(vector_m, dtype=float)
    length = float(np.linalg.norm(v)) if np.all(np.isfinite(v)) else 0.0
    T = np.eye(4)
    T[:3, 3] = tail_m
    if length < _MIN_LEN_M:
        return T, (1e-6, 1e-6, 1e-6), np.eye(4), (1.0, 1.0, 1.0)
    T[:3, :3] = _rotation_y_to(v / length)
    shaft = max(length - _HEAD_LEN_M, _MIN_LEN_M)
    S = np.eye(4)
    S[1, 3] = shaft / 2.0
    return T, (1.0, 1.0, 1.0), S, (1.0, shaft, 1.0)


def _head(T_shaft: np.ndarray, shaft_len: float) -> np.ndarray:
    H = np.eye(4)
    H[1, 3] = T_shaft[1, 3] + shaft_len / 2.0 + _HEAD_LEN_M / 2.0
    return H


def draw_arrow(node: Any, tail_m: np.ndarray, vector_m: np.ndarray) -> None:
    """Place an arrow created by :func:`add_arrow` in a live (or recorded) scene."""
    T, gs, S, ss = arrow_placements(tail_m, vector_m)
    node.set_transform(T @ np.diag([*gs, 1.0]))
    node["shaft"].set_transform(S @ np.diag([*ss, 1.0]))
    node["head"].set_transform(_head(S, ss[1]))


def draw_arrow_frame(frame: Any, tail_m: np.ndarray, vector_m: np.ndarray) -> None:
    """Key an arrow's placement into a meshcat animation frame (scale as its own track)."""
    T, gs, S, ss = arrow_placements(tail_m, vector_m)
    frame.set_transform(T)
    frame.set_property("scale", "vector3", list(gs))
    frame["shaft"].set_transform(S)
    frame["shaft"].set_property("scale", "vector3", list(ss))
    frame["head"].set_transform(_head(S, ss[1]))


def force_samples(sf: object, motion_t: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(times [s], specific force (m, 3, 3) [m/s²]) from an array or a Measurements."""
    if sf is None:
        return None
    if hasattr(sf, "f_sensor") and hasattr(sf, "t"):
        t = np.asarray(sf.t, dtype=float)
        f = np.asarray(sf.f_sensor, dtype=float)
    else:
        t = motion_t
        f = np.asarray(sf, dtype=float)
    if f.shape != (t.size, len(SENSOR_FRAMES), 3):
        raise ShapeError("specific_force", f"({t.size}, {len(SENSOR_FRAMES)}, 3)", f.shape)
    return t, f


def hold_last_valid(t: np.ndarray, f: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """Last valid sample at or before each query time per module (NaN before any)."""
    out = np.full((t_query.size, f.shape[1], 3), np.nan)
    idx = np.searchsorted(t, t_query, side="right") - 1
    for k in range(f.shape[1]):
        valid = np.all(np.isfinite(f[:, k]), axis=1)
        last = np.maximum.accumulate(np.where(valid, np.arange(t.size), -1))
        src = np.where(idx >= 0, last[np.clip(idx, 0, None)], -1)
        ok = src >= 0
        out[ok, k] = f[src[ok], k]
    return out
