"""Real right-arm motion from the UE_ADLdatabase (Vicon markers) in the olearm arm convention.

Source data: UE_ADLdatabase by Mia Huang, San Francisco State University
(github.com/MiaH-kin/UE_ADLdatabase, commit d196e59b, 2021-12-29), MIT licence.

Thorax frame (fixed in the lab, trunk kept still): x anterior (lab Y), y left (lab -X),
z up (lab Z), origin at the trial's mean glenohumeral (GH) centre. Joint chain (intrinsic)::

    R_thorax_humerus  = Rz(q0) R_-x(q1) Rz(q2)
    R_humerus_forearm = R_-y(q3) Rz(q4)
    R_forearm_hand    = Rx(q5) Ry(q6)

See ``docs/ue_adl.md`` for the processing and the measured accuracy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from olearm.arm.spec import SEGMENTS
from olearm.errors import FormatError, MissingDependencyError, OlearmError, UnknownNameError
from olearm.mocap.ik import fit_carrying_angle, fit_joint_angles, sensor_points
from olearm.mocap.markers import (
    RigidCluster,
    differentiate,
    fill_marker_gaps,
    functional_joint_centre,
    lowpass,
    reconstruct,
)
from olearm.mocap.trial import MocapTrial
from olearm.mocap.vicon import MarkerData, read_vicon_csv

__all__ = [
    "ACCEL_CUTOFF_HZ",
    "R_LAB_THORAX",
    "ClusterCalibration",
    "Participant",
    "calibrate_subject",
    "process_trial",
    "read_adlinfo",
    "subject_carrying_angle",
    "trial_from_markers",
]

FloatArray = NDArray[np.float64]

ACCEL_CUTOFF_HZ = 4.0
"""Low-pass cutoff before differentiating marker positions [Hz]. The wrist centre seen by
the hand cluster and by the forearm cluster is one point; the two accelerations differ by
0.41-0.60 m/s² RMS at 6 Hz but 0.22-0.33 m/s² at 4 Hz, while the forearm cluster's own
acceleration changes by < 0.05 m/s² between 4 and 6 Hz: the 4-6 Hz band of the hand
cluster is marker flicker, which a real accelerometer would not see (docs/ue_adl.md)."""

R_LAB_THORAX = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
"""Columns: thorax x, y, z axes in lab coordinates."""

_CLUSTERS = ("RSHO", "RUAR", "RLAR", "RHAN")
_LANDMARKS = ("RLEP", "RMEP", "RSPR", "RSPU")
_STYL = ("RHAN", "RLAR")


@dataclass(frozen=True, eq=False)
class Participant:
    """One row of ADLinfo.xlsx.

    Attributes:
        subject: e.g. 'ADL001'.
        height_m: body height (m).
        mass_kg: body mass (kg).
        upper_arm_m: side ('L', 'R') -> measured upper-arm length (m).
        forearm_m: side ('L', 'R') -> measured forearm length (m).
    """

    subject: str
    height_m: float
    mass_kg: float
    upper_arm_m: Mapping[str, float]
    forearm_m: Mapping[str, float]


def read_adlinfo(path: str | Path) -> dict[str, Participant]:
    """Participants with complete data in ADLinfo.xlsx (lengths there are in mm).

    Raises:
        FormatError: missing column or non-numeric value.
    """
    try:
        import openpyxl
    except ImportError as exc:  # pragma: no cover (depends on the install)
        raise MissingDependencyError("openpyxl", "mocap", "reading ADLinfo.xlsx") from exc

    try:
        rows = list(openpyxl.load_workbook(path, data_only=True).active.iter_rows(values_only=True))
    except (OSError, ValueError, KeyError) as exc:
        raise FormatError(f"cannot read workbook: {exc}", source=str(path)) from exc
    head = [str(h).strip() if h is not None else "" for h in rows[0]]
    need = ("Participant", "Height", "Weight", "LUA", "LLA", "RUA", "RLA")
    for col in need:
        if col not in head:
            raise FormatError("missing column", source=str(path), line=1, field=col)
    idx = {c: head.index(c) for c in need}
    out = {}
    for line, row in enumerate(rows[1:], start=2):
        vals = [row[idx[c]] for c in need[1:]]
        if row[idx["Participant"]] is None or all(v is None for v in vals):
            continue
        for c, v in zip(need[1:], vals, strict=True):
            if not isinstance(v, int | float):
                raise FormatError(f"{v!r} is not a number", source=str(path), line=line, field=c)
        h, m, lua, lla, rua, rla = (float(v) for v in vals)
        subj = str(row[idx["Participant"]])
        out[subj] = Participant(
            subj, h, m, {"L": lua / 1e3, "R": rua / 1e3}, {"L": lla / 1e3, "R": rla / 1e3}
        )
    return out


@dataclass(frozen=True, eq=False)
class ClusterCalibration:
    """Where the anatomical points and frames sit in the marker clusters (right arm).

    Attributes:
        subject: subject prefix of the marker names.
        clusters: 'RSHO', 'RUAR', 'RLAR', 'RHAN' -> cluster shape from the static trial.
        gh_acromion: GH centre in the acromion (RSHO) cluster frame (m).
        gh_upper_arm: GH centre in the upper-arm (RUAR) cluster frame (m).
        gh_residual_m: per-frame distance (m) between the two GH estimates, over all the
            frames used by the functional fit.
        landmarks: 'MARKER/CLUSTER' -> local coordinates (m) of 'RLEP', 'RMEP' in RUAR and
            'RSPR', 'RSPU' in both RHAN and RLAR.
        R_handcluster_hand: hand anatomical frame in the hand cluster frame (static trial
            with the wrist taken as neutral).
    """

    subject: str
    clusters: Mapping[str, RigidCluster]
    gh_acromion: FloatArray
    gh_upper_arm: FloatArray
    gh_residual_m: FloatArray
    landmarks: Mapping[str, FloatArray]
    R_handcluster_hand: FloatArray


def _poses(data: MarkerData, clusters: Mapping[str, RigidCluster]) -> dict[str, tuple]:
    return {c: cl.pose(data.stack(cl.names)) for c, cl in clusters.items()}


def _frame(z_from: FloatArray, z_to: FloatArray, v: FloatArray, v_is_x: bool) -> FloatArray:
    """Frames ``(n, 3, 3)`` with z along ``z_to - z_from`` and x (or y) closest to ``v``."""
    z = z_to - z_from
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    w = np.cross(z, v) if v_is_x else np.cross(v, z)
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    x, y = (np.cross(w, z), w) if v_is_x else (w, np.cross(z, w))
    return np.stack([x, y, z], axis=2)


def _arm_frames(
    cal: ClusterCalibration, poses: Mapping[str, tuple], styloids: str = "RHAN"
) -> tuple[dict[str, FloatArray], dict[str, FloatArray]]:
    """Anatomical orientations and origins in lab coordinates (m)."""
    if styloids not in ("RHAN", "RLAR"):
        raise UnknownNameError("styloid cluster", styloids, ("RHAN", "RLAR"))
    (ru, ou, _), (rs, os_, _), (rh, oh, _) = (poses[c] for c in ("RUAR", styloids, "RHAN"))
    lm = cal.landmarks
    lep, mep = reconstruct(ru, ou, lm["RLEP/RUAR"]), reconstruct(ru, ou, lm["RMEP/RUAR"])
    spr = reconstruct(rs, os_, lm[f"RSPR/{styloids}"])
    spu = reconstruct(rs, os_, lm[f"RSPU/{styloids}"])
    gh, ejc, wjc = reconstruct(ru, ou, cal.gh_upper_arm), 0.5 * (lep + mep), 0.5 * (spr + spu)
    rot = {
        "upper_arm": _frame(ejc, gh, mep - lep, v_is_x=False),
        "forearm": _frame(wjc, ejc, spr - spu, v_is_x=True),
        "hand": np.einsum("nij,jk->nik", rh, cal.R_handcluster_hand),
    }
    wjc_hand = 0.5 * (reconstruct(rh, oh, lm["RSPR/RHAN"]) + reconstruct(rh, oh, lm["RSPU/RHAN"]))
    return rot, {"upper_arm": gh, "forearm": ejc, "hand": wjc_hand, "wrist": wjc}


def calibrate_subject(static: MarkerData, functional: Sequence[MarkerData]) -> ClusterCalibration:
    """Place the GH centre, epicondyles, styloids and hand frame in the marker clusters.

    The GH centre is the functional (SCoRE) centre of the upper-arm cluster relative to the
    acromion cluster over all ``functional`` trials; the landmarks come from ``static``
    (epicondyles in the upper-arm cluster, styloids in both the hand and forearm clusters).

    Args:
        static: the subject's static trial (landmarks visible).
        functional: dynamic trials of the same subject (gaps are ignored).

    Raises:
        OlearmError: missing markers, or no dynamic trial.
    """
    miss = [
        m
        for m in (*_LANDMARKS, *(f"{c}{i}" for c in _CLUSTERS for i in range(1, 5)))
        if m not in static.positions
    ]
    if miss:
        raise OlearmError(f"{static.source}: static trial lacks markers {miss}")
    if not functional:
        raise OlearmError("calibrate_subject needs at least one dynamic trial")
    clusters = {}
    for c in _CLUSTERS:
        names = [f"{c}{i}" for i in range(1, 5)]
        clusters[c] = RigidCluster.from_markers(names, static.stack(names))
    ps = [_poses(d, {k: clusters[k] for k in ("RSHO", "RUAR")}) for d in functional]
    cat = [np.concatenate([p[c][j] for p in ps]) for c in ("RSHO", "RUAR") for j in (0, 1)]
    gh_a, gh_u, dist = functional_joint_centre(*cat)
    st = _poses(static, clusters)
    lm = {
        f"{m}/{c}": clusters[c].to_local(st[c][0], st[c][1], static.marker(m))
        for m, cs in zip(_LANDMARKS, (("RUAR",), ("RUAR",), _STYL, _STYL), strict=True)
        for c in cs
    }
    cal = ClusterCalibration(static.subject, clusters, gh_a, gh_u, dist, lm, np.eye(3))
    rot, _ = _arm_frames(cal, st)
    rel = np.einsum("nji,njk->nik", st["RHAN"][0], rot["forearm"])
    r_hc_hand = Rotation.from_matrix(rel[~np.isnan(rel).any(axis=(1, 2))]).mean().as_matrix()
    return ClusterCalibration(static.subject, clusters, gh_a, gh_u, dist, lm, r_hc_hand)


def trial_from_markers(
    name: str,
    data: MarkerData,
    cal: ClusterCalibration,
    *,
    participant: Participant | None = None,
    cutoff_hz: float = ACCEL_CUTOFF_HZ,
    max_gap_frames: int = 10,
    styloids: str = "RHAN",
    carrying_angle: float = 0.0,
) -> MocapTrial:
    """Process one dynamic trial with a subject calibration.

    Args:
        name: trial name.
        data: the trial's markers.
        cal: the subject's calibration.
        participant: measured anthropometry, for ``lengths``.
        cutoff_hz: low-pass cutoff before differentiation (Hz).
        max_gap_frames: longest cluster-marker gap to interpolate (frames).
        styloids: cluster that carries the styloids (hence the wrist centre and the
            forearm's axial rotation): 'RHAN' (default, see docs/ue_adl.md) or 'RLAR'.
        carrying_angle: the subject's carrying angle for the IK (rad); see
            :func:`subject_carrying_angle`.

    Raises:
        OlearmError: a cluster marker has a gap longer than ``max_gap_frames`` (trim it).
    """
    names = [n for cl in cal.clusters.values() for n in cl.names]
    data, gaps = fill_marker_gaps(data, max_gap_frames, names)
    if any(not g.filled for g in gaps):
        bad = [f"{g.marker}[{g.start}:{g.stop}]" for g in gaps if not g.filled]
        raise OlearmError(f"{name}: unfillable marker gaps {bad}")
    rot_lab, org_lab = _arm_frames(cal, _poses(data, cal.clusters), styloids)
    origin = org_lab["upper_arm"].mean(axis=0)
    rot = {s: np.einsum("ji,njk->nik", R_LAB_THORAX, rot_lab[s]) for s in SEGMENTS}
    org = {s: (org_lab[s] - origin) @ R_LAB_THORAX for s in SEGMENTS}
    ejc_local = 0.5 * (cal.landmarks["RLEP/RUAR"] + cal.landmarks["RMEP/RUAR"])
    l_ua = float(np.linalg.norm(cal.gh_upper_arm - ejc_local))
    l_fa = float(np.median(np.linalg.norm(org_lab["forearm"] - org_lab["wrist"], axis=1)))
    pts = sensor_points(l_ua, l_fa)
    p = {s: org[s] + np.einsum("nij,j->ni", rot[s], pts[s]) for s in SEGMENTS}
    fs = data.rate_hz
    a = {s: differentiate(differentiate(lowpass(p[s], fs, cutoff_hz), fs), fs) for s in SEGMENTS}
    q, resid = fit_joint_angles(rot, carrying_angle=carrying_angle)
    qd = differentiate(lowpass(q, fs, cutoff_hz), fs)
    part, nan = participant, float("nan")
    lengths = {
        "upper_arm": l_ua,
        "forearm": l_fa,
        "upper_arm_adlinfo": nan,
        "forearm_adlinfo": nan,
        "height": nan,
    }
    if part is not None:
        lengths |= {
            "upper_arm_adlinfo": part.upper_arm_m["R"],
            "height": part.height_m,
            "forearm_adlinfo": part.forearm_m["R"],
        }
    t = np.asarray((data.frames - data.frames[0]) / fs, dtype=np.float64)
    arrays = {"t": t, "q": q, "qd": qd, "qdd": differentiate(qd, fs), "ik_residual_deg": resid}
    return MocapTrial(
        name,
        fs,
        R_thorax_segment=rot,
        p_thorax_sensor=p,
        a_thorax_sensor=a,
        gh_centre=org["upper_arm"],
        lengths=lengths,
        cutoff_hz=cutoff_hz,
        carrying_angle=carrying_angle,
        **arrays,
    )


def subject_carrying_angle(
    cal: ClusterCalibration, trials: Sequence[MarkerData], max_gap_frames: int = 10
) -> float:
    """The subject's carrying angle (rad): the best IK fit over all its dynamic trials.

    Args:
        cal: the subject's calibration.
        trials: the subject's dynamic trials.
        max_gap_frames: longest cluster-marker gap to interpolate (frames).

    Raises:
        OlearmError: no trial, or no frame with every segment.
    """
    if not trials:
        raise OlearmError("subject_carrying_angle needs at least one dynamic trial")
    names = [n for cl in cal.clusters.values() for n in cl.names]
    parts = []
    for data in trials:
        filled, _ = fill_marker_gaps(data, max_gap_frames, names)
        rot, _ = _arm_frames(cal, _poses(filled, cal.clusters))
        parts.append({k: np.einsum("ji,njk->nik", R_LAB_THORAX, rot[k][::5]) for k in SEGMENTS})
    parts.sort(key=lambda p: p["hand"].tobytes())  # the same frames in any trial order
    pooled = {k: np.concatenate([p[k] for p in parts]) for k in SEGMENTS}
    return fit_carrying_angle(pooled, every=1)


def process_trial(
    raw_csv: str | Path,
    static_csv: str | Path,
    *,
    functional_csvs: Sequence[str | Path] = (),
    adlinfo_xlsx: str | Path | None = None,
    name: str | None = None,
    cutoff_hz: float = ACCEL_CUTOFF_HZ,
    max_gap_frames: int = 10,
) -> MocapTrial:
    """Process one raw dynamic trial from its Vicon CSV and the subject's static CSV.

    Args:
        raw_csv: dynamic trial.
        static_csv: the subject's static trial.
        functional_csvs: more dynamic trials of the subject for the GH-centre fit (the
            trial itself is always used).
        adlinfo_xlsx: optional ADLinfo.xlsx for the measured lengths.
        name: trial name; default the file stem.
        cutoff_hz: low-pass cutoff before differentiation (Hz).
        max_gap_frames: longest cluster-marker gap to interpolate (frames).
    """
    data = read_vicon_csv(raw_csv)
    extra = [read_vicon_csv(f) for f in functional_csvs]
    cal = calibrate_subject(read_vicon_csv(static_csv), [data, *extra])
    part = read_adlinfo(adlinfo_xlsx).get(data.subject) if adlinfo_xlsx else None
    return trial_from_markers(
        name or Path(raw_csv).stem,
        data,
        cal,
        participant=part,
        cutoff_hz=cutoff_hz,
        max_gap_frames=max_gap_frames,
        carrying_angle=subject_carrying_angle(cal, [data, *extra], max_gap_frames),
    )
