"""Fit ``olearm.estimation.uncertainty.DEGRADED_SD_FACTOR`` on the fault benchmark's cases.

Usage::

    python tools/fit_degraded_sd.py [--source ../shared/data/ue_adl] [--target 0.95]
        [--out factors.json]

Every fault kind of :mod:`olearm.simulation.faults` is injected on every node of the fault
benchmark's trials (:func:`olearm.bench.faults.protocol_fault_trials`, five simulated
protocol subjects, and :func:`olearm.bench.faults.ue_adl_fault_trials`, one real-motion
trial of each UE-ADL subject) and tracked by each method with the factors switched off.
From 0.5 s after the fault's start, wherever a channel is out (flagged
:data:`~olearm.estimation.health.OUT_BITS`), each joint's |error| / (2 · reported SD) is
pooled; the factor is its ``target`` quantile (at least 1). Printed: the factors fitted on
all trials, and the coverage (share within ±2σ) by dataset and kind that factors give when
each UE-ADL subject is scored with factors fitted without it (the protocol trials with the
factors fitted on all).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import olearm.estimation.uncertainty as unc
from olearm.arm.model import ArmModel
from olearm.arm.spec import JOINT_NAMES
from olearm.bench.faults import (
    SETTLE_S,
    FaultTrial,
    fault_start,
    protocol_fault_trials,
    ue_adl_fault_trials,
)
from olearm.bench.ue_adl_loso import find_source
from olearm.estimation.health import OUT_BITS
from olearm.estimation.tracking import track_measurements
from olearm.recording.model import NODES
from olearm.sensors.channels import DEFAULT_LAYOUT
from olearm.simulation.faults import FAULT_KINDS, SensorFault, inject

METHODS = ("ekf", "fixed_lag", "smoother")


def collect(trials: list[tuple[str, str, FaultTrial]]) -> list[dict]:
    """Per case and method: errors, SDs without factors and channels out, after settling."""
    unc.DEGRADED_SD_FACTOR = {}  # the SDs the factors apply to
    cases = []
    for ds, subject, ft in trials:
        arm = ArmModel.default(ft.calibration.side, lengths=ft.calibration.lengths)
        for kind in FAULT_KINDS:
            for node in NODES:
                fault = SensorFault(kind, node, fault_start(ft.recording))
                meas = ft.measure(inject(ft.recording, fault))
                for method in METHODS:
                    est = track_measurements(meas, arm, method, calibration=ft.calibration)
                    assert est.flags is not None
                    n = min(est.t.size, ft.q.shape[0])
                    late = est.t[:n] >= fault.start_s + SETTLE_S
                    cases.append(
                        {
                            "ds": ds, "subject": subject, "kind": kind, "method": method,
                            "err": (est.q[:n] - ft.q[:n])[late], "sd": est.q_sd[:n][late],
                            "out": ((est.flags[:n] & OUT_BITS) != 0)[late],
                        }
                    )  # fmt: skip
        print(f"{ds} {ft.name}: {len(cases)} cases", flush=True)
    return cases


def fit(cases: list[dict], method: str, target: float) -> np.ndarray:
    """Factors (n_channels, nq) of one method."""
    F = np.ones((len(DEFAULT_LAYOUT), len(JOINT_NAMES)))
    for c in range(len(DEFAULT_LAYOUT)):
        r = [
            np.abs(x["err"][x["out"][:, c]]) / (2 * x["sd"][x["out"][:, c]])
            for x in cases
            if x["method"] == method and x["out"][:, c].any()
        ]
        if r:
            F[c] = np.maximum(1.0, np.quantile(np.concatenate(r), target, axis=0))
    return F


def covered(x: dict, F: np.ndarray) -> np.ndarray:
    factor = np.where(x["out"][:, :, None], F[None], 1.0).max(axis=1)
    return np.abs(x["err"]) <= 2 * x["sd"] * factor


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--source", default=None, help="the UE_ADLdatabase folder")
    ap.add_argument("--target", type=float, default=0.95)
    ap.add_argument("--out", type=Path, default=None, help="write the factors (JSON)")
    args = ap.parse_args()
    src = find_source(args.source)
    trials = [("protocol", "protocol", ft) for ft in protocol_fault_trials()]
    if src is not None:
        trials += [("ue_adl", ft.name[:6], ft) for ft in ue_adl_fault_trials(str(src))]
    cases = collect(trials)
    table: dict[str, dict[str, dict[str, float]]] = {}
    for method in METHODS:
        F_all = fit(cases, method, args.target)
        rows = {}
        for c, ch in enumerate(DEFAULT_LAYOUT.names):
            fs = zip(JOINT_NAMES, F_all[c], strict=True)
            row = {j: round(float(f), 2) for j, f in fs if f >= 1.005}
            if row:
                rows[ch] = row
        table[method] = rows
        inside: dict[tuple[str, str], list[np.ndarray]] = {}
        for x in cases:
            if x["method"] != method:
                continue
            F = F_all
            if x["ds"] == "ue_adl":  # scored with factors fitted without its subject
                F = fit([c for c in cases if c["subject"] != x["subject"]], method, args.target)
            inside.setdefault((x["ds"], x["kind"]), []).append(covered(x, F))
        for (ds, kind), v in sorted(inside.items()):
            cov = np.concatenate(v).mean(axis=0)
            worst = JOINT_NAMES[int(cov.argmin())]
            print(f"{method:9s} {ds:8s} {kind:15s} worst joint {worst:18s} {cov.min():.3f}")
    print(json.dumps(table, indent=2))
    if args.out is not None:
        args.out.write_text(json.dumps(table, indent=2) + "\n")


if __name__ == "__main__":
    main()
