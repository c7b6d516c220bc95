"""How far a calibration can be trusted: the SDs of what it leaves wrong.

A fitted calibration is not the subject's truth. Per OLE joint it leaves an offset error
(the angle read at the joint's zero) and a gain error (a relative error of the angle,
from the fitted radius and table); per module a mounting error (the rotation from the
module to its segment). None of these averages out over a recording: they are constant
for the session, so the filter cannot see them and its covariance does not hold them.
The tracker adds them to the reported SDs (:mod:`olearm.estimation.uncertainty`).

:class:`CalibrationUncertainty` holds those SDs. ``calibrate`` derives them from its own
fit (the OLE curve's least-squares residuals over the holds and the typical error the
holds share, the mounting's covariance);
a simulated truth has none; a calibration that says nothing gets :meth:`typical`, what a
fit by the quick plan leaves (OLE offset 0.5°, gain 2 %, mounting 0.5°).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from olearm.arm.spec import OLE_JOINTS, SENSOR_FRAMES
from olearm.errors import OlearmError

__all__ = [
    "TYPICAL_MOUNTING_SD_DEG",
    "TYPICAL_OLE_GAIN_SD",
    "TYPICAL_OLE_OFFSET_SD_DEG",
    "CalibrationUncertainty",
    "ole_fit_uncertainty",
]

TYPICAL_OLE_OFFSET_SD_DEG = 0.5
"""OLE offset SD a fitted calibration leaves [deg] (the calibration bench's held-out OLE
curve error is 0.55-0.68° RMS, noise included)."""
TYPICAL_OLE_GAIN_SD = 0.02
"""Relative OLE gain SD a fitted calibration leaves (2 %: a 0.5 mm error of a 25 mm
joint radius)."""
TYPICAL_MOUNTING_SD_DEG = 0.5
"""Module mounting SD a fitted calibration leaves [deg] (the calibration bench's target is
every mounting within 1°)."""


def _checked(values: Mapping[str, float], names: tuple[str, ...], what: str) -> dict[str, float]:
    unknown = [k for k in values if k not in names]
    if unknown:
        raise OlearmError(
            f"CalibrationUncertainty.{what}: unknown names {unknown} (known: {names})"
        )
    out = {}
    for k in names:
        v = float(values.get(k, 0.0))
        if not (math.isfinite(v) and v >= 0):
            raise OlearmError(f"CalibrationUncertainty.{what}[{k!r}] must be >= 0, got {v}")
        out[k] = v
    return out


@dataclass(frozen=True)
class CalibrationUncertainty:
    """SDs of the errors a calibration leaves (module docstring).

    Attributes:
        ole_offset_sd: OLE joint -> offset SD [rad].
        ole_gain_sd: OLE joint -> relative gain SD (a fraction of the angle).
        mounting_sd: sensor frame -> mounting rotation SD [rad] (the largest axis).
    """

    ole_offset_sd: dict[str, float] = field(default_factory=dict)
    ole_gain_sd: dict[str, float] = field(default_factory=dict)
    mounting_sd: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "ole_offset_sd", _checked(self.ole_offset_sd, OLE_JOINTS, "ole_offset_sd")
        )
        object.__setattr__(
            self, "ole_gain_sd", _checked(self.ole_gain_sd, OLE_JOINTS, "ole_gain_sd")
        )
        object.__setattr__(
            self, "mounting_sd", _checked(self.mounting_sd, SENSOR_FRAMES, "mounting_sd")
        )

    @classmethod
    def typical(cls) -> CalibrationUncertainty:
        """What a fitted calibration leaves, when nothing better is known."""
        return cls(
            dict.fromkeys(OLE_JOINTS, math.radians(TYPICAL_OLE_OFFSET_SD_DEG)),
            dict.fromkeys(OLE_JOINTS, TYPICAL_OLE_GAIN_SD),
            dict.fromkeys(SENSOR_FRAMES, math.radians(TYPICAL_MOUNTING_SD_DEG)),
        )

    @classmethod
    def zero(cls) -> CalibrationUncertainty:
        """An exact calibration (a simulated truth)."""
        return cls()

    def as_dict(self) -> dict[str, dict[str, float]]:
        """The SDs keyed as in the calibration file (``*_rad``, gain as a fraction)."""
        return {
            "ole_offset_sd_rad": dict(self.ole_offset_sd),
            "ole_gain_sd": dict(self.ole_gain_sd),
            "mounting_sd_rad": dict(self.mounting_sd),
        }


def ole_fit_uncertainty(
    a_deg: np.ndarray, resid_deg: np.ndarray, n_params: int
) -> tuple[float, float]:
    """Offset and gain SD of an OLE curve fitted through holds, from its residuals.

    The residual SD σ (over ``n - n_params`` degrees of freedom) is the reference angles'
    scatter about the curve; a straight line through the holds then carries, at 0°, the
    offset SD σ·√(1/n + ā²/Sₐₐ) and, as a slope, the gain SD σ/√Sₐₐ (Sₐₐ = Σ(a - ā)², angles in
    rad). The correlation of the two is dropped, which overstates the error between the
    holds a little. What the residuals cannot show is an error all holds share (a subject
    who holds every wrist gesture a little flexed, a goniometer read the same way each
    time): the typical SDs (:data:`TYPICAL_OLE_OFFSET_SD_DEG`, :data:`TYPICAL_OLE_GAIN_SD`)
    are added in quadrature for it. On a simulated subject the fit's statistical part alone
    was 0.28° against a 1.37° error of the wrist curve at 70°.

    Args:
        a_deg: the holds' reference angles [deg] (n,).
        resid_deg: fitted minus reference angle at each hold [deg] (n,).
        n_params: parameters of the fitted curve (degree + 1).

    Returns:
        (offset SD [rad], relative gain SD), the typical values alone when too few holds
        (n <= n_params) leave the residual SD undetermined.
    """
    a = np.deg2rad(np.asarray(a_deg, float))
    r = np.deg2rad(np.asarray(resid_deg, float))
    n = a.size
    off_typ, gain_typ = math.radians(TYPICAL_OLE_OFFSET_SD_DEG), TYPICAL_OLE_GAIN_SD
    if n <= n_params or n < 3:
        return off_typ, gain_typ
    s2 = float(r @ r) / (n - n_params)
    mean = float(a.mean())
    sxx = float(np.sum((a - mean) ** 2))
    off2, gain2 = s2 * (1.0 / n + mean**2 / sxx), s2 / sxx
    return math.sqrt(off2 + off_typ**2), math.sqrt(gain2 + gain_typ**2)
