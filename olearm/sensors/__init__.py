"""Sensor models: the OLE (eqs. 1-3), the accelerometer (eq. 4, counts <-> g, the specific
force on the arm model) and the channel list from which the estimator's measurement layout
is built.

Names load their module on first use (``import olearm.sensors`` is cheap).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from olearm._package import lazy_exports

if TYPE_CHECKING:
    from olearm.sensors.accel import (
        MAX_GAIN_CONDITION,
        STANDARD_GRAVITY,
        AccelErrors,
        AccelSpec,
        pitch_roll,
    )
    from olearm.sensors.ole import DEFAULT_OLE_MM_PER_COUNT, OleSensor, ScaleFactorTable

__all__ = [
    "DEFAULT_OLE_MM_PER_COUNT",
    "MAX_GAIN_CONDITION",
    "STANDARD_GRAVITY",
    "AccelErrors",
    "AccelSpec",
    "OleSensor",
    "ScaleFactorTable",
    "pitch_roll",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "AccelErrors": ".accel",
        "AccelSpec": ".accel",
        "DEFAULT_OLE_MM_PER_COUNT": ".ole",
        "MAX_GAIN_CONDITION": ".accel",
        "OleSensor": ".ole",
        "STANDARD_GRAVITY": ".accel",
        "ScaleFactorTable": ".ole",
        "pitch_roll": ".accel",
    },
)
