"""Calibration files: versioned JSON for a SubjectCalibration and its quality report.

Format ``olearm-calibration`` version 1, units in the key names::

    {"format": "olearm-calibration", "version": 1, "side": "right",
     "provenance": {"kind": "fitted", "session": ..., "olearm_version": ...},
     "segment_lengths_m": {"upper_arm": 0.32, "forearm": 0.25, ...},
     "ole": {"elbow_flexion": {"radius_m": 0.025, "mm_per_count": 0.02, "zero_count": -12.5,
             "table": {"radius_m": 0.025, "alpha_c_rad": [...], "dx_c_m": [...]}}, ...},
     "accel": {"forearm_sensor": {"bias_g": [...], "scale": [...], "misalignment": [[...]],
               "R_model_sensor": [[...]]}, ...},
     "report": {...}}

Floats are written by ``repr`` so a round trip is exact. Reading refuses, naming the key and
what was expected: other formats or versions, missing or unknown keys, wrong types, NaN or
infinite numbers, and values the calibration classes reject. Writes are atomic.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from olearm.anthropometry import SegmentLengths
from olearm.arm_urdf import OLE_JOINTS, SENSOR_FRAMES
from olearm.calibration import AccelCalibration, SubjectCalibration
from olearm.errors import CalibrationError, FormatError, OlearmError
from olearm.recording import atomic_write_text
from olearm.sensors.accel import AccelErrors
from olearm.sensors.ole import OleSensor, ScaleFactorTable

__all__ = [
    "FORMAT",
    "VERSION",
    "AccelFitReport",
    "CalibrationFileError",
    "CalibrationReport",
    "HoldReport",
    "OleFitReport",
    "calibration_from_dict",
    "calibration_to_dict",
    "load_calibration",
    "load_calibration_report",
    "save_calibration",
]

FORMAT = "olearm-calibration"
VERSION = 1


class CalibrationFileError(FormatError, CalibrationError):
    """A calibration file is unreadable (both a FormatError and a CalibrationError)."""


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
        out: dict[str, Any] = _json_ready(d)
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


def _json_ready(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_json_ready(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def _floats(a: np.ndarray) -> list[Any]:
    out: list[Any] = np.asarray(a, float).tolist()
    return out


def calibration_to_dict(cal: SubjectCalibration) -> dict[str, Any]:
    """The calibration as a JSON-ready dict (format version 1)."""
    ole: dict[str, Any] = {}
    for j, s in cal.ole.items():
        table = None
        if s.table is not None:
            table = {
                "radius_m": float(s.table.radius_m),
                "alpha_c_rad": _floats(s.table.alpha_c),
                "dx_c_m": _floats(s.table.dx_c),
            }
        ole[j] = {
            "radius_m": float(s.radius_m),
            "mm_per_count": float(s.mm_per_count),
            "zero_count": float(s.zero_count),
            "table": table,
        }
    accel = {
        f: {
            "bias_g": _floats(a.errors.bias_g),
            "scale": _floats(a.errors.scale),
            "misalignment": _floats(a.errors.misalignment),
            "R_model_sensor": _floats(a.R_model_sensor),
        }
        for f, a in cal.accel.items()
    }
    return {
        "format": FORMAT,
        "version": VERSION,
        "side": cal.side,
        "provenance": {str(k): str(v) for k, v in cal.provenance.items()},
        "segment_lengths_m": cal.lengths.as_dict(),
        "ole": ole,
        "accel": accel,
    }


class _Reader:
    """Typed access to a parsed JSON tree, with errors naming the key path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, msg: str) -> CalibrationFileError:
        return CalibrationFileError(msg, source=self.source, field=key or None)

    def obj(self, d: Any, key: str, keys: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict:
        if not isinstance(d, dict):
            raise self.fail(key, f"expected an object, got {type(d).__name__}")
        for k in keys:
            if k not in d:
                raise self.fail(f"{key}.{k}" if key else k, "missing key")
        extra = sorted(set(d) - set(keys) - set(optional))
        if extra:
            raise self.fail(key, f"unknown key(s) {extra}; expected {list(keys)}")
        return d

    def num(self, x: Any, key: str) -> float:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise self.fail(key, f"expected a number, got {json.dumps(x)[:40]}")
        if not math.isfinite(x):
            raise self.fail(key, f"expected a finite number, got {x}")
        return float(x)

    def arr(self, x: Any, key: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
        def conv(v: Any, k: str) -> Any:
            if isinstance(v, list):
                return [conv(e, f"{k}[{i}]") for i, e in enumerate(v)]
            return self.num(v, k)

        if not isinstance(x, list):
            raise self.fail(key, f"expected an array, got {type(x).__name__}")
        try:
            a = np.array(conv(x, key), float)
        except ValueError:
            raise self.fail(key, "ragged array") from None
        if shape is not None and a.shape != shape:
            raise self.fail(key, f"expected shape {shape}, got {a.shape}")
        if shape is None and (a.ndim != 1 or a.size < 2):
            raise self.fail(key, f"expected a list of at least 2 numbers, got shape {a.shape}")
        return a


def calibration_from_dict(d: Any, source: str = "calibration") -> SubjectCalibration:
    """Rebuild a calibration from a parsed version-1 dict; see the module docstring."""
    rd = _Reader(source)
    top = ("format", "version", "side", "provenance", "segment_lengths_m", "ole", "accel")
    if isinstance(d, dict) and d.get("format") != FORMAT:
        raise rd.fail("format", f"expected {FORMAT!r}, got {d.get('format')!r}")
    if isinstance(d, dict) and d.get("version") != VERSION:
        raise rd.fail(
            "version", f"unsupported version {d.get('version')!r} (this olearm reads {VERSION})"
        )
    d = rd.obj(d, "", top, optional=("report",))
    prov = d["provenance"]
    if not isinstance(prov, dict) or not all(isinstance(v, str) for v in prov.values()):
        raise rd.fail("provenance", "expected an object of strings")
    names = ("upper_arm", "forearm", "hand", "shoulder_half_width")
    sl = rd.obj(d["segment_lengths_m"], "segment_lengths_m", names)
    try:
        lengths = SegmentLengths(**{k: rd.num(sl[k], f"segment_lengths_m.{k}") for k in names})
        ole = {}
        od = rd.obj(d["ole"], "ole", OLE_JOINTS)
        for j in OLE_JOINTS:
            key = f"ole.{j}"
            e = rd.obj(od[j], key, ("radius_m", "mm_per_count", "zero_count", "table"))
            table = None
            if e["table"] is not None:
                t = rd.obj(e["table"], f"{key}.table", ("radius_m", "alpha_c_rad", "dx_c_m"))
                a = rd.arr(t["alpha_c_rad"], f"{key}.table.alpha_c_rad")
                dx = rd.arr(t["dx_c_m"], f"{key}.table.dx_c_m", a.shape)
                table = _build(
                    rd,
                    f"{key}.table",
                    ScaleFactorTable,
                    a,
                    dx,
                    rd.num(t["radius_m"], f"{key}.table.radius_m"),
                )
            ole[j] = _build(
                rd, key, OleSensor,
                rd.num(e["radius_m"], f"{key}.radius_m"),
                rd.num(e["mm_per_count"], f"{key}.mm_per_count"),
                rd.num(e["zero_count"], f"{key}.zero_count"),
                table,
            )  # fmt: skip
        accel = {}
        ad = rd.obj(d["accel"], "accel", SENSOR_FRAMES)
        for f in SENSOR_FRAMES:
            key = f"accel.{f}"
            e = rd.obj(ad[f], key, ("bias_g", "scale", "misalignment", "R_model_sensor"))
            errors = _build(
                rd, key, AccelErrors,
                rd.arr(e["bias_g"], f"{key}.bias_g", (3,)),
                rd.arr(e["scale"], f"{key}.scale", (3,)),
                rd.arr(e["misalignment"], f"{key}.misalignment", (3, 3)),
            )  # fmt: skip
            R = rd.arr(e["R_model_sensor"], f"{key}.R_model_sensor", (3, 3))
            accel[f] = _build(rd, f"{key}.R_model_sensor", AccelCalibration, errors, R)
        side = d["side"]
        if side not in ("right", "left"):
            raise rd.fail("side", f"expected 'right' or 'left', got {side!r}")
        return SubjectCalibration(ole, accel, lengths, side, dict(prov))
    except CalibrationFileError:
        raise
    except OlearmError as exc:
        raise CalibrationFileError(str(exc), source=source) from exc


def _build(rd: _Reader, key: str, cls: Any, *args: Any) -> Any:
    try:
        return cls(*args)
    except OlearmError as exc:
        raise rd.fail(key, str(exc)) from exc


def _dumps(x: Any, pad: str = "") -> str:
    """JSON with lists of numbers on one line (matrices one row per line); floats by repr."""
    inner = pad + "  "
    if isinstance(x, dict):
        if not x:
            return "{}"
        items = [f"{inner}{json.dumps(str(k))}: {_dumps(v, inner)}" for k, v in x.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(x, list):
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in x):
            return "[" + ", ".join(json.dumps(v, allow_nan=False) for v in x) + "]"
        if not x:
            return "[]"
        return "[\n" + ",\n".join(inner + _dumps(v, inner) for v in x) + "\n" + pad + "]"
    return json.dumps(x, allow_nan=False)


def save_calibration(
    cal: SubjectCalibration,
    path: str | Path,
    report: CalibrationReport | Mapping[str, Any] | None = None,
) -> None:
    """Write a calibration (and optionally its quality report) as JSON, atomically.

    Args:
        cal: the calibration.
        path: file to write; an existing file is replaced only once the new one is complete.
        report: a :class:`CalibrationReport` or a JSON-ready mapping, stored under "report".

    Raises:
        CalibrationError: the calibration holds values JSON cannot carry exactly.
    """
    d = calibration_to_dict(cal)
    if report is not None:
        d["report"] = report.to_dict() if isinstance(report, CalibrationReport) else report
        d["report"] = _json_ready(d["report"])
    try:
        text = _dumps(d)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"cannot write calibration {path}: {exc}") from exc
    try:
        atomic_write_text(path, text + "\n")
    except OSError as exc:
        raise CalibrationError(f"cannot write calibration {path}: {exc.strerror}") from exc


def _read_json(path: str | Path) -> Any:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise CalibrationFileError("not UTF-8 text", source=str(p)) from None
    except OSError as exc:
        raise CalibrationFileError(f"cannot read: {exc.strerror}", source=str(p)) from exc
    if not text.strip():
        raise CalibrationFileError("file is empty", source=str(p), line=1)

    def bad_constant(name: str) -> float:
        raise CalibrationFileError(f"{name} is not allowed (numbers must be finite)", source=str(p))

    try:
        return json.loads(text, parse_constant=bad_constant)
    except json.JSONDecodeError as exc:
        hint = " (file truncated?)" if exc.pos >= len(text.rstrip()) else ""
        raise CalibrationFileError(
            f"not valid JSON: {exc.msg} at column {exc.colno}{hint}", source=str(p), line=exc.lineno
        ) from None


def load_calibration(path: str | Path) -> SubjectCalibration:
    """Read a calibration file written by :func:`save_calibration`.

    Raises:
        CalibrationFileError: unreadable, corrupt, truncated, other format or version,
            missing or unknown keys, non-finite numbers or invalid values, naming the key.
    """
    return calibration_from_dict(_read_json(path), str(path))


def load_calibration_report(path: str | Path) -> dict[str, Any] | None:
    """The quality report stored in a calibration file, or None."""
    d = _read_json(path)
    rep = d.get("report") if isinstance(d, dict) else None
    return rep if isinstance(rep, dict) else None
