"""Derive olearm/data/ue_adl/*.npz from the raw UE_ADLdatabase Vicon files.

Source: UE_ADLdatabase by Mia Huang, San Francisco State University
(github.com/MiaH-kin/UE_ADLdatabase, commit d196e59b, 2021-12-29), MIT licence.

Usage::

    python tools/make_ue_adl_data.py [--source /work/shared/data/ue_adl] [--out DIR]
        [--excerpt tests/data/ue_adl_raw] [--report report.json]

For each subject folder with a ``<subject>_static.csv`` every raw dynamic trial
(``<subject><task>R<k>.csv``) is processed with one calibration per subject (GH centre fitted
over all of that subject's dynamic trials) and written as float32 ``<trial>.npz``. The
upstream LICENSE is copied next to them. ``--report`` writes the numbers quoted in
docs/ue_adl.md.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from olearm.arm.spec import JOINT_NAMES, SEGMENTS  # noqa: E402
from olearm.mocap.ik import JOINT_LIMITS_DEG, segment_rotations, sensor_points  # noqa: E402
from olearm.mocap.markers import differentiate, functional_joint_centre, lowpass  # noqa: E402
from olearm.mocap.trial import (  # noqa: E402
    MocapTrial,
    _load_npz,
    save_trial,
)
from olearm.mocap.ue_adl import (  # noqa: E402
    ACCEL_CUTOFF_HZ,
    R_LAB_THORAX,
    _arm_frames,
    _poses,
    calibrate_subject,
    read_adlinfo,
    subject_carrying_angle,
    trial_from_markers,
)
from olearm.mocap.vicon import read_vicon_csv  # noqa: E402

EXCERPT_TRIAL = "ADL001DR1"
EXCERPT_START, EXCERPT_FRAMES = 150, 100


def _stats(x: np.ndarray) -> dict[str, float]:
    x = x[np.isfinite(x)]
    return {"mean": float(x.mean()), "p95": float(np.percentile(x, 95)), "max": float(x.max())}


def _compare_elbow(trial: MocapTrial, static_elbow_deg: float, angles_csv: Path) -> dict:
    """Align the authors' elbow angle with ours (minus the static one) by the best lag."""
    theirs = np.loadtxt(angles_csv, delimiter=",", skiprows=1)[:, 7]
    ours = np.rad2deg(trial.q[:, 3]) - static_elbow_deg
    m = theirs.shape[0]
    best = min(
        range(ours.shape[0] - m + 1),
        key=lambda k: float(
            np.sum((ours[k : k + m] - theirs - np.mean(ours[k : k + m] - theirs)) ** 2)
        ),
    )
    d = ours[best : best + m] - theirs
    r = float(np.corrcoef(ours[best : best + m], theirs)[0, 1])
    return {"lag_frames": best, "offset_deg": float(d.mean()), "rms_deg": float(d.std()), "r": r}


def _accel_effect(trial: MocapTrial) -> dict:
    out: dict[str, Any] = {}
    fs = trial.rate_hz
    for s in SEGMENTS:
        p = trial.p_thorax_sensor[s]
        row = {
            "raw": float(np.sqrt(np.mean(np.sum(differentiate(differentiate(p, fs), fs) ** 2, 1))))
        }
        for fc in (4.0, 6.0, 10.0, 15.0):
            a = differentiate(differentiate(lowpass(p, fs, fc), fs), fs)
            row[f"{fc:g}Hz"] = float(np.sqrt(np.mean(np.sum(a**2, axis=1))))
        row["pos_noise_mm"] = float(
            1e3 * np.sqrt(np.mean(np.sum((p - lowpass(p, fs, 6.0)) ** 2, 1)))
        )
        out[s] = row
    return out


def _model_vs_real(trial: MocapTrial) -> dict[str, dict[str, float]]:
    """Sensor points of the fixed-shoulder model driven by the fitted q vs the measured ones."""
    rot = segment_rotations(trial.q, trial.carrying_angle)
    pts = sensor_points(trial.lengths["upper_arm"], trial.lengths["forearm"])
    elbow = rot["upper_arm"] @ np.array([0, 0, -trial.lengths["upper_arm"]])
    wrist = elbow + rot["forearm"] @ np.array([0, 0, -trial.lengths["forearm"]])
    origin = {"upper_arm": 0.0, "forearm": elbow, "hand": wrist}
    out = {}
    fs, fc = trial.rate_hz, trial.cutoff_hz
    for s in SEGMENTS:
        p = origin[s] + rot[s] @ pts[s]
        a = differentiate(differentiate(lowpass(p, fs, fc), fs), fs)
        out[s] = {
            "pos_rms_mm": float(
                1e3 * np.sqrt(np.mean(np.sum((p - trial.p_thorax_sensor[s]) ** 2, 1)))
            ),
            "acc_rms_ms2": float(np.sqrt(np.mean(np.sum((a - trial.a_thorax_sensor[s]) ** 2, 1)))),
        }
    return out


def _float32_error(trial: MocapTrial, path: Path) -> dict[str, float]:
    back = _load_npz(path)
    err = {
        k: float(np.nanmax(np.abs(getattr(back, k) - getattr(trial, k))))
        for k in ("q", "qd", "qdd")
    }
    for kind in ("R_thorax_segment", "p_thorax_sensor", "a_thorax_sensor"):
        a, b = getattr(back, kind), getattr(trial, kind)
        err[kind] = max(float(np.nanmax(np.abs(a[s] - b[s]))) for s in SEGMENTS)
    return err


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--source", type=Path, default=Path("/work/shared/data/ue_adl"))
    ap.add_argument("--out", type=Path, default=ROOT / "olearm" / "data" / "ue_adl")
    ap.add_argument("--excerpt", type=Path, default=None, help="write the raw test excerpt here")
    ap.add_argument("--report", type=Path, default=None, help="write summary numbers (JSON)")
    ap.add_argument("--cutoff", type=float, default=ACCEL_CUTOFF_HZ, help="low-pass cutoff (Hz)")
    args = ap.parse_args(argv)
    src: Path = args.source
    args.out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src / "LICENSE", args.out / "LICENSE")
    info = read_adlinfo(src / "ADLinfo.xlsx")
    report: dict[str, Any] = {"subjects": {}, "trials": {}}
    for static_csv in sorted(src.glob("*/*_static.csv")):
        subj = static_csv.name.split("_")[0]
        raws = sorted(
            p
            for p in static_csv.parent.glob(f"{subj}*.csv")
            if re.fullmatch(rf"{subj}[A-Z]R\d+", p.stem)
        )
        if not raws:
            continue
        static = read_vicon_csv(static_csv)
        dyn = {p.stem: read_vicon_csv(p) for p in raws}
        cal = calibrate_subject(static, list(dyn.values()))
        carry = subject_carrying_angle(cal, list(dyn.values()))
        st = trial_from_markers(
            "static", static, cal, cutoff_hz=min(args.cutoff, 6.0), carrying_angle=carry
        )
        static_q = np.rad2deg(np.nanmean(st.q, axis=0))
        fjc = [
            functional_joint_centre(
                *(x for c in ("RSHO", "RUAR") for x in _poses(d, cal.clusters)[c][:2])
            )
            for d in dyn.values()
        ]
        rot_s, org_s = _arm_frames(cal, _poses(static, cal.clusters))
        ru_s = _poses(static, cal.clusters)["RUAR"][0]
        acr = _poses(static, cal.clusters)["RSHO"][1]
        rab = acr - 0.17 * np.linalg.norm(acr - static.marker("RLEP"), axis=1)[:, None] * [0, 0, 1]
        fb = np.einsum("nji,nj->ni", rot_s["forearm"], static.marker("RFB") - org_s["wrist"]).mean(
            0
        )
        report["subjects"][subj] = {
            "gh_per_trial_shift_humerus_mm": {
                n: (
                    1e3
                    * np.einsum(
                        "nji,j->ni", rot_s["upper_arm"], ru_s.mean(0) @ (f[1] - cal.gh_upper_arm)
                    ).mean(0)
                ).tolist()
                for n, f in zip(dyn, fjc, strict=True)
            },
            "gh_minus_rab_static_mm": (
                1e3 * (org_s["upper_arm"] - rab).mean(0) @ R_LAB_THORAX
            ).tolist(),
            "gh_per_trial_residual_rms_mm": {
                n: float(1e3 * np.sqrt(np.mean(f[2] ** 2))) for n, f in zip(dyn, fjc, strict=True)
            },
            "static_rfb_flexion_deg": float(np.degrees(np.arctan2(fb[1], -fb[2]))),
            "static_rfb_ulnar_deg": float(np.degrees(np.arctan2(-fb[0], -fb[2]))),
            "gth_in_humerus_mm": (
                1e3
                * np.einsum(
                    "nji,nj->ni", rot_s["upper_arm"], static.marker("RGTH") - org_s["upper_arm"]
                ).mean(0)
            ).tolist(),
            "gh_residual_mm": {
                **_stats(1e3 * cal.gh_residual_m),
                "rms": float(1e3 * np.sqrt(np.nanmean(cal.gh_residual_m**2))),
            },
            "static_q_deg": dict(zip(JOINT_NAMES, static_q.tolist(), strict=True)),
            "static_ik_residual_deg": np.nanmean(st.ik_residual_deg, axis=0).tolist(),
            "gh_upper_arm_mm": (1e3 * cal.gh_upper_arm).tolist(),
            "carrying_angle_fitted_deg": float(np.degrees(carry)),
        }
        for name, data in dyn.items():
            trial = trial_from_markers(
                name,
                data,
                cal,
                participant=info.get(subj),
                cutoff_hz=args.cutoff,
                carrying_angle=carry,
            )
            path = args.out / f"{name}.npz"
            save_trial(trial, path)
            qd = np.rad2deg(trial.q)
            lo, hi = JOINT_LIMITS_DEG.T
            rot, org = _arm_frames(cal, poses := _poses(data, cal.clusters))
            ejc_wjc = 1e3 * np.linalg.norm(org["forearm"] - org["wrist"], axis=1)
            dot = np.einsum("ni,ni->n", rot["upper_arm"][:, :, 1], rot["forearm"][:, :, 2])
            carrying = np.degrees(np.arcsin(np.clip(dot, -1, 1)))
            alt = trial_from_markers(name, data, cal, styloids="RLAR", carrying_angle=carry)
            rep: dict[str, Any] = {
                "frames": int(trial.t.shape[0]),
                "lengths_m": dict(trial.lengths),
                "ejc_wjc_mm": [float(np.percentile(ejc_wjc, q)) for q in (0, 5, 50, 95, 100)],
                "ik_residual_deg": {
                    s: _stats(trial.ik_residual_deg[:, k]) for k, s in enumerate(SEGMENTS)
                },
                "range_deg": {
                    j: [float(np.nanmin(qd[:, k])), float(np.nanmax(qd[:, k]))]
                    for k, j in enumerate(JOINT_NAMES)
                },
                "at_limit_frac": {
                    j: float(
                        np.mean(
                            (np.abs(qd[:, k] - lo[k]) < 0.01) | (np.abs(qd[:, k] - hi[k]) < 0.01)
                        )
                    )
                    for k, j in enumerate(JOINT_NAMES)
                },
                "carrying_angle_deg": _stats(np.abs(carrying)),
                "ik_residual_rlar_deg": {
                    s: _stats(alt.ik_residual_deg[:, k]) for k, s in enumerate(SEGMENTS)
                },
                "cluster_fit_rms_mm": {c: _stats(1e3 * poses[c][2]) for c in poses},
                "strn_range_mm": (1e3 * np.ptp(data.marker("STRN"), axis=0)).tolist(),
                "gh_excursion_mm": float(1e3 * np.max(np.ptp(trial.gh_centre, axis=0))),
                "accel_rms_ms2": _accel_effect(trial),
                "float32_error": _float32_error(trial, path),
                "model_vs_real": _model_vs_real(trial),
                "npz_bytes": path.stat().st_size,
            }
            angles = static_csv.parent / f"{name}angles.csv"
            if angles.exists():
                rep["elbow_vs_authors"] = _compare_elbow(trial, float(static_q[3]), angles)
            report["trials"][name] = rep
            print(f"{name}: {rep['frames']} frames, {rep['npz_bytes'] / 1e3:.0f} kB")
        if args.excerpt is not None and f"{EXCERPT_TRIAL[:6]}" == subj:
            _write_excerpt(src, args.excerpt, subj)
    if args.report is not None:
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
