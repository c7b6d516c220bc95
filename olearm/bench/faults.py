"""Sensor faults: injected into simulated and real-motion trials, how fast each is flagged
and whether the SDs afterwards still cover the error.

Every fault kind of :mod:`olearm.simulation.faults` is injected on every node of every
trial given, from :func:`fault_start` on. Scored per case and method:

* detection: the first step at or after the start at which a channel the fault hits
  carries a fault flag (:data:`DETECTION_FLAGS`; a gate rejection alone is the normal
  handling of an outlier, not a detection); its delay [s] from when the fault became
  observable (:func:`observable_from`: a frozen encoder on a still joint reads what a good
  one would, until the joint moves);
* afterwards (from 0.5 s after the start): per joint, the share of samples whose error is
  within ±2σ of the reported SD, and the RMSE;
* on the same trials without faults: the share of steps with a fault flag per channel
  (false alarms).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
from tqdm import tqdm

from olearm.arm.model import ArmModel
from olearm.arm.spec import JOINT_NAMES
from olearm.calibration.model import Measurements
from olearm.calibration.subject import SubjectCalibration
from olearm.estimation.config import EkfConfig
from olearm.estimation.estimate import Estimate
from olearm.estimation.health import FLAG_BITS
from olearm.estimation.tracking import track_measurements
from olearm.recording.model import NODES, Recording
from olearm.sensors.channels import DEFAULT_LAYOUT
from olearm.simulation.faults import FAULT_KINDS, SensorFault, affected_channels, inject

__all__ = [
    "DETECTION_FLAGS",
    "FAULT_METHODS",
    "SETTLE_S",
    "FaultTrial",
    "fault_start",
    "observable_from",
    "protocol_fault_trials",
    "run_faults",
    "ue_adl_fault_trials",
]

DETECTION_FLAGS = (
    FLAG_BITS["faulty"]
    | FLAG_BITS["stuck"]
    | FLAG_BITS["jump"]
    | FLAG_BITS["implausible"]
    | FLAG_BITS["saturated"]
    | FLAG_BITS["dead"]
)
"""The flags that count as a fault detected (all but ``gated``)."""
SETTLE_S = 0.5
"""Coverage after a fault is scored from this long after its start [s]."""
OBSERVABLE_OLE_RAD = float(np.deg2rad(2.0))
"""An OLE reading this far from the clean one makes a fault observable [rad]."""
OBSERVABLE_ACCEL_M_S2 = 1.0
"""A specific force this far from the clean one makes a fault observable [m/s²]."""
FAULT_METHODS = ("ekf", "fixed_lag", "smoother")


@dataclass(frozen=True)
class FaultTrial:
    """A trial to inject faults into.

    Attributes:
        name: label.
        recording: its raw recording.
        calibration: the calibration to track with.
        measure: turns a (faulty) recording into measurements (calibration and whatever
            residuals the dataset adds).
        q: true joint angles [rad] (n, nq).
    """

    name: str
    recording: Recording
    calibration: SubjectCalibration
    measure: Callable[[Recording], Measurements]
    q: np.ndarray


def fault_start(recording: Recording) -> float:
    """When the injected fault begins [s]: 3 s in, or a third of a shorter recording."""
    t0 = min(float(s.t[0]) for s in recording.streams.values())
    t1 = max(float(s.t[-1]) for s in recording.streams.values())
    return t0 + min(3.0, (t1 - t0) / 3.0)


def _track(ft: FaultTrial, rec: Recording, method: str, config: EkfConfig | None) -> Estimate:
    cal = ft.calibration
    arm = ArmModel.default(cal.side, lengths=cal.lengths)
    return track_measurements(ft.measure(rec), arm, method, config, calibration=cal)


def observable_from(
    clean: Measurements, faulty: Measurements, channels: Sequence[int], start_s: float
) -> float:
    """When a fault starts to matter [s]: the first step at or after ``start_s`` at which a
    hit channel's reading is gone or departs from the clean one by more than
    :data:`OBSERVABLE_OLE_RAD` / :data:`OBSERVABLE_ACCEL_M_S2`. A frozen encoder on a
    joint that does not move reads what a good one would: it is not a fault to see yet."""
    zc, uc = clean.stacked(DEFAULT_LAYOUT)
    zf, uf = faulty.stacked(DEFAULT_LAYOUT)
    n = min(zc.shape[0], zf.shape[0])
    seen = np.zeros(n, bool)
    for i in channels:
        ch = DEFAULT_LAYOUT.channels[i]
        rows = DEFAULT_LAYOUT.rows(i)
        d = np.linalg.norm(np.nan_to_num(zf[:n, rows] - zc[:n, rows]), axis=1)
        thr = OBSERVABLE_OLE_RAD if ch.kind == "ole" else OBSERVABLE_ACCEL_M_S2
        seen |= (d > thr) | (uc[:n, i] & ~uf[:n, i])
    seen &= np.asarray(clean.t[:n]) >= start_s
    return float(clean.t[int(np.argmax(seen))]) if seen.any() else float("inf")


def _case(
    ft: FaultTrial, fault: SensorFault, methods: Sequence[str], config: EkfConfig | None
) -> dict[str, object]:
    rec = inject(ft.recording, fault)
    channels = [DEFAULT_LAYOUT.index(c) for c in affected_channels(fault)]
    onset = observable_from(ft.measure(ft.recording), ft.measure(rec), channels, fault.start_s)
    out: dict[str, object] = {
        "trial": ft.name,
        "kind": fault.kind,
        "node": fault.node,
        "observable_after_s": onset - fault.start_s,
    }
    for method in methods:
        est = _track(ft, rec, method, config)
        assert est.flags is not None
        n = min(est.t.size, ft.q.shape[0])
        t = est.t[:n]
        after = t >= fault.start_s
        hit = (est.flags[:n, channels] & DETECTION_FLAGS).any(axis=1) & after
        first = float(t[np.argmax(hit)]) if hit.any() else float("inf")
        delay = max(0.0, first - onset) if np.isfinite(onset) else 0.0
        late = t >= fault.start_s + SETTLE_S
        err = est.q[:n][late] - ft.q[:n][late]
        inside = np.abs(err) <= 2.0 * est.q_sd[:n][late]
        cov = np.mean(inside, axis=0)
        out[method] = {
            "_inside": inside,
            "detected": bool(hit.any()) or not np.isfinite(onset),
            "delay_s": delay,
            "flagged_after_start_s": first - fault.start_s,
            "within_2sd_after": dict(zip(JOINT_NAMES, cov.tolist(), strict=True)),
            "rmse_deg_after": dict(
                zip(JOINT_NAMES, np.rad2deg(np.sqrt(np.mean(err**2, axis=0))).tolist(), strict=True)
            ),
        }
    return out


def _false_alarms(ft: FaultTrial, config: EkfConfig | None) -> tuple[np.ndarray, int]:
    est = _track(ft, ft.recording, "ekf", config)
    assert est.flags is not None
    return np.asarray((est.flags & DETECTION_FLAGS) != 0).sum(axis=0), est.t.size


def run_faults(
    trials: Sequence[FaultTrial],
    *,
    kinds: Sequence[str] = FAULT_KINDS,
    nodes: Sequence[int] = tuple(NODES),
    methods: Sequence[str] = FAULT_METHODS,
    config: EkfConfig | None = None,
    progress: bool = False,
) -> dict[str, object]:
    """Inject each fault kind on each node of each trial and score it (module docstring).

    Returns:
        ``{"cases": [...], "by_kind": {kind: {method: {"detected", "delay_s_max",
        "within_2sd_after_min", "worst_joint_after"}}}, "false_alarm_fraction": {channel:
        share}}``.
    """
    cases: list[dict[str, object]] = []
    work = [(ft, k, node) for ft in trials for k in kinds for node in nodes]
    for ft, kind, node in tqdm(work, disable=not progress, desc="faults", unit="case", leave=False):
        fault = SensorFault(kind, node, fault_start(ft.recording), seed=len(cases))
        cases.append(_case(ft, fault, methods, config))
    by_kind: dict[str, object] = {}
    for kind in kinds:
        mine = [c for c in cases if c["kind"] == kind]
        per: dict[str, object] = {}
        for m in methods:
            rs = [c[m] for c in mine]
            cov = np.array([[r["within_2sd_after"][j] for j in JOINT_NAMES] for r in rs])  # type: ignore[index]
            pooled = np.concatenate([r.pop("_inside") for r in rs]).mean(axis=0)  # type: ignore[attr-defined]
            per[m] = {
                "cases": len(rs),
                "detected": int(sum(bool(r["detected"]) for r in rs)),  # type: ignore[index]
                "delay_s_max": float(max(r["delay_s"] for r in rs)),  # type: ignore[index]
                "within_2sd_after": dict(zip(JOINT_NAMES, pooled.tolist(), strict=True)),
                "within_2sd_after_worst_joint": JOINT_NAMES[int(np.argmin(pooled))],
                "within_2sd_after_worst": float(pooled.min()),
                "within_2sd_after_worst_case": float(cov.min()),
            }
        by_kind[kind] = per
    flagged = np.zeros(len(DEFAULT_LAYOUT))
    steps = 0
    for ft in trials:
        f, n = _false_alarms(ft, config)
        flagged += f
        steps += n
    alarms = dict(zip(DEFAULT_LAYOUT.names, (flagged / max(steps, 1)).tolist(), strict=True))
    return {
        "cases": cases,
        "by_kind": by_kind,
        "false_alarm_fraction": alarms,
        "settle_s": SETTLE_S,
    }


def _apply(cal: SubjectCalibration, rec: Recording) -> Measurements:
    return cal.apply(rec, warn=False)


def protocol_fault_trials(subjects: int = 5, seed: int = 2009) -> list[FaultTrial]:
    """The first protocol trial of each simulated subject, with its true calibration."""
    from olearm.simulation.synth import simulate_protocol

    out = []
    for row in simulate_protocol(subjects, 1, seed=seed):
        s = row[0]
        cal = s.truth.calibration
        measure = partial(_apply, cal)
        out.append(
            FaultTrial(
                f"protocol_{s.truth.subject}{s.truth.trial}",
                s.recording,
                cal,
                measure,
                s.truth.traj.q,
            )
        )
    return out


def ue_adl_fault_trials(source: str, task: str = "D", seed: int = 2026) -> list[FaultTrial]:
    """One real-motion trial per UE-ADL subject (the first of ``task``), with the sensor
    synthesis and calibration residuals of :mod:`olearm.bench.ue_adl_loso`."""
    from olearm.bench.ue_adl_loso import processed_subjects, synthesize

    data = processed_subjects(source)
    out = []
    for i, subj in enumerate(sorted(data)):
        k = next(k for k, t in enumerate(data[subj]) if t.name[6] == task)
        lt = synthesize(data[subj][k], [seed, i, k])
        out.append(FaultTrial(lt.name, lt.recording, lt.calibration, lt.measurements, lt.q))
    return out
