"""A subject's calibration: how raw counts become joint angles and specific forces.

:class:`SubjectCalibration` holds, per OLE joint, an :class:`~olearm.sensors.OleSensor`
(zero offset, joint radius, eq. 3 table) and, per module, the accelerometer's bias, scale
and cross-axis errors plus its mounting rotation ``R_model_sensor`` (the true module frame
relative to the model's nominal sensor frame). :meth:`SubjectCalibration.apply` turns a
recording into :class:`Measurements` in the model's frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from olearm.anthropometry import SegmentLengths
from olearm.arm_urdf import OLE_JOINTS, SENSOR_FRAMES
from olearm.errors import OlearmError, ShapeError, UnknownNameError
from olearm.recording import AlignedSamples, DeviceConstants, Recording
from olearm.sensors.accel import STANDARD_GRAVITY, AccelErrors
from olearm.sensors.ole import OleSensor

if TYPE_CHECKING:
    from collections.abc import Mapping
    from pathlib import Path

    from olearm.calibration_io import CalibrationReport

__all__ = [
    "NOMINAL_OLE_RADIUS_M",
    "AccelCalibration",
    "Measurements",
    "SubjectCalibration",
]

NOMINAL_OLE_RADIUS_M: dict[str, float] = {
    "shoulder_plane": 0.040,
    "elbow_flexion": 0.025,
    "wrist_flexion": 0.020,
}
"""Nominal joint radii R of eq. 1 [m], before any per-subject fit."""


@dataclass(frozen=True)
class AccelCalibration:
    """One module's accelerometer calibration.

    Attributes:
        errors: bias / scale / cross-axis errors of the device (in g).
        R_model_sensor: rotation of the real module frame in the model's sensor frame.
    """

    errors: AccelErrors = field(default_factory=AccelErrors)
    R_model_sensor: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        R = np.asarray(self.R_model_sensor, float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6):
            raise OlearmError("R_model_sensor must be a 3x3 rotation matrix")
        if np.linalg.det(R) < 0:
            raise OlearmError("R_model_sensor must be a proper rotation (det +1)")
        object.__setattr__(self, "R_model_sensor", R)

    def counts_to_model_frame(self, counts: np.ndarray, counts_per_g: float) -> np.ndarray:
        """Raw counts (..., 3) -> specific force in the model sensor frame [m/s²]."""
        f_g = self.errors.correct(np.asarray(counts, float) / counts_per_g)
        return (f_g @ self.R_model_sensor.T) * STANDARD_GRAVITY

    def model_frame_to_g(self, f_model: np.ndarray) -> np.ndarray:
        """Specific force in the model sensor frame [m/s²] -> device reading [g]."""
        f_true = np.asarray(f_model, float) @ self.R_model_sensor
        return self.errors.apply(f_true / STANDARD_GRAVITY)


@dataclass(frozen=True)
class Measurements:
    """Calibrated measurements on the polling grid.

    Attributes:
        t: step times [s], (m,).
        ole_angle: OLE joint angles [rad], NaN where absent, (m, 3) in OLE_JOINTS order.
        f_sensor: specific force in the model sensor frames [m/s²], NaN where absent,
            (m, 3, 3) in SENSOR_FRAMES order.
        accel_saturated: module reading hit a rail (not to be trusted), (m, 3).
        present: node replied, (m, 3).
    """

    t: np.ndarray
    ole_angle: np.ndarray
    f_sensor: np.ndarray
    accel_saturated: np.ndarray
    present: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t, float)
        if t.ndim != 1:
            raise ShapeError("Measurements.t", "(m,)", t.shape)
        m = t.size
        for name, shape in (
            ("ole_angle", (m, 3)),
            ("f_sensor", (m, 3, 3)),
            ("accel_saturated", (m, 3)),
            ("present", (m, 3)),
        ):
            a = np.asarray(getattr(self, name))
            if a.shape != shape:
                raise ShapeError(f"Measurements.{name}", str(shape), a.shape)


@dataclass(frozen=True)
class SubjectCalibration:
    """Everything needed to turn one subject's raw counts into SI measurements.

    Attributes:
        ole: OLE joint name -> sensor model.
        accel: sensor frame name -> accelerometer calibration.
        lengths: segment lengths [m].
        side: "right" or "left".
        provenance: where this calibration came from.
    """

    ole: dict[str, OleSensor]
    accel: dict[str, AccelCalibration]
    lengths: SegmentLengths = field(default_factory=SegmentLengths)
    side: str = "right"
    provenance: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for j in self.ole:
            if j not in OLE_JOINTS:
                raise UnknownNameError("OLE joint", j, list(OLE_JOINTS))
        for f in self.accel:
            if f not in SENSOR_FRAMES:
                raise UnknownNameError("sensor frame", f, list(SENSOR_FRAMES))
        missing = [j for j in OLE_JOINTS if j not in self.ole] + [
            f for f in SENSOR_FRAMES if f not in self.accel
        ]
        if missing:
            raise OlearmError(f"calibration lacks entries for {missing}")

    @classmethod
    def nominal(
        cls,
        lengths: SegmentLengths | None = None,
        side: str = "right",
        device: DeviceConstants | None = None,
    ) -> SubjectCalibration:
        """Uncalibrated defaults: nominal radii, SF = 1, zero at count 0, ideal accelerometers."""
        dev = device or DeviceConstants()
        return cls(
            ole={j: OleSensor(NOMINAL_OLE_RADIUS_M[j], dev.ole_mm_per_count) for j in OLE_JOINTS},
            accel={f: AccelCalibration() for f in SENSOR_FRAMES},
            lengths=lengths or SegmentLengths(),
            side=side,
            provenance={"kind": "nominal"},
        )

    def save(
        self, path: str | Path, report: CalibrationReport | Mapping[str, Any] | None = None
    ) -> None:
        """Write this calibration as JSON; see :func:`olearm.calibration_io.save_calibration`."""
        from olearm.calibration_io import save_calibration

        save_calibration(self, path, report)

    @classmethod
    def load(cls, path: str | Path) -> SubjectCalibration:
        """Read a calibration JSON file; see :func:`olearm.calibration_io.load_calibration`."""
        from olearm.calibration_io import load_calibration

        return load_calibration(path)

    def apply(
        self, rec: Recording | AlignedSamples, device: DeviceConstants | None = None
    ) -> Measurements:
        """Counts -> calibrated measurements on the polling grid.

        Args:
            rec: a recording (binned with its own rate) or already aligned samples.
            device: device constants; the recording's own if None.

        Returns:
            The measurements.
        """
        if isinstance(rec, Recording):
            dev = device or rec.meta.device
            al = rec.aligned()
        else:
            dev = device or DeviceConstants()
            al = rec
        ole = np.full(al.encoder.shape, np.nan)
        for k, j in enumerate(OLE_JOINTS):
            ok = al.present[:, k]
            ole[ok, k] = self.ole[j].counts_to_angle(al.encoder[ok, k])
        f = np.full(al.accel.shape, np.nan)
        spec = dev.accel
        sat = np.zeros(al.present.shape, bool)
        for k, name in enumerate(SENSOR_FRAMES):
            ok = al.present[:, k]
            counts = al.accel[ok, k, :]
            f[ok, k, :] = self.accel[name].counts_to_model_frame(counts, spec.counts_per_g)
            sat[ok, k] = np.any(spec.saturated(counts), axis=1)
        return Measurements(al.t, ole, f, sat, al.present.copy())
