"""Fit a subject's calibration from a calibration session.

:func:`calibrate` turns a :class:`~olearm.calibration.session.CalibrationSession` into a
:class:`~olearm.calibration.SubjectCalibration` and a
:class:`~olearm.calibration.io.CalibrationReport` (see ``docs/calibration.md``):

* OLE, per joint, from the holds of its gestures (reference angle: the goniometer reading,
  else the nominal gesture angle). R is the least-squares slope of Δx against the angle.
  ``ole_fit="poly"`` (default): a cubic Δx(α) through all holds gives the zero count (its
  value at 0°) and an eq. 3 table every 5° over the held range. ``ole_fit="table"``: the
  paper's procedure, repeated holds of a gesture averaged, one table row per gesture, the
  zero count interpolated at 0°. Beyond the held range the OleSensor holds SF at its end
  value and warns.
* Accelerometer, per module: reading = K·R_model_sensorᵀ·f + b with bias b and K symmetric
  (``accel_model="symmetric"``, default; ``"diagonal"``: K = diag(scale), M = I). The
  rotation part of the cross-axis matrix cannot be told from the mounting, so it is fitted
  as mounting. b and K from |f| = 1 g per hold, R by Wahba/Kabsch against the model-predicted
  gravity, refined jointly; then the three mountings are refined together with per-hold
  joint deviations from the reference poses (prior SD ``pose_sd_deg``), which separates a
  hold's pose error (shared down the chain) from the mountings.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from datetime import datetime, timezone
from numbers import Real

import numpy as np
from scipy.optimize import minimize_scalar

from olearm._package import VERSION
from olearm.arm.anthropometry import SegmentLengths
from olearm.arm.model import ArmModel
from olearm.arm.spec import JOINT_NAMES, OLE_JOINTS, SENSOR_FRAMES
from olearm.calibration.accel import ChainFit, fit_chain
from olearm.calibration.model import AccelCalibration
from olearm.calibration.ole import OLE_FITS, fit_ole_curve
from olearm.calibration.plans import POSES
from olearm.calibration.quality import (
    HoldData,
    QualityLimits,
    accel_report,
    hold_label,
    hold_report,
    ole_report,
    unread_gesture_warning,
)
from olearm.calibration.report import AccelFitReport, CalibrationReport, OleFitReport
from olearm.calibration.session import CalibrationSession, PoseHold
from olearm.calibration.subject import SubjectCalibration
from olearm.calibration.uncertainty import CalibrationUncertainty, ole_fit_uncertainty
from olearm.errors import CalibrationError, OlearmError
from olearm.sensors.accel import AccelErrors
from olearm.sensors.ole import OleSensor

__all__ = [
    "ACCEL_MODELS",
    "REQUIRED_POSES",
    "calibrate",
    "segment_lengths",
]

ACCEL_MODELS = ("symmetric", "diagonal")
REQUIRED_POSES: dict[str, str] = {
    "arm_hanging": "zero pose: every module's x axis up",
    "shoulder_plane_0": "shoulder_plane OLE zero",
    "elbow_flexion_0": "elbow_flexion OLE zero",
    "wrist_flexion_0": "wrist_flexion OLE zero; forearm and hand z up",
    "palm_up": "forearm and hand z down",
    "elbow_90": "forearm and hand y down",
    "arm_forward_rotated": "y up for every module",
    "arm_overhead": "upper-arm x down",
    "arm_backward": "upper-arm z down",
}
"""Poses a session must contain (or a pose with the same joint vector), and why."""

TRIM_S = 0.25
"""Samples this close to either end of a hold are not used [s] (at most 20 % of the hold)."""
MIN_SAMPLES = 10
"""Fewest samples per node a hold must have."""
GONIOMETER_SD_DEG = 1.0
"""Assumed accuracy of a goniometer reading in a hold [deg]."""
OLE_HOLD_SD_DEG = 2.0
"""Assumed accuracy of the just-fitted OLE angle in a hold without a goniometer reading
[deg]. Larger than the curve's pointwise error (about 0.5°) because that error is shared by
every hold near the same angle: trusting it as independent would let it set the mounting
about the flexion axes, which the goniometer holds (independent errors) should set."""


def segment_lengths(
    height_m: float | None = None,
    upper_arm_m: float | None = None,
    forearm_m: float | None = None,
    hand_m: float | None = None,
    carrying_angle_deg: float = 0.0,
) -> tuple[SegmentLengths, str]:
    """Segment lengths from measurements or height, and how they were obtained.

    Args:
        height_m: standing height [m].
        upper_arm_m: measured upper-arm length [m] (give with forearm_m).
        forearm_m: measured forearm length [m].
        hand_m: measured hand length [m].
        carrying_angle_deg: measured carrying angle [deg] (goniometer).

    Returns:
        The lengths and "measured", "height" or "default".
    """
    if (upper_arm_m is None) != (forearm_m is None):
        raise OlearmError("give both upper_arm_m and forearm_m, or neither")
    how = "default"
    if upper_arm_m is not None and forearm_m is not None:
        lengths = SegmentLengths.measured(upper_arm_m, forearm_m, height_m=height_m, hand_m=hand_m)
        how = "measured"
    elif height_m is not None:
        lengths, how = SegmentLengths.from_height(height_m), "height"
    else:
        lengths = SegmentLengths()
    if carrying_angle_deg:
        lengths = dataclasses.replace(lengths, carrying_angle=math.radians(carrying_angle_deg))
    return lengths, how


def _hold_data(session: CalibrationSession, trim_s: float) -> list[HoldData]:
    rec = session.recording
    al = rec.aligned()
    spec = rec.meta.device.accel
    out = []
    if al.t.size < 2:
        raise CalibrationError("the session recording has fewer than two polling cycles")
    half = 0.5 * float(np.median(np.diff(al.t)))
    t_first, t_last = float(al.t[0]) - half, float(al.t[-1]) + half
    for i, h in enumerate(session.holds):
        if h.t_start < t_first or h.t_end > t_last:
            raise CalibrationError(
                f"{hold_label(i, h)} is not inside the recording ({al.t[0]:g}-{al.t[-1]:g} s): "
                "wrong times in the poses file, or the recording was cut short?"
            )
        trim = min(trim_s, 0.2 * (h.t_end - h.t_start))
        sel = (al.t >= h.t_start + trim) & (al.t <= h.t_end - trim)
        n, cm, cs = np.zeros(3, int), np.zeros(3), np.zeros(3)
        am, asd = np.zeros((3, 3)), np.zeros((3, 3))
        for k in range(3):
            ok = sel & al.present[:, k]
            acc = al.accel[ok, k, :]
            acc = acc[~np.any(spec.saturated(acc), axis=1)]
            n[k] = min(int(ok.sum()), acc.shape[0])
            if n[k] < MIN_SAMPLES:
                raise CalibrationError(
                    f"hold {i + 1} ({h.pose}, {h.t_start:g}-{h.t_end:g} s): {n[k]} usable samples "
                    f"from node {k + 1}, need {MIN_SAMPLES} (is the hold inside the recording?)"
                )
            cm[k], cs[k] = al.encoder[ok, k].mean(), al.encoder[ok, k].std()
            am[k], asd[k] = spec.counts_to_g(acc).mean(axis=0), spec.counts_to_g(acc).std(axis=0)
        out.append(HoldData(h, n, cm, cs, am, asd))
    return out


def _check_required(holds: tuple[PoseHold, ...]) -> None:
    have = {POSES[h.pose].q_deg for h in holds if POSES[h.pose].on_body}
    missing = [p for p in REQUIRED_POSES if POSES[p].q_deg not in have]
    if missing:
        detail = "; ".join(f"'{p}' ({REQUIRED_POSES[p]})" for p in missing)
        raise CalibrationError(f"session lacks required pose(s): {detail}")


def _ole_rows(joint: str, data: list[HoldData]) -> list[tuple[int, float, float, bool]]:
    jq, k = JOINT_NAMES.index(joint), OLE_JOINTS.index(joint)
    rows = []
    for i, d in enumerate(data):
        if joint in d.hold.goniometer_deg:
            rows.append((i, float(d.hold.goniometer_deg[joint]), float(d.count_mean[k]), True))
        elif POSES[d.hold.pose].ole_joint == joint:
            rows.append((i, POSES[d.hold.pose].q_deg[jq], float(d.count_mean[k]), False))
    return rows


def _fit_ole(
    joint: str, data: list[HoldData], mm_per_count: float, method: str, degree: int
) -> tuple[OleSensor, np.ndarray, list[int], str]:
    rows = _ole_rows(joint, data)
    a_deg = np.array([r[1] for r in rows])
    c = np.array([r[2] for r in rows])
    sensor = fit_ole_curve(joint, a_deg, c, mm_per_count, method, degree)
    resid = np.rad2deg(sensor.counts_to_angle(c, warn=False)) - a_deg
    no_gonio = [data[r[0]].hold.pose for r in rows if not r[3]]
    note = (
        f"no goniometer reading for {len(no_gonio)} hold(s); nominal angle used" if no_gonio else ""
    )
    return sensor, resid, [r[0] for r in rows], note


def _reference(
    data: list[HoldData], ole: dict[str, OleSensor], pose_sd_deg: float, gonio_sd_deg: float
) -> tuple[np.ndarray, np.ndarray]:
    """Reference joint vectors [rad] and prior SDs: goniometer, else fitted OLE, else nominal."""
    q = np.array([d.hold.q_reference for d in data])
    sd = np.full(q.shape, math.radians(pose_sd_deg))
    for i, d in enumerate(data):
        for j in d.hold.goniometer_deg:  # a reading of any joint beats the nominal pose
            sd[i, JOINT_NAMES.index(j)] = math.radians(gonio_sd_deg)
    for k, j in enumerate(OLE_JOINTS):
        c = JOINT_NAMES.index(j)
        for i, d in enumerate(data):
            if j not in d.hold.goniometer_deg:  # read ones have the goniometer's SD already
                q[i, c] = float(ole[j].counts_to_angle(d.count_mean[k], warn=False))
                sd[i, c] = math.radians(OLE_HOLD_SD_DEG)
    return q, sd


CARRY_SEARCH_DEG = (-10.0, 30.0)
"""Range searched by ``calibrate(..., fit_carrying_angle=True)`` [deg]."""


def _fit_carrying_angle(
    body: SegmentLengths,
    side: str,
    q_ref: np.ndarray,
    q_sd: np.ndarray,
    r: np.ndarray,
    accel_model: str,
    r_table: np.ndarray,
) -> tuple[SegmentLengths, ChainFit, str]:
    """The carrying angle minimising the chain fit's cost, its chain fit, a provenance line."""
    chains: dict[float, ChainFit] = {}

    def cost(c_deg: float) -> float:
        carried = dataclasses.replace(body, carrying_angle=math.radians(c_deg))
        arm = ArmModel.default(side, lengths=carried)
        chains[c_deg] = fit_chain(arm, q_ref, q_sd, r, accel_model, r_table)
        return chains[c_deg].cost

    res = minimize_scalar(cost, bounds=CARRY_SEARCH_DEG, method="bounded", options={"xatol": 0.1})
    c, h = float(res.x), 1.0
    curv = cost(c + h) + cost(c - h) - 2.0 * float(res.fun)  # cost is a chi-square
    sd = h * math.sqrt(2.0 / curv) if curv > 0 else float("inf")
    if not CARRY_SEARCH_DEG[0] + 0.5 < c < CARRY_SEARCH_DEG[1] - 0.5:
        raise CalibrationError(
            f"the carrying angle fit ran to the end of its range ({c:.1f}°): the session does "
            "not determine it; measure it and pass it in the segment lengths"
        )
    carried = dataclasses.replace(body, carrying_angle=math.radians(c))
    return carried, chains[float(res.x)], f"fitted from the session: {c:.2f}° (SD {sd:.2f}°)"


def calibrate(
    session: CalibrationSession,
    *,
    lengths: SegmentLengths | None = None,
    ole_fit: str = "poly",
    ole_degree: int = 3,
    accel_model: str = "symmetric",
    pose_sd_deg: float = 3.0,
    goniometer_sd_deg: float = GONIOMETER_SD_DEG,
    trim_s: float = TRIM_S,
    limits: QualityLimits | None = None,
    provenance: Mapping[str, str] | None = None,
    fit_carrying_angle: bool = False,
) -> tuple[SubjectCalibration, CalibrationReport]:
    """Fit a subject's calibration from a calibration session.

    Args:
        session: the session recording and its pose holds.
        lengths: the subject's segment lengths [m] (see :func:`segment_lengths`); the
            default 1.75 m body if None (reported as a warning).
        ole_fit: "poly" (smooth polynomial through all holds) or "table" (one eq. 3 row per
            gesture, repeated holds averaged).
        ole_degree: polynomial degree of the "poly" fit.
        accel_model: "symmetric" (bias and symmetric gain K) or "diagonal" (per-axis bias
            and scale, M = I).
        pose_sd_deg: how closely the subject is assumed to reach a nominal pose [deg].
        goniometer_sd_deg: how accurate the goniometer readings are assumed to be [deg]
            (the accelerometer chain fit's prior on a read joint; the OLE curves go
            through the readings whatever it is).
        trim_s: samples this close to the ends of a hold are left out [s].
        limits: quality limits of the report.
        provenance: extra provenance entries for the calibration.
        fit_carrying_angle: also fit the elbow's carrying angle (instead of taking the one
            in ``lengths``): the value whose accelerometer chain fit is best, a bounded
            scalar search (about 10 chain fits); value and SD go into the provenance.

    Returns:
        The calibration and its quality report.

    Raises:
        CalibrationError: a required pose is missing, too few holds for a joint, a
            non-invertible OLE curve, an unobservable accelerometer parameter, or a hold
            without data.
    """
    if ole_fit not in OLE_FITS:
        raise OlearmError(f"ole_fit must be one of {OLE_FITS}, got {ole_fit!r}")
    if accel_model not in ACCEL_MODELS:
        raise OlearmError(f"accel_model must be one of {ACCEL_MODELS}, got {accel_model!r}")
    for name, sd in (("pose_sd_deg", pose_sd_deg), ("goniometer_sd_deg", goniometer_sd_deg)):
        if isinstance(sd, bool) or not (isinstance(sd, Real) and math.isfinite(sd) and sd > 0):
            raise OlearmError(f"{name} must be a finite number > 0, got {sd!r}")
    if isinstance(ole_degree, bool) or not isinstance(ole_degree, int) or not 1 <= ole_degree <= 9:
        raise OlearmError(f"ole_degree must be an integer from 1 to 9, got {ole_degree!r}")
    lim = limits or QualityLimits()
    rec = session.recording
    _check_required(session.holds)
    data = _hold_data(session, trim_s)
    warnings = [] if lengths else ["segment lengths are defaults (1.75 m body)"]
    if unread := unread_gesture_warning(data, pose_sd_deg):
        warnings.append(unread)
    ole: dict[str, OleSensor] = {}
    ole_rep: dict[str, OleFitReport] = {}
    offset_sd: dict[str, float] = {}
    gain_sd: dict[str, float] = {}
    for j in OLE_JOINTS:
        mmpc = rec.meta.device.ole_mm_per_count
        ole[j], resid, idx, note = _fit_ole(j, data, mmpc, ole_fit, ole_degree)
        ole_rep[j] = ole_report(j, ole[j], resid, idx, session.holds, note, lim)
        a_ref = np.array([r[1] for r in _ole_rows(j, data)])
        distinct = np.unique(np.round(a_ref, 1)).size
        n_par = min(ole_degree, distinct - 1) + 1 if ole_fit == "poly" else distinct
        offset_sd[j], gain_sd[j] = ole_fit_uncertainty(a_ref, resid, n_par)
    on_body = np.array([POSES[d.hold.pose].on_body for d in data])
    body_data = [d for d, b in zip(data, on_body, strict=True) if b]
    q_ref, q_sd = _reference(body_data, ole, pose_sd_deg, goniometer_sd_deg)
    r = np.array([d.accel_mean_g for d in body_data])
    r_table = np.array([d.accel_mean_g for d in data]).reshape(-1, 3, 3)[~on_body]
    body = lengths or SegmentLengths()
    extra_prov: dict[str, str] = {}
    if fit_carrying_angle:  # the search keeps the chain fit at its optimum
        body, chain, extra_prov["carrying_angle"] = _fit_carrying_angle(
            body, rec.meta.side, q_ref, q_sd, r, accel_model, r_table
        )
    else:  # the subject's carrying angle turns the forearm: fit on the subject's model
        chain = fit_chain(
            ArmModel.default(rec.meta.side, lengths=body), q_ref, q_sd, r, accel_model, r_table
        )
    fits, v, u = chain.fits, chain.v, chain.u
    R, mount_sd = chain.R, chain.mount_sd
    norm_mg = np.empty((len(data), 3))
    norm_mg[on_body], norm_mg[~on_body] = chain.norm_mg, chain.table_norm_mg
    cos = np.clip(np.einsum("kij,nkj,nki->nk", R, v, u), -1.0, 1.0)
    dir_deg = np.full((len(data), 3), np.nan)  # undefined on the table
    dir_deg[on_body] = np.rad2deg(np.arccos(cos))
    adjust = np.zeros(len(data))
    adjust[on_body] = np.rad2deg(np.max(np.abs(chain.dq), axis=1))
    accel: dict[str, AccelCalibration] = {}
    accel_rep: dict[str, AccelFitReport] = {}
    for k, f in enumerate(SENSOR_FRAMES):
        b, K, _, bias_sd = fits[k]
        accel[f] = AccelCalibration(
            AccelErrors(b, np.diag(K).copy(), K / np.diag(K)[:, None]), R[k]
        )
        accel_rep[f] = accel_report(
            f,
            accel[f],
            norm_mg[:, k],
            dir_deg[on_body, k],
            bias_sd * 1e3,
            np.rad2deg(mount_sd[k]),
            lim,
        )
    holds = tuple(
        hold_report(i, d, dir_deg[i], float(adjust[i]), norm_mg[i], ole, lim)
        for i, d in enumerate(data)
    )
    prov = {
        "kind": "fitted",
        "session": session.recording_source,
        "poses": session.poses_source,
        "fitted_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "olearm_version": VERSION,
        "ole_fit": ole_fit if ole_fit == "table" else f"poly{ole_degree}",
        "accel_model": accel_model,
        "pose_sd_deg": f"{pose_sd_deg:g}",
        "goniometer_sd_deg": f"{goniometer_sd_deg:g}",
        **extra_prov,
        **dict(provenance or {}),
    }
    unc = CalibrationUncertainty(
        offset_sd, gain_sd, {f: float(np.max(mount_sd[k])) for k, f in enumerate(SENSOR_FRAMES)}
    )
    cal = SubjectCalibration(ole, accel, body, rec.meta.side, prov, unc)
    return cal, CalibrationReport(ole_rep, accel_rep, holds, tuple(warnings))
