"""Live tracking: replies from the sensor network, step by step into the same EKF.

Replies arrive one node at a time. :class:`LiveTracker` bins them into polling cycles
(by the request's sequence number from the wire, or else by the host time nearest
``t0 + k / rate``); a cycle is processed as soon as every node still alive has answered
in it (a node that has already answered a later cycle skipped this one), or when
replies ``max_wait_cycles`` newer show that the missing ones are not coming. A cycle
nobody answered is predicted through and updated without sensor rows, exactly as the
offline filter does with a step without data.
"""

from __future__ import annotations

import io
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from olearm.arm_urdf import OLE_JOINTS, SENSOR_FRAMES
from olearm.calibration import SubjectCalibration
from olearm.errors import OlearmError
from olearm.estimation.ekf import EkfTracker
from olearm.estimation.filter_model import EkfConfig
from olearm.estimation.smoother import FixedLagWindow
from olearm.model import ArmModel
from olearm.recording import LOCATIONS, DeviceConstants

__all__ = ["AnglesWriter", "LiveEstimate", "LiveTracker"]

_NO_OLE = np.full(3, np.nan)
_NO_F9 = np.full(9, np.nan)
_NO_MASK = np.zeros(6, bool)


@dataclass(frozen=True)
class LiveEstimate:
    """The joint state after one polling cycle.

    Attributes:
        t: cycle time [s] (host clock).
        q: joint angles [rad] (nq,).
        q_sd: their SDs [rad] (nq,).
        nodes: how many nodes answered in the cycle.
        latency_s: host time from the cycle's last reply to this estimate [s].
    """

    t: float
    q: np.ndarray
    q_sd: np.ndarray
    nodes: int
    latency_s: float


class LiveTracker:
    """Turns a stream of (host time, reply) into joint estimates, one cycle at a time.

    Args:
        calibration: the subject's calibration.
        rate_hz: polling rate per node [Hz].
        arm: arm model; the calibration's default arm if None.
        config: EKF tuning.
        device: device constants.
        clock: the host clock the reply times are on [s]; used to measure each
            estimate's latency (NaN without it).
        max_wait_cycles: an incomplete cycle is processed once replies this many cycles
            newer have arrived (complete cycles go at once).
        dead_after_cycles: a node silent for this many cycles is not waited for (its
            absence then costs no latency).
        lag_s: show each cycle this much later [s], fixed-lag smoothed over the cycles that
            came meanwhile (:class:`~olearm.estimation.smoother.FixedLagWindow`; the
            bench's ``fixed_lag`` method); 0: the filter's estimate at once.
    """

    def __init__(
        self,
        calibration: SubjectCalibration,
        rate_hz: float = 100.0,
        *,
        arm: ArmModel | None = None,
        config: EkfConfig | None = None,
        device: DeviceConstants | None = None,
        clock: Callable[[], float] | None = None,
        max_wait_cycles: int = 50,
        dead_after_cycles: int = 10,
        lag_s: float = 0.0,
    ) -> None:
        if not np.isfinite(rate_hz) or rate_hz <= 0:
            raise OlearmError(f"rate_hz must be > 0, got {rate_hz}")
        if not (np.isfinite(lag_s) and lag_s >= 0):
            raise OlearmError(f"lag_s must be >= 0 s, got {lag_s}")
        self.cal = calibration
        self.arm = arm or ArmModel.default(calibration.side, lengths=calibration.lengths)
        self.dt = 1.0 / rate_hz
        self.tracker = EkfTracker(self.arm, config, self.dt)
        self.tracker.warm_up()
        self.lag_steps = round(lag_s * rate_hz)
        self._window: FixedLagWindow[tuple[int, int, float]] | None = None
        if self.lag_steps:
            self._window = FixedLagWindow(
                self.tracker.fm.F, self.lag_steps, self.arm.lower, self.arm.upper
            )
        self.device = device or DeviceConstants()
        self.clock = clock
        self.max_wait_cycles = int(max_wait_cycles)
        self.dead_after_cycles = int(dead_after_cycles)
        self._last_seen = dict.fromkeys((1, 2, 3), -(10**9))
        self._t0: float | None = None
        self._cycle = -1
        self._last_done = -1
        self._pending: dict[int, dict[int, tuple[float, int, tuple[int, int, int]]]] = {}
        self._seq0 = 0
        self.replies = 0
        self.cycles = 0
        self.late_dropped = 0
        self.restarts = 0
        self._silent = 0

    def feed(
        self, t: float, node: int, encoder: int, xyz: tuple[int, int, int], seq: int | None = None
    ) -> list[LiveEstimate]:
        """Add one reply; return the cycles it completes.

        Args:
            t: host receipt time [s].
            node: node id 1-3.
            encoder: OLE counts.
            xyz: accelerometer counts.
            seq: the request's sequence number (the wire's, 16 bits): when given, it
                names the polling cycle exactly; otherwise the cycle is taken from t.

        Returns:
            Finished cycles' estimates (usually zero or one).
        """
        if node not in (1, 2, 3):
            raise OlearmError(f"unknown node {node}")
        self.replies += 1
        if self._t0 is None:
            self._t0 = t
        if seq is None:
            k = int(np.floor((t - self._t0) / self.dt + 0.5))
        else:
            if self._cycle < 0:
                self._seq0 = int(seq)
            ref = max(self._cycle, 0) + self._seq0
            k = ref + ((int(seq) - ref + 32768) % 65536) - 32768 - self._seq0
        out: list[LiveEstimate] = []
        if k <= self._last_done:
            self.late_dropped += 1
            return out
        if self._cycle < 0:
            self._last_seen = dict.fromkeys((1, 2, 3), k)
        self._cycle = max(self._cycle, k)
        self._last_seen[node] = max(self._last_seen[node], k)
        self._pending.setdefault(k, {})[node] = (t, encoder, xyz)
        while self._pending:
            first = min(self._pending)
            # a node's replies arrive in order: one that has answered a later cycle, or has
            # been silent for dead_after_cycles, will not answer this one
            waiting = [
                n
                for n, last in self._last_seen.items()
                if n not in self._pending[first]
                and last <= first
                and self._cycle - last <= self.dead_after_cycles
            ]
            if not waiting or self._cycle - first >= self.max_wait_cycles:
                out.extend(self._finish(first))
            else:
                break
        return out

    def flush(self) -> list[LiveEstimate]:
        """Process the cycles still waiting for replies (and, with a lag, show the cycles
        still in the window, smoothed with what came after them)."""
        out = [e for k in sorted(self._pending) for e in self._finish(k)]
        if self._window is not None:
            out += [self._estimate(tag, x, P) for tag, x, P in self._window.drain()]
        return out

    def _estimate(self, tag: tuple[int, int, float], x: np.ndarray, P: np.ndarray) -> LiveEstimate:
        k, nodes, last_t = tag
        nq = self.arm.nq
        t0 = self._t0 if self._t0 is not None else 0.0
        return LiveEstimate(
            t=t0 + k * self.dt,
            q=x[:nq].copy(),
            q_sd=np.sqrt(np.clip(np.diagonal(P)[:nq], 0.0, None)),
            nodes=nodes,
            latency_s=self.clock() - last_t if self.clock is not None else float("nan"),
        )

    def _finish(self, k: int) -> list[LiveEstimate]:
        replies = self._pending.pop(k)
        ole = np.full(3, np.nan)
        f = np.full((3, 3), np.nan)
        mask = np.zeros(6, bool)
        spec = self.device.accel
        for node, (_t, enc, xyz) in replies.items():
            j = node - 1
            ole[j] = float(self.cal.ole[OLE_JOINTS[j]].counts_to_angle(enc, warn=False))
            counts = np.asarray(xyz, float)
            f[j] = self.cal.accel[SENSOR_FRAMES[j]].counts_to_model_frame(counts, spec.counts_per_g)
            mask[3 + j] = not bool(np.any(spec.saturated(np.asarray(xyz))))
        tr, win = self.tracker, self._window
        mask[:3] = tr.plausible_ole(ole)
        shown: list[tuple[tuple[int, int, float], np.ndarray, np.ndarray]] = []
        restart = False
        if not tr.started:
            tr.start(ole, f, mask)
        else:
            for _ in range(k - self._last_done - 1):  # cycles nobody answered: as offline,
                tr.predict()  # an update without sensor rows (the neutral prior when due)
                x_prior, P_prior = tr.x.copy(), tr.P
                tr.update(_NO_OLE, _NO_F9, _NO_MASK)
                self._silent += 1
                if win is not None:
                    shown += win.push(x_prior, P_prior, tr.x, tr.P, None)
            restart = bool(mask.any()) and self._silent >= tr.restart_steps
            if restart:  # as offline: after a long silence, start afresh from this sample
                tr.start(ole, f, mask)
                self.restarts += 1
            else:
                tr.predict()
        self._silent = 0 if mask.any() else self._silent + 1
        x_prior, P_prior = (tr.x.copy(), tr.P) if win is not None else (tr.x, tr.P)
        res = tr.update(ole, f.ravel(), mask)
        tag = (k, len(replies), max(v[0] for v in replies.values()))
        self._last_done = k
        self.cycles += 1
        if win is None:
            return [self._estimate(tag, res.x, tr.P)]
        shown += win.push(x_prior, P_prior, res.x, tr.P, tag, restart)
        return [self._estimate(*e) for e in shown]

    def feed_rows(
        self, rows: Iterable[tuple[float, str, int, int, int, int, int]]
    ) -> list[LiveEstimate]:
        """Feed recording-style rows (t, location, node, encoder, x, y, z)."""
        out: list[LiveEstimate] = []
        for t, loc, node, enc, x, y, z in rows:
            if LOCATIONS.get(loc) != node:
                raise OlearmError(f"location {loc!r} does not belong to node {node}")
            out.extend(self.feed(t, node, enc, (x, y, z)))
        return out


class AnglesWriter:
    """Appends live estimates to a CSV (``t,<joint>_deg...,<joint>_sd_deg...``), flushed
    per row so a crash loses nothing already estimated."""

    def __init__(self, path: str | Path, joint_names: tuple[str, ...]) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise OlearmError(f"{self.path} exists; refusing to overwrite live output")
        self._fh = open(self.path, "w", buffering=1, encoding="utf-8")
        cols = [f"{j}_deg" for j in joint_names] + [f"{j}_sd_deg" for j in joint_names]
        self._fh.write(",".join(["t", *cols]) + "\n")

    def write(self, est: LiveEstimate) -> None:
        """Append one estimate."""
        buf = io.StringIO()
        vals = np.concatenate([[est.t], np.rad2deg(est.q), np.rad2deg(est.q_sd)])
        buf.write(",".join(f"{v:.6f}" for v in vals) + "\n")
        self._fh.write(buf.getvalue())
        self._fh.flush()

    def close(self) -> None:
        """Close the file."""
        self._fh.close()


def run_live(
    *,
    calibration: SubjectCalibration,
    port: str | None = None,
    simulate: bool = False,
    rate_hz: float = 100.0,
    duration_s: float | None = None,
    recording_path: str | Path | None = None,
    angles_path: str | Path | None = None,
    on_estimate: Callable[[LiveEstimate], None] | None = None,
    sim_counts: dict[int, np.ndarray] | None = None,
    stop: object | None = None,
    max_replies: int | None = None,
    lag_s: float = 0.0,
) -> dict[str, object]:
    """Poll the network, track every cycle, write the recording and the angles as they come.

    Args:
        calibration: the subject's calibration.
        port: serial port of the RF station (e.g. /dev/ttyUSB0), unless ``simulate``.
        simulate: run against the simulated network (nodes, CAN bus, concentrator, pty).
        rate_hz: polling rate per node [Hz].
        duration_s: stop after this long (None: until stopped or the link is lost).
        recording_path: append every reply here (crash-safe), with its JSON sidecar.
        angles_path: append every estimate here.
        on_estimate: called with each estimate (e.g. a live viewer).
        sim_counts: counts per node (N, 4) for the simulated nodes to play.
        stop: a threading.Event that ends the run.
        max_replies: stop after this many replies.
        lag_s: show each cycle this much later, fixed-lag smoothed (see LiveTracker).

    Returns:
        Summary: cycles, replies, latency percentiles [ms] (host receipt -> estimate, and
        node sample -> estimate when simulated), the client's link statistics.
    """
    from olearm.network import NetworkClient, RecordingWriter, SimulatedNetwork, array_source
    from olearm.recording import RecordingMeta, atomic_write_text

    if not simulate and not port:
        raise OlearmError("give a serial port, or simulate=True")
    net = None
    writer = None
    angles = None
    lat_host: list[float] = []
    lat_node: list[float] = []
    try:
        if simulate:
            source = array_source(sim_counts, rate_hz, repeat=True) if sim_counts else None
            net = SimulatedNetwork(source)
            port = net.path
        if recording_path is not None:
            Path(recording_path).parent.mkdir(parents=True, exist_ok=True)
            writer = RecordingWriter(recording_path)
            meta = RecordingMeta(
                rate_hz=rate_hz, side=calibration.side, notes={"source": str(port)}
            )
            atomic_write_text(Path(recording_path).with_suffix(".json"), meta.to_json())
        client = NetworkClient(str(port), rate_hz=rate_hz, recording=writer)
        with client:
            t0 = client.start_monotonic or time.monotonic()
            live = LiveTracker(
                calibration, rate_hz, clock=lambda: time.monotonic() - t0, lag_s=lag_s
            )
            if angles_path is not None:
                angles = AnglesWriter(angles_path, live.arm.joint_names)
            cycle_seqs: list[tuple[int, int]] = []
            done_seqs: deque[list[tuple[int, int]]] = deque()  # per cycle, until shown
            samples = client.samples(
                duration_s=duration_s,
                stop=stop,  # type: ignore[arg-type]
                max_samples=max_replies,
            )
            for sample in samples:
                r = sample.reply
                before = live.cycles
                ests = live.feed(sample.t, r.node, r.encoder, (r.x, r.y, r.z), seq=r.seq)
                if net is not None and live.cycles > before:
                    done_seqs.append(cycle_seqs)
                    done_seqs.extend([] for _ in range(live.cycles - before - 1))
                    cycle_seqs = []
                if net is not None and ests:
                    done = time.monotonic()
                    for _ in ests:
                        for node, seq in done_seqs.popleft() if done_seqs else ():
                            entry = net.sample_log.get(node, seq)
                            if entry is not None:
                                lat_node.append(done - entry[0])
                if net is not None:
                    cycle_seqs.append((r.node, r.seq))
                for est in ests:
                    lat_host.append(est.latency_s)
                    if angles is not None:
                        angles.write(est)
                    if on_estimate is not None:
                        on_estimate(est)
            for est in live.flush():
                lat_host.append(est.latency_s)
                if angles is not None:
                    angles.write(est)
                if on_estimate is not None:
                    on_estimate(est)
            stats = client.stats().as_dict()
    finally:
        if angles is not None:
            angles.close()
        if writer is not None:
            writer.close()
        if net is not None:
            net.close()

    def pct(v: list[float]) -> dict[str, float]:
        if not v:
            return {}
        a = np.asarray(v) * 1e3
        return {p: float(np.percentile(a, int(p[1:]))) for p in ("p50", "p95", "p99")} | {
            "max": float(a.max())
        }

    return {
        "cycles": live.cycles,
        "replies": live.replies,
        "late_dropped": live.late_dropped,
        "restarts": live.restarts,
        "latency_ms_receipt_to_estimate": pct(lat_host),
        "latency_ms_node_sample_to_estimate": pct(lat_node),
        "link": stats,
    }
