"""olearm: 7-DOF human arm joint state from a wearable OLE + accelerometer tracker."""

from __future__ import annotations

from olearm.errors import CalibrationError, FormatError, OlearmError, ShapeError, UnknownNameError

__version__ = "0.1.0"

__all__ = [
    "CalibrationError",
    "FormatError",
    "OlearmError",
    "ShapeError",
    "UnknownNameError",
    "__version__",
]
