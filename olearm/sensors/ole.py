"""Optical Linear Encoder: counts -> displacement -> joint angle (paper eqs. 1-3).

The encoder slides along its strip by the skin-length change Δx across the joint.
Eq. 1: α = Δx / R. Eq. 2 corrects it with a scale factor, α = SF · Δx / R, and eq. 3
defines the scale factor at calibration angles α_c from the displacement Δx_c recorded
there: SF(α_c) = α_c · R / Δx_c. The paper interpolates SF from this look-up table; as α
is what we are computing, the table is indexed by the uncorrected angle α_raw = Δx / R,
and SF is interpolated linearly in α_raw (held constant beyond the table's ends).
Angles here are radians (the paper's 360°/2π factors convert to degrees).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from olearm.errors import OlearmError

__all__ = ["DEFAULT_OLE_MM_PER_COUNT", "OleSensor", "ScaleFactorTable"]

DEFAULT_OLE_MM_PER_COUNT = 0.02
"""Encoder resolution [mm/count]: 50 counts/mm (a 318 line/inch strip read in 4x)."""


@dataclass(frozen=True)
class ScaleFactorTable:
    """The eq. 3 look-up table: calibration angles and the displacements seen there.

    Attributes:
        alpha_c: calibration angles [rad], strictly increasing.
        dx_c: displacements recorded at those angles [m], strictly increasing.
        radius_m: joint radius R [m].
    """

    alpha_c: np.ndarray
    dx_c: np.ndarray
    radius_m: float
    _raw: np.ndarray = field(init=False, repr=False)
    _sf: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        a = np.asarray(self.alpha_c, dtype=float).ravel()
        dx = np.asarray(self.dx_c, dtype=float).ravel()
        if a.shape != dx.shape or a.size < 2:
            raise OlearmError(
                f"scale-factor table needs >= 2 matching points, got {a.size} angles and "
                f"{dx.size} displacements"
            )
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(dx))):
            raise OlearmError("scale-factor table has non-finite entries")
        if not (np.all(np.diff(a) > 0) and np.all(np.diff(dx) > 0)):
            raise OlearmError(
                "scale-factor table must be strictly increasing in both angle and "
                "displacement (monotonic, invertible)"
            )
        if not np.isfinite(self.radius_m) or self.radius_m <= 0:
            raise OlearmError(f"joint radius must be > 0 m, got {self.radius_m}")
        raw = dx / self.radius_m
        sf = np.empty_like(a)
        nz = np.abs(raw) > 1e-12
        sf[nz] = a[nz] / raw[nz]
        if not np.all(nz):
            sf[~nz] = np.interp(raw[~nz], raw[nz], sf[nz])
        if np.any(sf <= 0):
            raise OlearmError("scale factors must be positive: angle and displacement signs differ")
        object.__setattr__(self, "alpha_c", a)
        object.__setattr__(self, "dx_c", dx)
        object.__setattr__(self, "_raw", raw)
        object.__setattr__(self, "_sf", sf)
        dense = np.linspace(raw[0], raw[-1], 512)
        if np.any(np.diff(self._map(dense)) <= 0):
            raise OlearmError("scale-factor interpolation is not monotonic over the table")

    @property
    def scale_factors(self) -> np.ndarray:
        """SF(α_c) by eq. 3, one per table row (dimensionless)."""
        return self._sf.copy()

    def _map(self, raw: np.ndarray) -> np.ndarray:
        return np.interp(raw, self._raw, self._sf) * raw

    def in_range(self, dx: np.ndarray) -> np.ndarray:
        """Whether displacements [m] lie within the calibrated range."""
        d = np.asarray(dx, dtype=float)
        return (d >= self.dx_c[0]) & (d <= self.dx_c[-1])

    def angle(self, dx: np.ndarray | float) -> np.ndarray:
        """Eq. 2: joint angle [rad] from displacement [m]."""
        return self._map(np.asarray(dx, dtype=float) / self.radius_m)

    def displacement(self, alpha: np.ndarray | float) -> np.ndarray:
        """Inverse of :meth:`angle`: displacement [m] giving angle alpha [rad]."""
        alpha = np.asarray(alpha, dtype=float)
        lo_a, hi_a = self._map(self._raw[[0, -1]])
        out = np.empty_like(alpha)
        below, above = alpha < lo_a, alpha > hi_a
        inside = ~(below | above)
        grid_raw = self._raw
        grid_a = self._map(grid_raw)
        raw = np.interp(alpha[inside], grid_a, grid_raw)
        for _ in range(30):
            lo = np.clip(np.searchsorted(grid_raw, raw) - 1, 0, grid_raw.size - 2)
            x0, x1 = grid_raw[lo], grid_raw[lo + 1]
            s0, s1 = self._sf[lo], self._sf[lo + 1]
            slope = (s1 - s0) / (x1 - x0)
            f = (s0 + slope * (raw - x0)) * raw - alpha[inside]
            df = s0 + slope * (2 * raw - x0)
            step = f / df
            raw = raw - step
            if np.all(np.abs(step) < 1e-15):
                break
        out[inside] = raw
        out[below] = alpha[below] / self._sf[0]
        out[above] = alpha[above] / self._sf[-1]
        return out * self.radius_m


@dataclass(frozen=True)
class OleSensor:
    """One OLE across a joint.

    Attributes:
        radius_m: joint radius R [m] (eq. 1).
        mm_per_count: encoder resolution [mm/count].
        zero_count: encoder count at joint angle 0.
        table: eq. 3 scale-factor table, or None for SF = 1 (eq. 1).
    """

    radius_m: float
    mm_per_count: float = DEFAULT_OLE_MM_PER_COUNT
    zero_count: float = 0.0
    table: ScaleFactorTable | None = None

    def __post_init__(self) -> None:
        if not np.isfinite(self.radius_m) or self.radius_m <= 0:
            raise OlearmError(f"OLE joint radius must be > 0 m, got {self.radius_m}")
        if not np.isfinite(self.mm_per_count) or self.mm_per_count <= 0:
            raise OlearmError(f"OLE resolution must be > 0 mm/count, got {self.mm_per_count}")

    def counts_to_displacement(self, counts: np.ndarray | float) -> np.ndarray:
        """Encoder counts -> displacement Δx [m]."""
        return (np.asarray(counts, dtype=float) - self.zero_count) * self.mm_per_count * 1e-3

    def displacement_to_counts(self, dx: np.ndarray | float) -> np.ndarray:
        """Displacement [m] -> encoder counts (quantized, int64)."""
        c = np.asarray(dx, dtype=float) * 1e3 / self.mm_per_count + self.zero_count
        return np.rint(c).astype(np.int64)

    def displacement_to_angle(self, dx: np.ndarray | float) -> np.ndarray:
        """Eqs. 1-2: displacement [m] -> joint angle [rad]."""
        if self.table is None:
            return np.asarray(dx, dtype=float) / self.radius_m
        return self.table.angle(dx)

    def angle_to_displacement(self, alpha: np.ndarray | float) -> np.ndarray:
        """Inverse of eqs. 1-2: joint angle [rad] -> displacement [m]."""
        if self.table is None:
            return np.asarray(alpha, dtype=float) * self.radius_m
        return self.table.displacement(alpha)

    def counts_to_angle(self, counts: np.ndarray | float, *, warn: bool = True) -> np.ndarray:
        """Encoder counts -> joint angle [rad]; warns beyond the calibrated range."""
        dx = self.counts_to_displacement(counts)
        if warn and self.table is not None:
            outside = ~self.table.in_range(dx)
            if np.any(outside):
                warnings.warn(
                    f"{int(np.count_nonzero(outside))} OLE sample(s) beyond the calibrated range "
                    f"[{np.rad2deg(self.table.alpha_c[0]):.0f}°, "
                    f"{np.rad2deg(self.table.alpha_c[-1]):.0f}°]: "
                    "scale factor held at the end value",
                    stacklevel=2,
                )
        return self.displacement_to_angle(dx)

    def angle_to_counts(self, alpha: np.ndarray | float) -> np.ndarray:
        """Joint angle [rad] -> encoder counts (quantized)."""
        return self.displacement_to_counts(self.angle_to_displacement(alpha))
