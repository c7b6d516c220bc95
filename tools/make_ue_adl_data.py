"""Derive the shipped olearm/data/ue_adl/*.npz clips from the raw UE_ADLdatabase Vicon files.

Source: UE_ADLdatabase by Mia Huang, San Francisco State University
(github.com/MiaH-kin/UE_ADLdatabase, commit d196e59b, 2021-12-29), MIT licence.

Usage::

    python tools/make_ue_adl_data.py [--source /work/shared/data/ue_adl] [--out DIR]
        [--excerpt tests/data/ue_adl_raw] [--report report.json]

Only the shipped clips (:data:`TRIALS`) are written, as float32 ``<trial>.npz``. Each
subject of :data:`TRIALS` gets one calibration (:func:`olearm.mocap.ue_adl.calibrate_subject`:
GH centre, forearm length; and the carrying angle) from ALL of that subject's raw dynamic
trials (``<subject><task>R<k>.csv``). The upstream LICENSE is copied next to the clips.
``--excerpt`` rewrites the raw test excerpt, ``--report`` writes the numbers quoted in
docs/ue_adl.md (JSON).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from olearm.arm.spec import JOINT_NAMES, SEGMENTS  # noqa: E402
from olearm.mocap.frames import (  # noqa: E402
    ArmFrames,
    arm_frames,
    cluster_poses,
    lab_to_thorax,
    thorax_heading,
)
from olearm.mocap.ik import (  # noqa: E402
    JOINT_LIMITS_DEG,
    fit_joint_angles,
    segment_rotations,
    sensor_points,
)
from olearm.mocap.ik_batch import batch_ik, fit_carrying_angle_batch  # noqa: E402
from olearm.mocap.markers import differentiate, functional_joint_centre, lowpass  # noqa: E402
from olearm.mocap.trial import MocapTrial, load_trial_file, save_trial  # noqa: E402
from olearm.mocap.ue_adl import (  # noqa: E402
    ACCEL_CUTOFF_HZ,
    ClusterCalibration,
    calibrate_subject,
    read_adlinfo,
    subject_carrying_angle,
    trial_from_markers,
    trim_to_clean_span,
)
from olearm.mocap.vicon import MarkerData, read_vicon_csv  # noqa: E402

TRIALS = ("ADL001AR1", "ADL001CR1", "ADL001DR1", "ADL001FR1", "ADL002DR1")
"""The shipped clips (``olearm.mocap.trial.available_trials()``)."""
EXCERPT_TRIAL = "ADL001DR1"
EXCERPT_START, EXCERPT_FRAMES = 150, 100
CUTOFFS_HZ = (4.0, 6.0, 10.0, 15.0)


def _stats(x: np.ndarray) -> dict[str, float]:
    x = np.asarray(x)[np.isfinite(x)]
    return {"mean": float(x.mean()), "p95": float(np.percentile(x, 95)), "max": float(x.max())}


def _rms(x: np.ndarray) -> float:
    """RMS of the norm over the last axis."""
    return float(np.sqrt(np.mean(np.sum(np.asarray(x) ** 2, axis=-1))))


def _accel(p: np.ndarray, fs: float, fc: float | None) -> np.ndarray:
    return differentiate(differentiate(p if fc is None else lowpass(p, fs, fc), fs), fs)


def _raw_trials(folder: Path, subj: str) -> list[Path]:
    return sorted(
        p for p in folder.glob(f"{subj}*.csv") if re.fullmatch(rf"{subj}[A-Z]R\d+", p.stem)
    )


def _compare_elbow(trial: MocapTrial, static_elbow_deg: float, angles_csv: Path) -> dict:
    """Align the authors' elbow angle with ours (minus the static one) by the best lag."""
    theirs = np.loadtxt(angles_csv, delimiter=",", skiprows=1)[:, 7]
    ours = np.rad2deg(trial.q[:, 3]) - static_elbow_deg
    m = theirs.shape[0]
    best = min(
        range(ours.shape[0] - m + 1),
        key=lambda k: float(np.var(ours[k : k + m] - theirs)),
    )
    d = ours[best : best + m] - theirs
    r = float(np.corrcoef(ours[best : best + m], theirs)[0, 1])
    return {"lag_frames": best, "offset_deg": float(d.mean()), "rms_deg": float(d.std()), "r": r}


def _accel_effect(trial: MocapTrial, wrist_rhan: np.ndarray, wrist_rlar: np.ndarray) -> dict:
    """|a| RMS per cutoff, and the two cluster estimates of the wrist centre's acceleration."""
    fs = trial.rate_hz
    out: dict[str, Any] = {}
    for s in SEGMENTS:
        p = trial.p_thorax_sensor[s]
        row = {"raw": _rms(_accel(p, fs, None))}
        row |= {f"{fc:g}Hz": _rms(_accel(p, fs, fc)) for fc in CUTOFFS_HZ}
        row["pos_minus_6Hz_rms_mm"] = 1e3 * _rms(p - lowpass(p, fs, 6.0))
        out[s] = row
    out["wrist_rhan_minus_rlar"] = {
        f"{fc:g}Hz": _rms(_accel(wrist_rhan, fs, fc) - _accel(wrist_rlar, fs, fc))
        for fc in CUTOFFS_HZ
    }
    return out


def _model_vs_real(trial: MocapTrial) -> dict[str, Any]:
    """Sensor points of the fixed-shoulder model driven by the fitted q vs the measured ones."""
    rot = segment_rotations(trial.q, trial.carrying_angle)
    l_ua, l_fa = trial.lengths["upper_arm"], trial.lengths["forearm"]
    pts = sensor_points(l_ua, l_fa)
    elbow = rot["upper_arm"] @ np.array([0, 0, -l_ua])
    wrist = elbow + rot["forearm"] @ np.array([0, 0, -l_fa])
    origin = {"upper_arm": 0.0, "forearm": elbow, "hand": wrist}
    fs, fc = trial.rate_hz, trial.cutoff_hz
    out: dict[str, Any] = {}
    da = []
    for s in SEGMENTS:
        p = origin[s] + rot[s] @ pts[s]
        da.append(_accel(p, fs, fc) - trial.a_thorax_sensor[s])
        out[s] = {
            "pos_rms_mm": 1e3 * _rms(p - trial.p_thorax_sensor[s]),
            "acc_rms_ms2": _rms(da[-1]),
        }
    out["acc_common_rms_ms2"] = _rms(np.mean(da, axis=0))
    return out


def _float32_error(trial: MocapTrial, path: Path) -> dict[str, float]:
    back = load_trial_file(path)
    err = {
        k: float(np.nanmax(np.abs(getattr(back, k) - getattr(trial, k))))
        for k in ("q", "qd", "qdd")
    }
    for kind in ("R_thorax_segment", "p_thorax_sensor", "a_thorax_sensor"):
        a, b = getattr(back, kind), getattr(trial, kind)
        err[kind] = max(float(np.nanmax(np.abs(a[s] - b[s]))) for s in SEGMENTS)
    err["rest_equal"] = float(np.array_equal(np.asarray(back.rest), np.asarray(trial.rest)))
    return err


def _rest_report(rest: np.ndarray, fs: float) -> dict[str, float]:
    """Rest fraction and the rest time before and after the movement (the longest non-rest
    run; short excursions of a settling hand split a rest phase but stay outside it)."""
    e = np.diff(np.concatenate([[0], (~rest).astype(np.int8), [0]]))
    a, b = np.flatnonzero(e == 1), np.flatnonzero(e == -1)
    k = int(np.argmax(b - a)) if a.size else 0
    before = rest[: a[k]].sum() if a.size else rest.sum()
    after = rest[b[k] :].sum() if a.size else 0
    return {
        "fraction": float(rest.mean()),
        "start_s": float(before / fs),
        "end_s": float(after / fs),
    }


def _blend_report(f: ArmFrames) -> dict[str, Any]:
    """How much of the trial the forearm-plane humerus covers, and how far it turns it."""
    flexed = f.flexion_deg >= 70
    diff = f.axial_plane_minus_epicondyle_deg[flexed]
    return {
        "w0": float(np.mean(f.weight == 0)),
        "w_between": float(np.mean((f.weight > 0) & (f.weight < 1))),
        "w1": float(np.mean(f.weight == 1)),
        "flexion_deg_min_median_max": np.percentile(f.flexion_deg, [0, 50, 100]).tolist(),
        "axial_plane_minus_epicondyle_at_flexion_ge70_deg_p5_p50_p95": (
            np.percentile(diff, [5, 50, 95]).tolist() if diff.size else None
        ),
    }


def _subject_report(
    cal: ClusterCalibration, static: MarkerData, dyn: dict[str, MarkerData], carry: float, info: Any
) -> tuple[dict[str, Any], float]:
    """Calibration numbers of one subject; returns them and the static elbow angle [deg]."""
    st = trial_from_markers("static", static, cal, carrying_angle=carry)
    static_q = np.rad2deg(np.nanmean(st.q, axis=0))
    poses_s = cluster_poses(static, cal.clusters)
    f_s = cal.frames(static, blend_deg=None)
    R_lt = cal.R_lab_thorax
    hum_s = f_s.rot["upper_arm"]
    ru_s = poses_s["RUAR"][0]
    shift = {}  # a single trial's SCoRE minus the pooled one, humerus frame of the static trial
    for n, d in dyn.items():
        p = cluster_poses(
            trim_to_clean_span(d, cal.clusters["RSHO"].names + cal.clusters["RUAR"].names)[0],
            cal.clusters,
        )
        _, gh_u, _ = functional_joint_centre(*p["RSHO"][:2], *p["RUAR"][:2])
        v = np.einsum("nji,nj->ni", hum_s, np.einsum("nij,j->ni", ru_s, gh_u - cal.gh_upper_arm))
        shift[n] = (1e3 * v.mean(0)).tolist()
    norms = {n: float(np.linalg.norm(v)) for n, v in shift.items()}
    acr = poses_s["RSHO"][1]
    rab = acr - 0.17 * np.linalg.norm(acr - static.marker("RLEP"), axis=1)[:, None] * [0, 0, 1]
    fb = np.einsum(
        "nji,nj->ni", f_s.rot["forearm"], static.marker("RFB") - f_s.origin["hand"]
    ).mean(0)
    gth = np.einsum("nji,nj->ni", hum_s, static.marker("RGTH") - f_s.origin["upper_arm"]).mean(0)
    lc = np.nanmean(static.stack([f"LSHO{i}" for i in range(1, 5)]), axis=1)
    rc = np.nanmean(static.stack([f"RSHO{i}" for i in range(1, 5)]), axis=1)
    sh = np.nanmean(lc - rc, axis=0)
    rep = {
        "dynamic_trials": len(dyn),
        "frames": int(sum(d.n_frames for d in dyn.values())),
        "heading_deg": float(np.degrees(cal.heading)),
        "shoulder_width_mm": float(1e3 * np.linalg.norm(sh)),
        "ulnar_carrying_angle_deg": float(np.degrees(cal.ulnar_carrying_angle)),
        "carrying_angle_fitted_deg": float(np.degrees(carry)),
        "upper_arm_mm": 1e3 * cal.upper_arm_m,
        "forearm_mm": 1e3 * cal.forearm_m,
        "adlinfo_mm": None
        if info is None
        else {"RUA": 1e3 * info.upper_arm_m["R"], "RLA": 1e3 * info.forearm_m["R"]},
        "gh_residual_mm": {
            **_stats(1e3 * cal.gh_residual_m),
            "rms": float(1e3 * np.sqrt(np.nanmean(cal.gh_residual_m**2))),
        },
        "gh_single_trial_shift_humerus_mm": shift,
        "gh_single_trial_shift_norm_mm": {
            "min": min(norms.values()),
            "median": float(np.median(list(norms.values()))),
            "max": max(norms.values()),
        },
        "gh_minus_rab_static_thorax_mm": (
            1e3 * (f_s.origin["upper_arm"] - rab).mean(0) @ R_lt
        ).tolist(),
        "gth_in_humerus_mm": (1e3 * gth).tolist(),
        "static_rfb_flexion_deg": float(np.degrees(np.arctan2(fb[1], -fb[2]))),
        "static_rfb_ulnar_deg": float(np.degrees(np.arctan2(-fb[0], -fb[2]))),
        "static_q_deg": dict(zip(JOINT_NAMES, static_q.tolist(), strict=True)),
        "static_ik_residual_deg": np.nanmean(st.ik_residual_deg, axis=0).tolist(),
        "gh_upper_arm_mm": (1e3 * cal.gh_upper_arm).tolist(),
    }
    return rep, float(static_q[3])


def _trial_report(
    trial: MocapTrial, data: MarkerData, cal: ClusterCalibration, path: Path, seconds: float
) -> dict[str, Any]:
    data, _ = trim_to_clean_span(data, [m for c in cal.clusters.values() for m in c.names])
    poses = cluster_poses(data, cal.clusters)
    f = cal.frames(data)
    R_lt = cal.R_lab_thorax
    # the forearm frame with the styloids carried by the forearm (RLAR) cluster instead
    lm = {
        **cal.landmarks,
        "RSPR/RHAN": cal.landmarks["RSPR/RLAR"],
        "RSPU/RHAN": cal.landmarks["RSPU/RLAR"],
    }
    f_alt = arm_frames(
        {**poses, "RHAN": poses["RLAR"]}, lm, cal.gh_upper_arm, cal.R_handcluster_hand,
        ulnar_carrying_angle=cal.ulnar_carrying_angle,
    )  # fmt: skip
    fa_alt = lab_to_thorax(R_lt, rot=f_alt.rot["forearm"])
    _, res_alt = batch_ik({**trial.R_thorax_segment, "forearm": fa_alt}, trial.carrying_angle)
    twist = Rotation.from_matrix(np.einsum("nji,njk->nik", f.rot["forearm"], f_alt.rot["forearm"]))
    t0 = time.perf_counter()
    q_pf, _ = fit_joint_angles(trial.R_thorax_segment, carrying_angle=trial.carrying_angle)
    t_pf = time.perf_counter() - t0
    t0 = time.perf_counter()
    batch_ik(trial.R_thorax_segment, trial.carrying_angle)
    t_b = time.perf_counter() - t0
    n = trial.t.shape[0]
    qd = np.rad2deg(trial.q)
    lo, hi = JOINT_LIMITS_DEG.T
    ejc_wjc = 1e3 * np.linalg.norm(f.origin["forearm"] - f.origin["hand"], axis=1)
    dot = np.einsum("ni,ni->n", f.rot_epicondyle[:, :, 1], f.rot["forearm"][:, :, 2])
    tilt = np.degrees(np.arcsin(np.clip(dot, -1, 1)))
    sub = {s: r[::5] for s, r in trial.R_thorax_segment.items()}
    wrist = {k: lab_to_thorax(R_lt, pts=f.origin[k]) for k in ("hand", "wrist_rlar")}
    return {
        "frames": n,
        "seconds": seconds,
        "lengths_m": dict(trial.lengths),
        "ejc_wjc_mm": [float(np.percentile(ejc_wjc, q)) for q in (0, 5, 50, 95, 100)],
        "ik_residual_deg": {s: _stats(trial.ik_residual_deg[:, k]) for k, s in enumerate(SEGMENTS)},
        "ik_residual_rlar_styloids_deg": {s: _stats(res_alt[:, k]) for k, s in enumerate(SEGMENTS)},
        "forearm_rlar_vs_rhan_deg": _stats(np.degrees(twist.magnitude())),
        "wrist_rlar_vs_rhan_mm": _stats(
            1e3 * np.linalg.norm(wrist["hand"] - wrist["wrist_rlar"], axis=1)
        ),
        "batch_vs_per_frame_ik": {
            "max_abs_dq_deg": float(np.nanmax(np.abs(np.rad2deg(q_pf) - qd))),
            "per_frame_ms": 1e3 * t_pf / n,
            "batch_ms": 1e3 * t_b / n,
        },
        "carrying_angle_this_trial_deg": float(np.degrees(fit_carrying_angle_batch(sub))),
        "forearm_tilt_from_epicondyle_normal_deg": _stats(np.abs(tilt)),
        "blend": _blend_report(f),
        "rest": _rest_report(np.asarray(trial.rest), trial.rate_hz),
        "range_deg": {
            j: [float(np.nanmin(qd[:, k])), float(np.nanmax(qd[:, k]))]
            for k, j in enumerate(JOINT_NAMES)
        },
        "at_limit_frac": {
            j: float(np.mean((np.abs(qd[:, k] - lo[k]) < 0.01) | (np.abs(qd[:, k] - hi[k]) < 0.01)))
            for k, j in enumerate(JOINT_NAMES)
        },
        "cluster_fit_rms_mm": {c: _stats(1e3 * poses[c][2]) for c in poses},
        "strn_range_mm": (1e3 * np.ptp(data.marker("STRN"), axis=0)).tolist(),
        "gh_excursion_mm": float(1e3 * np.max(np.ptp(trial.gh_centre, axis=0))),
        "accel_rms_ms2": _accel_effect(trial, wrist["hand"], wrist["wrist_rlar"]),
        "model_vs_real": _model_vs_real(trial),
        "float32_error": _float32_error(trial, path),
        "npz_bytes": path.stat().st_size,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--source", type=Path, default=Path("/work/shared/data/ue_adl"))
    ap.add_argument("--out", type=Path, default=ROOT / "olearm" / "data" / "ue_adl")
    ap.add_argument("--excerpt", type=Path, default=None, help="write the raw test excerpt here")
    ap.add_argument("--report", type=Path, default=None, help="write summary numbers (JSON)")
    ap.add_argument("--cutoff", type=float, default=ACCEL_CUTOFF_HZ, help="low-pass cutoff (Hz)")
    args = ap.parse_args(argv)
    start = time.perf_counter()
    src: Path = args.source
    args.out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src / "LICENSE", args.out / "LICENSE")
    info = read_adlinfo(src / "ADLinfo.xlsx")
    report: dict[str, Any] = {"cutoff_hz": args.cutoff, "subjects": {}, "trials": {}}
    report["heading_all_subjects_deg"] = {
        p.name.split("_")[0]: float(np.degrees(thorax_heading(read_vicon_csv(p))))
        for p in sorted(src.glob("*/*_static.csv"))
    }
    for subj in sorted({n[:6] for n in TRIALS}):
        t0 = time.perf_counter()
        static = read_vicon_csv(src / subj / f"{subj}_static.csv")
        dyn = {p.stem: read_vicon_csv(p) for p in _raw_trials(src / subj, subj)}
        cal = calibrate_subject(static, list(dyn.values()))
        carry = subject_carrying_angle(cal, list(dyn.values()))
        print(f"{subj}: {len(dyn)} raw trials, calibrated in {time.perf_counter() - t0:.0f} s")
        static_elbow = float("nan")
        if args.report is not None:
            rep, static_elbow = _subject_report(cal, static, dyn, carry, info.get(subj))
            rep["calibration_s"] = time.perf_counter() - t0
            report["subjects"][subj] = rep
        for name in (n for n in TRIALS if n.startswith(subj)):
            t0 = time.perf_counter()
            trial = trial_from_markers(
                name,
                dyn[name],
                cal,
                participant=info.get(subj),
                cutoff_hz=args.cutoff,
                carrying_angle=carry,
            )
            seconds = time.perf_counter() - t0
            path = args.out / f"{name}.npz"
            save_trial(trial, path)
            print(f"{name}: {trial.t.shape[0]} frames, {path.stat().st_size / 1e3:.0f} kB")
            if args.report is not None:
                tr = _trial_report(trial, dyn[name], cal, path, seconds)
                angles = src / subj / f"{name}angles.csv"
                if angles.exists():
                    tr["elbow_vs_authors"] = _compare_elbow(trial, static_elbow, angles)
                report["trials"][name] = tr
    if args.excerpt is not None:
        _write_excerpt(src, args.excerpt, EXCERPT_TRIAL[:6])
    if args.report is not None:
        report["total_s"] = time.perf_counter() - start
        args.report.write_text(json.dumps(report, indent=1))
    return 0


def _write_excerpt(src: Path, dest: Path, subj: str) -> None:
    """Copy the static trial and 100 frames of one trial verbatim, with the licence."""
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src / subj / f"{subj}_static.csv", dest / f"{subj}_static.csv")
    lines = (src / subj / f"{EXCERPT_TRIAL}.csv").read_text(encoding="utf-8-sig").split("\n")
    rows = lines[5 + EXCERPT_START : 5 + EXCERPT_START + EXCERPT_FRAMES]
    text = "\n".join(lines[:5] + rows) + "\n"
    (dest / f"{EXCERPT_TRIAL}_excerpt.csv").write_text(text, encoding="utf-8")
    shutil.copyfile(src / "LICENSE", dest / "LICENSE")


if __name__ == "__main__":
    raise SystemExit(main())
