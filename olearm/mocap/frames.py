"""Anatomical frames from marker clusters: the thorax's heading, the humerus (epicondyles
blended with ISB's forearm-plane option), the forearm and the hand.

Conventions (olearm, docs/model.md): thorax x anterior, y left, z up; every segment frame
parallel to the thorax at the zero pose (arm hanging, thumb forward); right arm; positions
in metres, angles in radians unless the name says ``_deg``.

Measured on the six UE_ADL subjects (docs/ue_adl.md):

* the subjects face -2.8° to +2.9° from the lab's +Y: the heading comes from the line
  between the two acromion clusters of the static trial, not from the lab;
* the upper-arm cluster follows only part of the humerus' axial rotation: with the elbow
  flexed 70° or more it differs from the humerus of ISB's second option (the flexion axis
  normal to the plane of the humerus and forearm long axes) by a median of -6° to +23° per
  subject. The humerus here takes its axial rotation from the epicondyles near extension
  and from the forearm plane when flexed, blended smoothly in between (:data:`BLEND_DEG`);
* ISB's option assumes a carrying angle of zero; it is corrected with the subject's ulnar
  carrying angle measured in the static trial (:func:`static_ulnar_carrying_angle`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from olearm.errors import OlearmError
from olearm.mocap.markers import RigidCluster, reconstruct
from olearm.mocap.vicon import MarkerData

__all__ = [
    "BLEND_DEG",
    "ArmFrames",
    "R_lab_thorax_from_heading",
    "arm_frames",
    "blend_weight",
    "cluster_poses",
    "humerus_forearm_plane_axis",
    "lab_to_thorax",
    "static_ulnar_carrying_angle",
    "thorax_heading",
]

FloatArray = NDArray[np.float64]

BLEND_DEG: tuple[float, float] = (40.0, 70.0)
"""Elbow flexion [deg] (the angle between the humerus and forearm long axes) below which the
humerus' axial rotation comes from the epicondyles and above which it comes from the plane
of the humerus and forearm axes; smoothstep in between. Other windows (20-50°, 60-90°)
change the IK misfit by at most 0.4° on the UE_ADL subjects."""


def _unit(v: FloatArray) -> FloatArray:
    return np.asarray(v / np.linalg.norm(v, axis=-1, keepdims=True))


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.asarray(np.einsum("ni,ni->n", a, b))


def _cluster(names_prefix: str) -> list[str]:
    return [f"{names_prefix}{i}" for i in range(1, 5)]


def R_lab_thorax_from_heading(heading: float) -> FloatArray:
    """Thorax axes (columns) in lab coordinates, z = lab up, for a heading [rad].

    ``heading`` turns the thorax x (anterior) axis about lab +Z from lab +Y; 0 is a subject
    facing lab +Y (x = lab Y, y = -lab X).
    """
    c, s = np.cos(heading), np.sin(heading)
    x = np.array([-s, c, 0.0])
    z = np.array([0.0, 0.0, 1.0])
    return np.stack([x, np.cross(z, x), z], axis=1)


def thorax_heading(static: MarkerData, right: str = "RSHO", left: str = "LSHO") -> float:
    """The thorax heading [rad] of a static trial: its y axis (left) is the horizontal line
    from the right to the left acromion cluster's mean centroid.

    Raises:
        OlearmError: the trial lacks the acromion clusters.
    """
    names = _cluster(right) + _cluster(left)
    missing = [n for n in names if n not in static.positions]
    if missing:
        raise OlearmError(f"{static.source}: no acromion clusters for the heading: {missing}")
    lc = np.nanmean(static.stack(_cluster(left)), axis=1)
    rc = np.nanmean(static.stack(_cluster(right)), axis=1)
    v = np.nanmean(lc - rc, axis=0)
    if not np.all(np.isfinite(v)) or np.hypot(v[0], v[1]) < 0.05:
        raise OlearmError(f"{static.source}: the acromion clusters give no shoulder line")
    y = np.array([v[0], v[1], 0.0]) / np.hypot(v[0], v[1])
    x = np.cross(y, [0.0, 0.0, 1.0])
    return float(np.arctan2(-x[0], x[1]))


def lab_to_thorax(
    R_lab_thorax: FloatArray,
    rot: FloatArray | None = None,
    pts: FloatArray | None = None,
    origin: FloatArray | None = None,
) -> FloatArray:
    """Rotations ``(n, 3, 3)`` (R_lab_segment -> R_thorax_segment) or points ``(n, 3)`` [m]
    (lab -> thorax coordinates, relative to ``origin``)."""
    if rot is not None:
        return np.asarray(np.einsum("ji,njk->nik", R_lab_thorax, rot))
    if pts is None:
        raise OlearmError("lab_to_thorax needs rotations or points")
    return np.asarray((pts - (0.0 if origin is None else origin)) @ R_lab_thorax)


def cluster_poses(
    data: MarkerData, clusters: Mapping[str, RigidCluster]
) -> dict[str, tuple[FloatArray, FloatArray, FloatArray]]:
    """Per cluster: R_lab_cluster (n, 3, 3), origin (n, 3) [m] and RMS fit error (n,) [m]."""
    return {c: cl.pose(data.stack(cl.names)) for c, cl in clusters.items()}


def humerus_forearm_plane_axis(
    z_h: FloatArray, d_fa: FloatArray, carrying_angle: float = 0.0
) -> FloatArray:
    """The humerus' flexion axis (its +y, medial for the right arm) from the forearm.

    ISB's second humerus option (Wu et al. 2005): the axis normal to the plane of the humerus
    long axis and the forearm long axis. With a carrying angle c the axis is turned about the
    humerus long axis so that the distal forearm direction makes the model's angle with it
    (``y · d = -sin c``, the forearm tilted laterally by c as in the chain
    ``R_-y(flexion) R_-x(c)``); c = 0 is ISB's definition.

    Args:
        z_h: (n, 3) humerus long axis, unit, pointing proximally.
        d_fa: (n, 3) distal forearm direction, unit (elbow centre -> ulnar styloid).
        carrying_angle: c [rad].

    Returns:
        (n, 3) unit axes (NaN where the forearm is parallel to the humerus).
    """
    dp = d_fa - _dot(d_fa, z_h)[:, None] * z_h
    s = np.linalg.norm(dp, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        e1 = dp / s[:, None]
        sb = np.clip(-np.sin(carrying_angle) / s, -1.0, 1.0)
    e2 = np.cross(z_h, e1)
    return np.asarray(np.sqrt(1 - sb**2)[:, None] * e2 + sb[:, None] * e1)


def blend_weight(flexion_deg: FloatArray, lo: float, hi: float) -> FloatArray:
    """Smoothstep from 0 (at and below ``lo``) to 1 (at and above ``hi``), C¹-continuous."""
    u = np.clip((np.asarray(flexion_deg, float) - lo) / (hi - lo), 0.0, 1.0)
    return np.asarray(u * u * (3 - 2 * u))


@dataclass(frozen=True, eq=False)
class ArmFrames:
    """Anatomical frames of one trial, lab coordinates.

    Attributes:
        rot: 'upper_arm', 'forearm', 'hand' -> (n, 3, 3) R_lab_segment.
        origin: 'upper_arm' (GH), 'forearm' (elbow centre), 'hand' (wrist centre from the hand
            cluster), 'wrist_rlar' (the wrist centre from the forearm cluster) -> (n, 3) [m].
        flexion_deg: (n,) angle between the humerus and forearm long axes.
        weight: (n,) blend weight of the forearm-plane humerus.
        axial_plane_minus_epicondyle_deg: (n,) the forearm-plane humerus' axial rotation
            minus the epicondyle humerus' (+ internal).
        rot_epicondyle: (n, 3, 3) the humerus of the epicondyles alone (what the upper-arm
            cluster sees).
    """

    rot: Mapping[str, FloatArray]
    origin: Mapping[str, FloatArray]
    flexion_deg: FloatArray
    weight: FloatArray
    axial_plane_minus_epicondyle_deg: FloatArray
    rot_epicondyle: FloatArray


def arm_frames(
    poses: Mapping[str, tuple[FloatArray, FloatArray, FloatArray]],
    landmarks: Mapping[str, FloatArray],
    gh_upper_arm: FloatArray,
    R_handcluster_hand: FloatArray,
    *,
    ulnar_carrying_angle: float,
    blend_deg: tuple[float, float] | None = BLEND_DEG,
) -> ArmFrames:
    """Humerus, forearm and hand frames (lab) from the cluster poses.

    * humerus: origin GH (a point of the upper-arm cluster), z = elbow centre -> GH; its
      flexion axis y from the epicondyles (LEP -> MEP, made orthogonal) near extension and
      from the plane of the humerus axis and the ulnar axis (elbow centre -> ulnar styloid,
      :func:`humerus_forearm_plane_axis` with the ulnar carrying angle) when flexed: a turn
      about z by ``weight * (axial difference)``, so there is no jump. ``blend_deg=None``
      keeps the epicondyles throughout.
    * forearm: origin the elbow centre, z = wrist centre -> elbow centre, x from SPU to SPR
      made orthogonal; the styloids are carried by the HAND cluster (the forearm cluster
      misses most of the pronation the distal forearm shares with the hand).
    * hand: the hand cluster times its static offset, origin the wrist centre.

    Args:
        poses: cluster poses (:func:`cluster_poses`) of RUAR, RLAR and RHAN.
        landmarks: 'RLEP/RUAR', 'RMEP/RUAR', 'RSPR/RHAN', 'RSPU/RHAN', 'RSPR/RLAR',
            'RSPU/RLAR' in their cluster frames [m].
        gh_upper_arm: the GH centre in the upper-arm cluster frame [m].
        R_handcluster_hand: the hand frame in the hand-cluster frame.
        ulnar_carrying_angle: [rad], :func:`static_ulnar_carrying_angle`.
        blend_deg: the flexion window of the blend [deg], or None.
    """
    (ru, ou, _), (rl, ol, _), (rh, oh, _) = (poses[k] for k in ("RUAR", "RLAR", "RHAN"))
    lm = landmarks
    lep, mep = reconstruct(ru, ou, lm["RLEP/RUAR"]), reconstruct(ru, ou, lm["RMEP/RUAR"])
    gh = reconstruct(ru, ou, gh_upper_arm)
    ejc = 0.5 * (lep + mep)
    spr, spu = reconstruct(rh, oh, lm["RSPR/RHAN"]), reconstruct(rh, oh, lm["RSPU/RHAN"])
    wjc = 0.5 * (spr + spu)
    wjc_rlar = 0.5 * (reconstruct(rl, ol, lm["RSPR/RLAR"]) + reconstruct(rl, ol, lm["RSPU/RLAR"]))
    z = _unit(gh - ejc)
    y1 = _unit(np.cross(z, np.cross(mep - lep, z)))
    flex = np.degrees(np.arccos(np.clip(-_dot(z, _unit(wjc - ejc)), -1.0, 1.0)))
    y2 = humerus_forearm_plane_axis(z, _unit(spu - ejc), ulnar_carrying_angle)
    alpha = np.arctan2(_dot(np.cross(y1, y2), z), _dot(y1, y2))
    if blend_deg is None:
        w = np.zeros_like(flex)
    else:
        w = blend_weight(flex, *blend_deg)
    wa = np.where(w > 0, w * np.nan_to_num(alpha), 0.0)
    y = np.cos(wa)[:, None] * y1 + np.sin(wa)[:, None] * np.cross(z, y1)
    humerus = np.stack([np.cross(y, z), y, z], axis=2)
    zf = _unit(ejc - wjc)
    yf = _unit(np.cross(zf, spr - spu))
    forearm = np.stack([np.cross(yf, zf), yf, zf], axis=2)
    hand = np.einsum("nij,jk->nik", rh, R_handcluster_hand)
    return ArmFrames(
        rot={"upper_arm": humerus, "forearm": forearm, "hand": hand},
        origin={"upper_arm": gh, "forearm": ejc, "hand": wjc, "wrist_rlar": wjc_rlar},
        flexion_deg=flex,
        weight=w,
        axial_plane_minus_epicondyle_deg=np.degrees(alpha),
        rot_epicondyle=np.stack([np.cross(y1, z), y1, z], axis=2),
    )


def static_ulnar_carrying_angle(
    static: MarkerData,
    clusters: Mapping[str, RigidCluster],
    landmarks: Mapping[str, FloatArray],
    gh_upper_arm: FloatArray,
) -> float:
    """The ulnar carrying angle [rad] of the static trial: the tilt of the ulnar axis (elbow
    centre -> ulnar styloid) out of the plane normal to the epicondyle axis.

    In the static trial the landmarks sit where they were palpated (no skin motion yet): the
    one pose where the epicondyle axis is the anatomical one. 3.7-16.4° on the UE_ADL
    subjects.
    """
    poses = cluster_poses(static, clusters)
    f = arm_frames(
        poses, landmarks, gh_upper_arm, np.eye(3), ulnar_carrying_angle=0.0, blend_deg=None
    )
    rh, oh, _ = poses["RHAN"]
    d = _unit(reconstruct(rh, oh, landmarks["RSPU/RHAN"]) - f.origin["forearm"])
    return float(np.nanmean(np.arcsin(-_dot(f.rot_epicondyle[:, :, 1], d))))
