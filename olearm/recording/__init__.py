"""Recordings: the data model (replies per node, device constants, the polling grid), the
one CSV codec (shared with the network recorder), and readers and writers chosen by suffix.

Names load their module on first use (``import olearm.recording`` is cheap).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from olearm._package import lazy_exports

if TYPE_CHECKING:
    from olearm.recording.codec import HEADER, read_recording, write_recording
    from olearm.recording.model import (
        LOCATIONS,
        NODES,
        AlignedSamples,
        DeviceConstants,
        NodeStream,
        Recording,
        RecordingMeta,
    )

__all__ = [
    "HEADER",
    "LOCATIONS",
    "NODES",
    "AlignedSamples",
    "DeviceConstants",
    "NodeStream",
    "Recording",
    "RecordingMeta",
    "read_recording",
    "write_recording",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "AlignedSamples": ".model",
        "DeviceConstants": ".model",
        "HEADER": ".codec",
        "LOCATIONS": ".model",
        "NODES": ".model",
        "NodeStream": ".model",
        "Recording": ".model",
        "RecordingMeta": ".model",
        "read_recording": ".codec",
        "write_recording": ".codec",
    },
    {
        "atomic_write_text": "olearm._files",
    },
)
