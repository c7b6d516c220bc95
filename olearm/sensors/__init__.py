"""Sensor models: the OLE (eqs. 1-3) and the accelerometer (eq. 4, counts <-> g)."""

from olearm.sensors.accel import STANDARD_GRAVITY, AccelErrors, AccelSpec, pitch_roll
from olearm.sensors.ole import DEFAULT_OLE_MM_PER_COUNT, OleSensor, ScaleFactorTable

__all__ = [
    "DEFAULT_OLE_MM_PER_COUNT",
    "STANDARD_GRAVITY",
    "AccelErrors",
    "AccelSpec",
    "OleSensor",
    "ScaleFactorTable",
    "pitch_roll",
]
