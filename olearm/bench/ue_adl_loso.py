"""The ``ue_adl_loso`` benchmark: real arm motion of every UE-ADL subject at hand, scored
leave-one-subject-out.

Data: the raw Vicon files of every right-arm trial (4 tasks x 5 repetitions) of the
subjects in the UE_ADLdatabase folder (by Mia Huang, San Francisco State University,
github.com/MiaH-kin/UE_ADLdatabase, MIT licence; :func:`find_source`), each subject
processed with its own calibration over all its trials (:mod:`olearm.mocap.ue_adl`:
thorax heading from the data, humerus blended with ISB's forearm-plane option, sensor-point
accelerations low-passed at 6 Hz, where the markers' acceleration stops being coherent).
The processed trials are cached (:func:`processed_subjects`).

Sensors (:func:`synthesize`, never tuned to the filter): the measured segment orientations
and sensor-point accelerations drive the simulator (:func:`~olearm.simulation.synth.simulate_mocap`,
default :class:`~olearm.simulation.synth.SensorErrorModel`: OLE skin slip, quantisation,
accelerometer noise 4 mg, soft-tissue wobble, dropped replies); the subject's true
calibration turns the counts back into angles and specific forces, and then what a fitted
calibration leaves is added per trial: OLE gain error SD 2 %, offset SD 0.5°, white noise
0.2° (put into the counts, so that a frozen encoder freezes it too); accelerometer bias
3 mg per axis. The filter is told those SDs
(:data:`INJECTED_UNCERTAINTY`). Truth: the arm model's joint angles fitted to the measured
segment frames, and the measured segment orientations themselves.

Leave-one-subject-out: the only thing fitted to data is the model-mismatch floor of the
reported SDs (:func:`~olearm.bench.scoring.fit_floor`); for each subject it is fitted on the
other subjects' errors and applied to that subject, whose coverage is then scored. The
floors fitted on all subjects are what
:data:`~olearm.estimation.uncertainty.MODEL_MISMATCH_FLOOR_DEG` ships.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from olearm._files import atomic_write_text
from olearm.arm.model import ArmModel
from olearm.arm.spec import JOINT_NAMES, OLE_JOINTS, SEGMENTS, SENSOR_FRAMES
from olearm.bench.scoring import TrialErrors, fit_floor, summarize
from olearm.calibration.model import Measurements
from olearm.calibration.subject import SubjectCalibration
from olearm.calibration.uncertainty import CalibrationUncertainty
from olearm.errors import OlearmError
from olearm.estimation.config import EkfConfig
from olearm.estimation.tracking import track_measurements
from olearm.mocap.trial import MocapTrial
from olearm.recording.model import Recording

__all__ = [
    "FLOOR_TARGET",
    "INJECTED_UNCERTAINTY",
    "LOSO_METHODS",
    "PROCESSING_VERSION",
    "SEED",
    "LosoTrial",
    "find_source",
    "processed_subjects",
    "run_loso",
    "synthesize",
]

SEED = 2026
"""Seed of the sensor synthesis."""
FLOOR_TARGET = 0.95
"""Share of the errors the model-mismatch floor puts within ±2σ on the subjects it is
fitted on."""
LOSO_METHODS = ("ekf", "fixed_lag", "smoother", "paper")
PROCESSING_VERSION = "ue_adl-2026-12-17"
"""Bumped whenever the processing changes: the cache is keyed by it."""

OLE_GAIN_SD = 0.02
OLE_OFFSET_SD_DEG = 0.5
OLE_NOISE_SD_DEG = 0.2
ACCEL_BIAS_SD_G = 0.003
_G = 9.80665
INJECTED_UNCERTAINTY = CalibrationUncertainty(
    dict.fromkeys(OLE_JOINTS, math.radians(OLE_OFFSET_SD_DEG)),
    dict.fromkeys(OLE_JOINTS, OLE_GAIN_SD),
    dict.fromkeys(SENSOR_FRAMES, ACCEL_BIAS_SD_G),  # a bias b tilts the reading by ~b/g rad
)
"""What the synthesis leaves wrong, as the filter is told it."""

_TRIAL = re.compile(r"(ADL\d{3})([A-Z])R(\d+)")
_DYNAMIC_M_S = 0.2


def find_source(path: str | Path | None = None) -> Path | None:
    """The UE_ADLdatabase folder: ``path``, else ``$OLEARM_UE_ADL``, else ``shared/data/ue_adl``
    beside the repository (or the working directory's parent); None if none exists."""
    root = Path(__file__).resolve().parents[2]
    candidates = [path, os.environ.get("OLEARM_UE_ADL")]
    candidates += [
        root.parent / "shared" / "data" / "ue_adl",
        Path.cwd().parent / "shared/data/ue_adl",
    ]
    for c in candidates:
        if c and Path(c).is_dir() and any(Path(c).glob("ADL*/ADL*_static.csv")):
            return Path(c)
    return None


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "olearm" / "ue_adl"


def _key(files: Sequence[Path]) -> str:
    h = hashlib.sha256(PROCESSING_VERSION.encode())
    for f in sorted(files):
        st = f.stat()
        h.update(f"{f.name}:{st.st_size}:{int(st.st_mtime)}".encode())
    return h.hexdigest()[:16]


def _subject_trials(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob("ADL*.csv") if _TRIAL.fullmatch(p.stem))


def processed_subjects(
    source: str | Path,
    *,
    subjects: Sequence[str] | None = None,
    cache: str | Path | None = None,
    progress: bool = False,
) -> dict[str, list[MocapTrial]]:
    """Every right-arm trial of each subject, processed (cached per subject).

    Args:
        source: the UE_ADLdatabase folder (``ADL001/ADL001_static.csv``, ...).
        subjects: which subjects (default: all with a static trial).
        cache: cache folder (default ``$XDG_CACHE_HOME/olearm/ue_adl``); a subject's
            trials are reprocessed when its files or :data:`PROCESSING_VERSION` change.
        progress: progress bar.

    Returns:
        subject -> its trials, in name order.
    """
    from olearm.mocap.trial import load_trial_file, save_trial
    from olearm.mocap.ue_adl import (
        calibrate_subject,
        read_adlinfo,
        subject_carrying_angle,
        trial_from_markers,
    )
    from olearm.mocap.vicon import read_vicon_csv

    src = Path(source)
    found = sorted(p.parent.name for p in src.glob("ADL*/ADL*_static.csv"))
    names = list(subjects) if subjects is not None else found
    missing = [s for s in names if s not in found]
    if missing:
        raise OlearmError(f"{src}: no static trial for subject(s) {missing} (found {found})")
    info_path = src / "ADLinfo.xlsx"
    info = read_adlinfo(info_path) if info_path.exists() else {}
    root = Path(cache) if cache is not None else _cache_dir()
    out: dict[str, list[MocapTrial]] = {}
    for subj in tqdm(names, disable=not progress, desc="ue_adl", unit="subject", leave=False):
        folder = src / subj
        raws = _subject_trials(folder)
        static_csv = folder / f"{subj}_static.csv"
        key = _key([static_csv, *raws])
        where = root / subj / key
        files = [where / f"{p.stem}.npz" for p in raws]
        if where.is_dir() and all(f.exists() for f in files):
            out[subj] = [load_trial_file(f) for f in files]
            continue
        static = read_vicon_csv(static_csv)
        dyn = {p.stem: read_vicon_csv(p) for p in raws}
        cal = calibrate_subject(static, list(dyn.values()))
        carry = subject_carrying_angle(cal, list(dyn.values()))
        trials = [
            trial_from_markers(n, d, cal, participant=info.get(subj), carrying_angle=carry)
            for n, d in dyn.items()
        ]
        where.mkdir(parents=True, exist_ok=True)
        for tr, f in zip(trials, files, strict=True):
            tmp = f.with_suffix(".tmp.npz")
            save_trial(tr, tmp, dtype=np.float64)
            tmp.replace(f)
        atomic_write_text(where / "done.json", json.dumps({"version": PROCESSING_VERSION}))
        out[subj] = trials
    return out


@dataclass(frozen=True)
class LosoTrial:
    """One trial ready to track: its recording, calibration, residuals and truth.

    Attributes:
        name: trial name.
        subject: subject label.
        recording: the simulated raw recording.
        calibration: the calibration to track with (true, with
            :data:`INJECTED_UNCERTAINTY`).
        residual: the injected calibration residuals: ``ole_gain`` (3,), ``ole_offset``
            [rad] (3,), ``ole_noise`` [rad] (n, 3) (in the recording's counts),
            ``accel_bias`` [m/s²] (3, 3).
        q: true joint angles [rad] (n, nq).
        R_segment: measured segment orientations in the thorax frame, (n, 3, 3) each.
        dynamic: samples whose wrist moves faster than 0.2 m/s (n,).
        rest: the mocap's own rest label (n,).
        carrying_angle: the model's carrying angle [rad].
    """

    name: str
    subject: str
    recording: Recording
    calibration: SubjectCalibration
    residual: dict[str, np.ndarray]
    q: np.ndarray
    R_segment: dict[str, np.ndarray]
    dynamic: np.ndarray
    rest: np.ndarray
    carrying_angle: float

    def measurements(self, recording: Recording | None = None) -> Measurements:
        """A recording (this trial's, or one with faults injected into it) calibrated, with
        this trial's residuals added."""
        meas = self.calibration.apply(recording or self.recording, warn=False)
        r = self.residual
        ole = meas.ole_angle * (1.0 + r["ole_gain"]) + r["ole_offset"]
        return replace(meas, ole_angle=ole, f_sensor=meas.f_sensor + r["accel_bias"])

    @property
    def meas(self) -> Measurements:
        """The trial's measurements."""
        return self.measurements()


def synthesize(trial: MocapTrial, seed: int | Sequence[int]) -> LosoTrial:
    """The sensors of a real trial, with what a fitted calibration leaves (module docstring)."""
    from olearm.simulation.synth import simulate_mocap

    rng = np.random.default_rng(seed)
    sim = simulate_mocap(trial, seed=int(rng.integers(2**32)))
    n = sim.truth.traj.t.size
    nj, nf = len(OLE_JOINTS), len(SENSOR_FRAMES)
    residual = {
        "ole_gain": rng.normal(0.0, OLE_GAIN_SD, nj),
        "ole_offset": np.deg2rad(rng.normal(0.0, OLE_OFFSET_SD_DEG, nj)),
        "ole_noise": np.deg2rad(rng.normal(0.0, OLE_NOISE_SD_DEG, (n, nj))),
        "accel_bias": rng.normal(0.0, ACCEL_BIAS_SD_G * _G, (nf, 3)),
    }
    m = min(n, trial.q.shape[0])
    return LosoTrial(
        trial.name,
        trial.name[:6],
        _with_ole_noise(sim.recording, sim.truth.calibration, residual["ole_noise"]),
        replace(sim.truth.calibration, uncertainty=INJECTED_UNCERTAINTY),
        residual,
        np.asarray(trial.q[:m]),
        {s: np.asarray(trial.R_thorax_segment[s][:m]) for s in SEGMENTS},
        np.asarray(sim.truth.hand_speed[:m] > _DYNAMIC_M_S),
        np.asarray(trial.rest[:m] if trial.rest is not None else np.zeros(m, bool)),
        float(trial.carrying_angle),
    )


def _with_ole_noise(rec: Recording, cal: SubjectCalibration, noise: np.ndarray) -> Recording:
    """The recording with the OLE noise [rad] (n, 3) in its counts (through each encoder's
    local counts-per-radian), so that what a fault does to the counts (a frozen encoder reads
    one count) it does to the noise too."""
    streams = dict(rec.streams)
    for k, j in enumerate(OLE_JOINTS):
        node = k + 1
        s = streams[node]
        c = s.encoder.astype(float)
        slope = (cal.ole[j].counts_to_angle(c + 0.5, warn=False)
                 - cal.ole[j].counts_to_angle(c - 0.5, warn=False))  # fmt: skip
        m = min(c.size, noise.shape[0])
        step = np.where(np.abs(slope[:m]) > 0, slope[:m], np.nan)
        add = np.nan_to_num(np.round(noise[:m, k] / step))
        enc = s.encoder.copy()
        enc[:m] = np.rint(c[:m] + add).astype(s.encoder.dtype)
        streams[node] = replace(s, encoder=enc)
    return Recording(streams, rec.meta)


def _segment_errors(q: np.ndarray, lt: LosoTrial) -> np.ndarray:
    from olearm.mocap.ik import segment_rotations

    R = segment_rotations(q, lt.carrying_angle)
    out = np.empty((q.shape[0], len(SEGMENTS)))
    for k, s in enumerate(SEGMENTS):
        rel = np.einsum("nji,njk->nik", R[s], lt.R_segment[s])
        c = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        out[:, k] = np.arccos(c)
    return out


def _track(lt: LosoTrial, method: str) -> TrialErrors:
    arm = ArmModel.default(lt.calibration.side, lengths=lt.calibration.lengths)
    cfg = EkfConfig(model_mismatch_deg={})
    est = track_measurements(lt.meas, arm, method, cfg, calibration=lt.calibration)
    m = lt.q.shape[0]
    q = est.q[:m]
    sd = None if np.isnan(est.q_sd).all() else est.q_sd[:m]
    return TrialErrors(q - lt.q, sd, lt.dynamic, _segment_errors(q, lt), lt.subject)


def run_loso(
    source: str | Path,
    *,
    methods: Sequence[str] = LOSO_METHODS,
    subjects: Sequence[str] | None = None,
    trials_per_subject: int | None = None,
    seed: int = SEED,
    target: float = FLOOR_TARGET,
    cache: str | Path | None = None,
    progress: bool = False,
) -> dict[str, object]:
    """The benchmark (module docstring).

    Args:
        source: the UE_ADLdatabase folder.
        methods: methods to score.
        subjects: which subjects (default all).
        trials_per_subject: only the first trials of each subject (quick runs).
        seed: seed of the sensor synthesis.
        target: the floor's target share within ±2σ.
        cache: processed-trial cache folder.
        progress: progress bars.

    Returns:
        ``{"subjects": [...], "trials": n, "methods": {method: {"pooled": summary,
        "per_subject": {subject: summary}, "floors_deg_all_subjects": {...},
        "floors_deg_per_fold": {...}}}}``; the pooled and per-subject coverage use the
        floors fitted without the subject scored.
    """
    data = processed_subjects(source, subjects=subjects, cache=cache, progress=progress)
    names = sorted(data)
    if len(names) < 2:
        raise OlearmError(f"leave-one-subject-out needs two subjects or more, got {names}")
    ready: list[LosoTrial] = []
    for i, s in enumerate(names):
        for k, tr in enumerate(data[s][:trials_per_subject]):
            ready.append(synthesize(tr, [seed, i, k]))
    out: dict[str, object] = {"subjects": names, "trials": len(ready), "seed": seed}
    res: dict[str, object] = {}
    for method in methods:
        errs = [
            _track(lt, method)
            for lt in tqdm(ready, disable=not progress, desc=method, unit="trial", leave=False)
        ]
        res[method] = _loso_summary(errs, names, target)
    out["methods"] = res
    out["floor_target"] = target
    out["rest_fraction_mocap"] = float(np.mean(np.concatenate([lt.rest for lt in ready])))
    return out


def _loso_summary(errs: list[TrialErrors], names: list[str], target: float) -> dict[str, object]:
    by = {s: [e for e in errs if e.subject == s] for s in names}
    has_sd = all(e.sd is not None for e in errs)
    summary: dict[str, object] = {}
    per_subject: dict[str, object] = {}
    folds: dict[str, dict[str, float]] = {}
    scored: list[TrialErrors] = []
    for s in names:
        floor = None
        if has_sd:
            others = [e for e in errs if e.subject != s]
            floor = fit_floor(
                np.concatenate([e.err for e in others]),
                np.concatenate([e.sd for e in others if e.sd is not None]),
                target,
            )
            folds[s] = {j: float(np.rad2deg(f)) for j, f in zip(JOINT_NAMES, floor, strict=True)}
            scored += [
                replace(e, sd=np.sqrt(np.square(e.sd) + np.square(floor)))
                for e in by[s]
                if e.sd is not None
            ]
        per_subject[s] = summarize(by[s], JOINT_NAMES, SEGMENTS, floor)
    summary["pooled"] = summarize(scored if has_sd else errs, JOINT_NAMES, SEGMENTS)
    summary["per_subject"] = per_subject
    if has_sd:
        summary["floors_deg_per_fold"] = folds
        all_floor = fit_floor(
            np.concatenate([e.err for e in errs]),
            np.concatenate([e.sd for e in errs if e.sd is not None]),
            target,
        )
        summary["floors_deg_all_subjects"] = {
            j: round(float(np.rad2deg(f)), 2) for j, f in zip(JOINT_NAMES, all_floor, strict=True)
        }
        summary["pooled_without_floor"] = summarize(errs, JOINT_NAMES, SEGMENTS)
    return summary
