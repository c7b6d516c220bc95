"""olearm: 7-DOF human arm joint state from a wearable OLE + accelerometer tracker.

The public API, imported lazily (``import olearm`` stays cheap; each name loads its module
on first use)::

    olearm.ArmModel, olearm.SegmentLengths            # the Pinocchio arm model
    olearm.Recording, olearm.read_recording, olearm.write_recording, olearm.RecordingMeta
    olearm.SubjectCalibration, olearm.calibrate, olearm.load_calibration
    olearm.track, olearm.Estimate, olearm.EkfConfig, olearm.METHODS
    olearm.simulate_protocol, olearm.simulate_trajectory
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from olearm.errors import CalibrationError, FormatError, OlearmError, ShapeError, UnknownNameError

__version__ = "0.1.0"

_LAZY = {
    "ArmModel": "olearm.model",
    "SegmentLengths": "olearm.anthropometry",
    "Recording": "olearm.recording",
    "RecordingMeta": "olearm.recording",
    "read_recording": "olearm.recording",
    "write_recording": "olearm.recording",
    "SubjectCalibration": "olearm.calibration",
    "calibrate": "olearm.calibration_fit",
    "load_calibration": "olearm.calibration_io",
    "track": "olearm.estimation.track",
    "METHODS": "olearm.estimation.track",
    "Estimate": "olearm.estimation.estimate",
    "EkfConfig": "olearm.estimation.filter_model",
    "simulate_protocol": "olearm.simulate",
    "simulate_trajectory": "olearm.simulate",
}

__all__ = [
    "METHODS",
    "ArmModel",
    "CalibrationError",
    "EkfConfig",
    "Estimate",
    "FormatError",
    "OlearmError",
    "Recording",
    "RecordingMeta",
    "SegmentLengths",
    "ShapeError",
    "SubjectCalibration",
    "UnknownNameError",
    "__version__",
    "calibrate",
    "load_calibration",
    "read_recording",
    "simulate_protocol",
    "simulate_trajectory",
    "track",
    "write_recording",
]

if TYPE_CHECKING:
    from olearm.anthropometry import SegmentLengths
    from olearm.calibration import SubjectCalibration
    from olearm.calibration_fit import calibrate
    from olearm.calibration_io import load_calibration
    from olearm.estimation.estimate import Estimate
    from olearm.estimation.filter_model import EkfConfig
    from olearm.estimation.track import METHODS, track
    from olearm.model import ArmModel
    from olearm.recording import Recording, RecordingMeta, read_recording, write_recording
    from olearm.simulate import simulate_protocol, simulate_trajectory


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'olearm' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
