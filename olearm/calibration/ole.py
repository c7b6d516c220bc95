"""The OLE part of the calibration fit: one joint's encoder curve from its gesture holds.

Reference angles (goniometer readings, else the nominal gesture angles) against the holds'
mean encoder counts give the joint radius (least-squares slope of Δx against the angle), the
zero count and the eq. 3 scale-factor table: ``"poly"`` (default) a polynomial Δx(α) through
all holds, sampled every :data:`NODE_STEP_DEG`; ``"table"`` the paper's procedure, repeated
holds of a gesture averaged, one row per gesture, the zero count interpolated at 0°.
"""

from __future__ import annotations

import math

import numpy as np

from olearm.calibration.plans import POSES
from olearm.errors import CalibrationError, OlearmError
from olearm.sensors.ole import OleSensor, ScaleFactorTable

__all__ = ["NODE_STEP_DEG", "OLE_FITS", "average_nodes", "fit_ole_curve", "gesture_poses"]

OLE_FITS = ("poly", "table")
NODE_STEP_DEG = 5.0
"""Spacing of the eq. 3 table rows sampled from the polynomial OLE fit [deg]."""


def fit_ole_curve(
    joint: str, a_deg: np.ndarray, c: np.ndarray, mm_per_count: float, method: str, degree: int
) -> OleSensor:
    """Fit one OLE joint's sensor from hold reference angles and mean counts.

    Args:
        joint: OLE joint name (for messages).
        a_deg: reference angle per hold [deg].
        c: mean encoder count per hold.
        mm_per_count: encoder resolution [mm/count].
        method: "poly" or "table".
        degree: polynomial degree of "poly".

    Returns:
        The fitted sensor (radius, zero count, eq. 3 table).

    Raises:
        CalibrationError: fewer than 3 distinct angles, counts not increasing with the
            angle, or a curve that is not invertible.
    """
    distinct = np.round(average_nodes(a_deg, c)[0], 1)
    if distinct.size < 3:
        raise CalibrationError(
            f"{joint}: holds at only {distinct.size} distinct angle(s) {distinct.tolist()}°, need "
            f"3 or more (hold its gestures, e.g. {', '.join(gesture_poses(joint)[:4])})"
        )
    a = np.deg2rad(a_deg)
    res_m = mm_per_count * 1e-3
    slope = float(np.polyfit(a, c, 1)[0])
    if slope <= 0:
        raise CalibrationError(
            f"{joint}: encoder counts do not increase with the angle over the holds at "
            f"{distinct.tolist()}° (slope {slope * res_m * 1e3:.2f} mm/rad): OLE reversed or "
            "poses mislabelled"
        )
    radius = float(slope * res_m)
    if method == "poly":
        p = np.polynomial.Polynomial.fit(a, c, min(degree, distinct.size - 1))
        dense = np.linspace(a.min(), a.max(), 1000)
        bad = np.flatnonzero(p.deriv()(dense) <= 0)
        if bad.size:
            lo, hi = np.rad2deg(dense[bad[[0, -1]]])
            raise CalibrationError(
                f"{joint}: the displacement fitted through the holds decreases between "
                f"{lo:.0f}° and {hi:.0f}° (not invertible); check the holds at "
                f"{distinct.tolist()}°"
            )
        zero = float(p(0.0))
        grid = np.arange(math.ceil(a_deg.min() / NODE_STEP_DEG), a_deg.max() / NODE_STEP_DEG)
        grid = grid * NODE_STEP_DEG
        grid = grid[(grid > a_deg.min() + 1.0) & (grid < a_deg.max() - 1.0)]
        nodes = np.deg2rad(np.concatenate([[a_deg.min()], grid, [a_deg.max()]]))
        dx = (p(nodes) - zero) * res_m
    else:
        nodes_deg, counts = average_nodes(a_deg, c)
        bad = np.flatnonzero(np.diff(counts) <= 0)
        if bad.size:
            i = int(bad[0])
            raise CalibrationError(
                f"{joint}: mean count does not increase from {nodes_deg[i]:.1f}° "
                f"({counts[i]:.0f}) to {nodes_deg[i + 1]:.1f}° ({counts[i + 1]:.0f}): the "
                "table would not be invertible; check those holds"
            )
        i = int(np.clip(np.searchsorted(nodes_deg, 0.0) - 1, 0, nodes_deg.size - 2))
        frac = (0.0 - nodes_deg[i]) / (nodes_deg[i + 1] - nodes_deg[i])
        zero = float(counts[i] + frac * (counts[i + 1] - counts[i]))  # extrapolates if needed
        nodes = np.deg2rad(nodes_deg)
        dx = (counts - zero) * res_m
    try:
        table = ScaleFactorTable(nodes, dx, radius)
    except OlearmError as exc:
        raise CalibrationError(f"{joint}: {exc} (holds at {distinct.tolist()}°)") from exc
    return OleSensor(radius, mm_per_count, zero, table)


def gesture_poses(joint: str) -> list[str]:
    return [n for n, p in POSES.items() if p.ole_joint == joint]


def average_nodes(a_deg: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(a_deg)
    a_s, c_s = a_deg[order], c[order]
    groups: list[list[int]] = [[0]]
    for i in range(1, a_s.size):
        if a_s[i] - a_s[groups[-1][0]] < 10.0:
            groups[-1].append(i)
        else:
            groups.append([i])
    return (
        np.array([a_s[g].mean() for g in groups]),
        np.array([c_s[g].mean() for g in groups]),
    )
