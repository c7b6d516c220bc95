"""Quality report of a calibration fit: per OLE joint, per module, per hold.

Re-exported by :mod:`olearm.calibration.io`, which writes it into calibration files.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

__all__ = ["AccelFitReport", "CalibrationReport", "HoldReport", "OleFitReport", "json_ready"]


def json_ready(x: Any) -> Any:
    """Plain JSON types (NaN and infinities become None)."""
    if isinstance(x, Mapping):
        return {str(k): json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [json_ready(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


@dataclass(frozen=True)
class OleFitReport:
    """Quality of one OLE joint's fit.

    Attributes:
        joint: OLE joint name.
        n_holds: holds used.
        range_deg: calibrated range, first and last table angle [deg].
        radius_m: fitted joint radius R [m].
        zero_count: encoder count at 0°.
        residual_deg: fitted minus reference angle at each hold used [deg].
        rms_residual_deg: RMS of those [deg].
        max_residual_deg: largest absolute residual [deg].
        ok: within the quality limits.
        warnings: what is wrong or noteworthy.
    """

    joint: str
    n_holds: int
    range_deg: tuple[float, float]
    radius_m: float
    zero_count: float
    residual_deg: tuple[float, ...]
    rms_residual_deg: float
    max_residual_deg: float
    ok: bool
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class AccelFitReport:
    """Quality of one module's accelerometer fit.

    Attributes:
        frame: sensor frame name.
        n_holds: holds used.
        bias_g: fitted bias per axis [g].
        scale: fitted scale per axis.
        mounting_rotvec_deg: fitted R_model_sensor as a rotation vector [deg].
        rms_norm_mg: RMS of |f| - 1 g over the holds [mg].
        rms_direction_deg: RMS angle between corrected and model gravity at the reference
            poses [deg].
        max_direction_deg: largest such angle [deg].
        bias_sd_mg: predicted SD of the bias per axis [mg].
        mounting_sd_deg: predicted SD of the mounting rotation per axis [deg].
        ok: within the quality limits.
        warnings: what is wrong.
    """

    frame: str
    n_holds: int
    bias_g: tuple[float, float, float]
    scale: tuple[float, float, float]
    mounting_rotvec_deg: tuple[float, float, float]
    rms_norm_mg: float
    rms_direction_deg: float
    max_direction_deg: float
    bias_sd_mg: tuple[float, float, float]
    mounting_sd_deg: tuple[float, float, float]
    ok: bool
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class HoldReport:
    """Stillness and residuals of one hold.

    Attributes:
        index: 1-based hold number.
        pose: pose name.
        t_start: start [s].
        t_end: end [s].
        n_samples: fewest samples of any node used.
        accel_sd_mg: largest per-axis SD within the hold, per module [mg].
        ole_sd_deg: OLE angle SD within the hold, per OLE joint [deg].
        direction_residual_deg: gravity-direction residual per module at the reference pose
            [deg].
        pose_adjustment_deg: largest joint change from the reference pose that the joint
            mounting fit needed [deg].
        ok: the subject held still and the hold agrees with its pose.
        warnings: what is wrong.
    """

    index: int
    pose: str
    t_start: float
    t_end: float
    n_samples: int
    accel_sd_mg: tuple[float, ...]
    ole_sd_deg: tuple[float, ...]
    direction_residual_deg: tuple[float, ...]
    pose_adjustment_deg: float
    ok: bool
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class CalibrationReport:
    """Quality report of a calibration fit: per OLE joint, per module, per hold.

    Attributes:
        ole: OLE joint -> report.
        accel: sensor frame -> report.
        holds: per-hold stillness and residuals.
        warnings: session-level warnings.
    """

    ole: dict[str, OleFitReport]
    accel: dict[str, AccelFitReport]
    holds: tuple[HoldReport, ...]
    warnings: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """Every item within its quality limits."""
        items: list[OleFitReport | AccelFitReport | HoldReport] = [
            *self.ole.values(),
            *self.accel.values(),
            *self.holds,
        ]
        return all(x.ok for x in items)

    def all_warnings(self) -> list[str]:
        """Every warning, prefixed with its item."""
        out = list(self.warnings)
        out += [f"{r.joint}: {w}" for r in self.ole.values() for w in r.warnings]
        out += [f"{r.frame}: {w}" for r in self.accel.values() for w in r.warnings]
        return out + [w for h in self.holds for w in h.warnings]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (NaN becomes None)."""
        d = {
            "ok": self.ok,
            "warnings": list(self.warnings),
            "ole": {k: asdict(v) for k, v in self.ole.items()},
            "accel": {k: asdict(v) for k, v in self.accel.items()},
            "holds": [asdict(h) for h in self.holds],
        }
        out: dict[str, Any] = json_ready(d)
        return out

    def format(self) -> str:
        """Human-readable summary (one line per OLE joint and module, then warnings)."""
        lines = [
            f"{'OLE joint':<16}{'range [deg]':>16}{'R [mm]':>8}{'zero':>8}{'RMS [deg]':>11}  ok"
        ]
        for r in self.ole.values():
            lines.append(
                f"{r.joint:<16}{r.range_deg[0]:>8.1f}..{r.range_deg[1]:<6.1f}"
                f"{r.radius_m * 1e3:>8.2f}{r.zero_count:>8.0f}{r.rms_residual_deg:>11.2f}  "
                f"{'yes' if r.ok else 'NO'}"
            )
        lines.append(
            f"{'module':<18}{'bias [mg]':>21}{'scale-1 [%]':>20}{'mount [deg]':>13}"
            f"{'|f|-1g [mg]':>13}{'dir [deg]':>11}  ok"
        )
        for a in self.accel.values():
            b = "".join(f"{x * 1e3:>7.1f}" for x in a.bias_g)
            s = "".join(f"{(x - 1) * 100:>7.2f}" for x in a.scale)
            m = float(np.linalg.norm(a.mounting_rotvec_deg))
            lines.append(
                f"{a.frame:<18}{b}{s:>20}{m:>13.2f}{a.rms_norm_mg:>13.2f}"
                f"{a.rms_direction_deg:>11.2f}  {'yes' if a.ok else 'NO'}"
            )
        lines.append(f"holds: {len(self.holds)}, ok: {sum(h.ok for h in self.holds)}")
        lines += [f"warning: {x}" for x in self.all_warnings()]
        lines.append("quality: ok" if self.ok else "quality: NOT ok (see warnings)")
        return "\n".join(lines)
