"""End-to-end benchmark of the network path on the simulator.

Latency is measured from the moment a simulated node sampled its sensors (taken from the
simulator's side channel, not the wire) to the moment the host client handed the decoded
reply over, i.e. node CAN reply -> concentrator -> pty -> decode -> match -> record.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from olearm.errors import OlearmError

from .client import NetworkClient, Sample
from .faults import FaultConfig
from .recorder import RecordingWriter
from .sim import SimulatedNetwork, synthetic_source

__all__ = ["run_network_bench"]


def run_network_bench(
    duration_s: float = 5.0,
    rate_hz: float = 100.0,
    *,
    faults: FaultConfig | None = None,
    record: bool = True,
    fsync: bool = False,
    on_sample: Callable[[Sample], None] | None = None,
) -> dict[str, Any]:
    """Run the client against the simulated network and measure latency, rate and loss.

    Args:
        duration_s: polling time (s).
        rate_hz: request rate per node (Hz).
        faults: faults to inject (none by default).
        record: also write every reply to a temporary recording CSV (as in real use).
        fsync: fsync each recorded row.
        on_sample: extra per-sample work (e.g. an estimator step), included in the timing
            of later samples but not in the latency of the sample it processes.

    Returns:
        A dict with ``latency_ms`` (``p50``, ``p95``, ``p99``, ``max``, ``mean``, ``n``),
        ``rate_hz`` per node (accepted replies per second), ``sent``, ``received`` and
        ``lost`` per node (``lost = sent - received``), ``lost_total``, ``faults``
        (injected, per kind), ``stats`` (the client's :meth:`ClientStats.as_dict`),
        ``duration_s`` and ``rate_hz_requested``.

    Raises:
        OlearmError: bad arguments, or a simulator thread failed.
    """
    if duration_s <= 0:
        raise OlearmError(f"duration_s must be > 0 s, got {duration_s}")
    latencies: list[float] = []
    with tempfile.TemporaryDirectory(prefix="olearm-bench-") as tmp:
        writer = RecordingWriter(Path(tmp) / "bench.csv", fsync=fsync) if record else None
        try:
            with SimulatedNetwork(synthetic_source(), faults=faults) as net:
                client = NetworkClient(net.path, rate_hz=rate_hz, recording=writer)
                with client:
                    t0 = client.start_monotonic
                    assert t0 is not None
                    for sample in client.samples(duration_s=duration_s):
                        entry = net.sample_log.get(sample.reply.node, sample.reply.seq)
                        if entry is not None:
                            latencies.append(t0 + sample.t - entry[0])
                        if on_sample is not None:
                            on_sample(sample)
                    stats = client.stats()
                errors = net.errors
                fault_log = net.fault_log
        finally:
            if writer is not None:
                writer.close()
    if errors:
        raise OlearmError(f"simulator thread failed: {errors[0]!r}")
    lat_ms = np.asarray(latencies) * 1e3
    latency = (
        {
            "p50": float(np.percentile(lat_ms, 50)),
            "p95": float(np.percentile(lat_ms, 95)),
            "p99": float(np.percentile(lat_ms, 99)),
            "max": float(lat_ms.max()),
            "mean": float(lat_ms.mean()),
            "n": int(lat_ms.size),
        }
        if lat_ms.size
        else {"n": 0}
    )
    nodes = stats.nodes
    return {
        "duration_s": stats.elapsed_s,
        "rate_hz_requested": rate_hz,
        "latency_ms": latency,
        "rate_hz": {n: ns.received / stats.elapsed_s for n, ns in nodes.items()},
        "sent": {n: ns.sent for n, ns in nodes.items()},
        "received": {n: ns.received for n, ns in nodes.items()},
        "lost": {n: ns.sent - ns.received for n, ns in nodes.items()},
        "lost_total": sum(ns.sent - ns.received for ns in nodes.values()),
        "faults": {
            kind: counts
            for kind, counts in vars(fault_log).items()
            if kind != "events" and (sum(counts.values()) if isinstance(counts, dict) else counts)
        },
        "stats": stats.as_dict(),
        "cpu_count": os.cpu_count(),
    }
