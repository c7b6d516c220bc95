"""Calibration files: versioned JSON for a SubjectCalibration and its quality report.

Format ``olearm-calibration`` version 2, units in the key names::

    {"format": "olearm-calibration", "version": 2, "side": "right",
     "provenance": {"kind": "fitted", "session": ..., "olearm_version": ...},
     "segment_lengths_m": {"upper_arm": 0.32, "forearm": 0.25, ...},
     "carrying_angle_rad": 0.19198621771937624,
     "ole": {"elbow_flexion": {"radius_m": 0.025, "mm_per_count": 0.02, "zero_count": -12.5,
             "table": {"radius_m": 0.025, "alpha_c_rad": [...], "dx_c_m": [...]}}, ...},
     "accel": {"forearm_sensor": {"bias_g": [...], "scale": [...], "misalignment": [[...]],
               "R_model_sensor": [[...]]}, ...},
     "report": {...}}

``carrying_angle_rad`` is the model's elbow carrying angle. Version 1 files (olearm before
2026-12-13) are read too: they carried it as an optional ``carrying_angle_deg`` (0 if
absent), whose conversion back to radians was off by an ulp for some angles. Floats are
written by ``repr``, so a round trip gives the same values and the same bytes. Reading
refuses, naming the key and what was expected: other formats or versions, missing, unknown
or repeated keys, wrong types, NaN, infinite or out-of-range numbers, and values the
calibration classes reject. Writes are atomic.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from olearm.anthropometry import SegmentLengths
from olearm.arm_urdf import OLE_JOINTS, SENSOR_FRAMES
from olearm.calibration import AccelCalibration, SubjectCalibration
from olearm.calibration_report import (
    AccelFitReport,
    CalibrationReport,
    HoldReport,
    OleFitReport,
    json_ready,
)
from olearm.errors import CalibrationError, FormatError, OlearmError
from olearm.recording import atomic_write_text
from olearm.sensors.accel import AccelErrors
from olearm.sensors.ole import OleSensor, ScaleFactorTable

__all__ = [
    "FORMAT",
    "READ_VERSIONS",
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
VERSION = 2
READ_VERSIONS = (1, 2)
"""File versions this olearm reads (it writes :data:`VERSION`)."""


class CalibrationFileError(FormatError, CalibrationError):
    """A calibration file is unreadable (both a FormatError and a CalibrationError)."""


def _floats(a: np.ndarray) -> list[Any]:
    out: list[Any] = np.asarray(a, float).tolist()
    return out


def calibration_to_dict(cal: SubjectCalibration) -> dict[str, Any]:
    """The calibration as a JSON-ready dict (format version :data:`VERSION`)."""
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
        "carrying_angle_rad": cal.lengths.carrying_angle,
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
        try:
            v = float(x)
        except OverflowError:
            raise self.fail(key, f"number out of range ({len(str(x))} digits)") from None
        if not math.isfinite(v):
            raise self.fail(key, f"expected a finite number, got {x}")
        return v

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
    """Rebuild a calibration from a parsed version-1 or -2 dict; see the module docstring."""
    rd = _Reader(source)
    top: tuple[str, ...] = (
        "format",
        "version",
        "side",
        "provenance",
        "segment_lengths_m",
        "ole",
        "accel",
    )
    if isinstance(d, dict) and d.get("format") != FORMAT:
        raise rd.fail("format", f"expected {FORMAT!r}, got {d.get('format')!r}")
    version = d.get("version") if isinstance(d, dict) else None
    if isinstance(d, dict) and (type(version) is not int or version not in READ_VERSIONS):
        raise rd.fail(
            "version",
            f"unsupported version {json.dumps(version)} (this olearm reads "
            f"{' and '.join(map(str, READ_VERSIONS))})",
        )
    carry_key = "carrying_angle_rad" if version == VERSION else "carrying_angle_deg"
    if version == VERSION:
        top = (*top, carry_key)
    d = rd.obj(d, "", top, optional=("report",) if version == VERSION else ("report", carry_key))
    prov = d["provenance"]
    if not isinstance(prov, dict) or not all(isinstance(v, str) for v in prov.values()):
        raise rd.fail("provenance", "expected an object of strings")
    names = ("upper_arm", "forearm", "hand", "shoulder_half_width")
    sl = rd.obj(d["segment_lengths_m"], "segment_lengths_m", names)
    try:
        lengths = _build(
            rd, "segment_lengths_m", SegmentLengths,
            *(rd.num(sl[k], f"segment_lengths_m.{k}") for k in names),
        )  # fmt: skip
        if carry_key in d:
            carry = rd.num(d[carry_key], carry_key)
            if carry_key.endswith("_deg"):
                carry = math.radians(carry)
            lengths = _build(rd, carry_key, lambda c: replace(lengths, carrying_angle=c), carry)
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
        d["report"] = json_ready(d["report"])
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

    def unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in pairs:
            if k in out:
                raise CalibrationFileError(f"key {k!r} appears twice in one object", source=str(p))
            out[k] = v
        return out

    try:
        return json.loads(text, parse_constant=bad_constant, object_pairs_hook=unique_keys)
    except RecursionError:
        raise CalibrationFileError("nested too deeply to be a calibration", source=str(p)) from None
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
