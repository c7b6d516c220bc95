"""The tracker's sensor network (Nguyen et al. 2009, §III): wire codec, host client,
crash-safe recording writer, and a simulated CAN network behind a pseudo-terminal.

See ``docs/network.md`` for the wire format and the fault model.
"""

from __future__ import annotations

from .bench import run_network_bench
from .client import LinkLostError, NetworkClient, Sample
from .codec import (
    FrameDecoder,
    Reply,
    Request,
    RequestDecoder,
    decode_reply,
    decode_request,
    encode_frame,
)
from .faults import FaultConfig, FaultLog
from .recorder import HEADER, RecordingContents, RecordingRow, RecordingWriter, read_recording
from .sim import SimulatedNetwork, array_source, synthetic_source
from .stats import ClientStats, NodeStats

__all__ = [
    "HEADER",
    "ClientStats",
    "FaultConfig",
    "FaultLog",
    "FrameDecoder",
    "LinkLostError",
    "NetworkClient",
    "NodeStats",
    "RecordingContents",
    "RecordingRow",
    "RecordingWriter",
    "Reply",
    "Request",
    "RequestDecoder",
    "Sample",
    "SimulatedNetwork",
    "array_source",
    "decode_reply",
    "decode_request",
    "encode_frame",
    "read_recording",
    "run_network_bench",
    "synthetic_source",
]
