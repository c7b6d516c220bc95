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
    from olearm.sensors.channels import (
        CHANNEL_KINDS,
        CHANNELS,
        DEFAULT_LAYOUT,
        Channel,
        ChannelLayout,
    )
    from olearm.sensors.measurement import (
        AccelMeasurement,
        ChannelModel,
        OleMeasurement,
        measurement_models,
    )
    from olearm.sensors.ole import DEFAULT_OLE_MM_PER_COUNT, OleSensor, ScaleFactorTable
    from olearm.sensors.specific_force import SensorModel
    from olearm.sensors.specific_force_kernel import accel_measurement_kernel

__all__ = [
    "CHANNELS",
    "CHANNEL_KINDS",
    "DEFAULT_LAYOUT",
    "DEFAULT_OLE_MM_PER_COUNT",
    "MAX_GAIN_CONDITION",
    "STANDARD_GRAVITY",
    "AccelErrors",
    "AccelMeasurement",
    "AccelSpec",
    "Channel",
    "ChannelLayout",
    "ChannelModel",
    "OleMeasurement",
    "OleSensor",
    "ScaleFactorTable",
    "SensorModel",
    "accel_measurement_kernel",
    "measurement_models",
    "pitch_roll",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "AccelErrors": ".accel",
        "AccelMeasurement": ".measurement",
        "AccelSpec": ".accel",
        "CHANNELS": ".channels",
        "CHANNEL_KINDS": ".channels",
        "Channel": ".channels",
        "ChannelLayout": ".channels",
        "ChannelModel": ".measurement",
        "DEFAULT_LAYOUT": ".channels",
        "DEFAULT_OLE_MM_PER_COUNT": ".ole",
        "MAX_GAIN_CONDITION": ".accel",
        "OleMeasurement": ".measurement",
        "OleSensor": ".ole",
        "STANDARD_GRAVITY": ".accel",
        "ScaleFactorTable": ".ole",
        "SensorModel": ".specific_force",
        "accel_measurement_kernel": ".specific_force_kernel",
        "measurement_models": ".measurement",
        "pitch_roll": ".accel",
    },
)
