"""The parts of a calibration and what it produces: one module's accelerometer calibration
(:class:`AccelCalibration`: bias, scale, cross-axis and the mounting rotation
``R_model_sensor``, the true module frame in the model's nominal sensor frame), the nominal
OLE radii, and the calibrated measurements on the polling grid (:class:`Measurements`,
what :meth:`olearm.calibration.subject.SubjectCalibration.apply` makes of a recording and
the estimators take).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from olearm.arm.spec import MODULES, OLE_JOINTS, SENSOR_FRAMES
from olearm.errors import OlearmError, ShapeError, UnknownNameError
from olearm.sensors.accel import STANDARD_GRAVITY, AccelErrors
from olearm.sensors.channels import DEFAULT_LAYOUT, ChannelLayout

__all__ = [
    "NOMINAL_OLE_RADIUS_M",
    "AccelCalibration",
    "Measurements",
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


_MODULE_OF_NODE = {m.node: i for i, m in enumerate(MODULES)}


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

    def stacked(self, layout: ChannelLayout = DEFAULT_LAYOUT) -> tuple[np.ndarray, np.ndarray]:
        """The measurements as the estimator stacks them, channel by channel.

        Args:
            layout: the channels.

        Returns:
            z (m, layout.n_rows), NaN where absent, in the channels' units; and usable
            (m, len(layout)): the node replied and the reading is finite (and, for an
            accelerometer, not saturated).
        """
        m = np.asarray(self.t).size
        z = np.full((m, layout.n_rows), np.nan)
        usable = np.zeros((m, len(layout)), bool)
        for i, c in enumerate(layout.channels):
            rows = layout.rows(i)
            node = _MODULE_OF_NODE[c.node]
            if c.kind == "ole":
                k = OLE_JOINTS.index(c.target)
                z[:, rows] = self.ole_angle[:, k : k + 1]
                usable[:, i] = self.present[:, node] & np.isfinite(self.ole_angle[:, k])
            elif c.kind == "accel":
                k = SENSOR_FRAMES.index(c.target)
                z[:, rows] = self.f_sensor[:, k]
                finite = np.all(np.isfinite(self.f_sensor[:, k]), axis=1)
                usable[:, i] = self.present[:, node] & finite & ~self.accel_saturated[:, k]
            else:
                raise UnknownNameError("channel kind", c.kind, ["ole", "accel"])
        return z, usable

    def channel_saturated(self, layout: ChannelLayout = DEFAULT_LAYOUT) -> np.ndarray:
        """(m, len(layout)): the channels whose reading hit a rail (accelerometers only)."""
        out = np.zeros((np.asarray(self.t).size, len(layout)), bool)
        for i, c in enumerate(layout.channels):
            if c.kind == "accel":
                k = SENSOR_FRAMES.index(c.target)
                out[:, i] = self.present[:, _MODULE_OF_NODE[c.node]] & self.accel_saturated[:, k]
        return out
