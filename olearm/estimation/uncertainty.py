"""The reported joint SDs: the filter's covariance plus what the filter cannot see.

The filter's covariance holds what its model says: sensor noise, the motion model, skin
slip, what gravity cannot see and for how long. Three things it cannot hold are added to
each joint's variance, in quadrature (:class:`ReportedSd`):

* the calibration's errors (:class:`~olearm.calibration.uncertainty.CalibrationUncertainty`):
  an OLE joint's offset SD σ₀ and gain SD σ_g give σ₀² + (σ_g q)²; a joint resolved by
  gravity gets the mounting SD of the first module past it (a module turned by δ on its
  segment turns the static solution of that joint by about δ);
* with an accelerometer module out, a factor on the filter's SD of the joints it helped to
  see (:data:`DEGRADED_SD_FACTOR`);
* the model's mismatch with a real arm (soft tissue, the joint model, the truth's own
  limits), a floor per method and joint measured on real motion of the UE-ADL subjects,
  leave-one-subject-out (:data:`MODEL_MISMATCH_FLOOR_DEG`; ``olearm bench`` fits and
  reports it).

None of these change the estimate; they change how far to trust it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from olearm.arm.spec import (
    JOINT_NAMES,
    JOINTS,
    OLE_JOINTS,
    SEGMENT_END_JOINT,
    SENSOR_PLACEMENTS,
)
from olearm.calibration.uncertainty import CalibrationUncertainty
from olearm.errors import OlearmError, UnknownNameError
from olearm.sensors.channels import DEFAULT_LAYOUT

__all__ = ["DEGRADED_SD_FACTOR", "MODEL_MISMATCH_FLOOR_DEG", "ReportedSd", "first_module_past"]

MODEL_MISMATCH_FLOOR_DEG: dict[str, dict[str, float]] = {
    "ekf": {
        "shoulder_plane": 0.0,
        "shoulder_elevation": 0.0,
        "shoulder_rotation": 0.0,
        "elbow_flexion": 0.0,
        "forearm_pronation": 2.21,
        "wrist_flexion": 0.46,
        "wrist_deviation": 0.7,
    },
    "fixed_lag": {
        "shoulder_plane": 0.0,
        "shoulder_elevation": 0.0,
        "shoulder_rotation": 0.0,
        "elbow_flexion": 0.0,
        "forearm_pronation": 1.47,
        "wrist_flexion": 0.49,
        "wrist_deviation": 1.79,
    },
    "smoother": {
        "shoulder_plane": 0.0,
        "shoulder_elevation": 0.44,
        "shoulder_rotation": 1.23,
        "elbow_flexion": 0.0,
        "forearm_pronation": 1.58,
        "wrist_flexion": 0.47,
        "wrist_deviation": 2.38,
    },
}
"""Per method and joint, the model-mismatch SD added to the reported SD [deg]: the smallest
value that puts 95 % of the errors within ±2σ on real motion of the six UE-ADL subjects
(all 120 right-arm trials; ``olearm bench --ue-adl-loso`` fits it on all six, as here, and
scores each subject with the floor fitted on the other five)."""


DEGRADED_SD_FACTOR: dict[str, dict[str, dict[str, float]]] = {
    "ekf": {
        "ole_shoulder": {
            "shoulder_plane": 1.54,
            "shoulder_elevation": 2.5,
            "shoulder_rotation": 1.72,
            "forearm_pronation": 1.66,
        },
        "ole_elbow": {
            "elbow_flexion": 2.96,
            "forearm_pronation": 1.27,
            "wrist_deviation": 1.15,
        },
        "accel_upper_arm": {
            "shoulder_plane": 1.23,
            "shoulder_elevation": 4.34,
            "shoulder_rotation": 2.59,
            "forearm_pronation": 2.41,
        },
        "accel_forearm": {
            "elbow_flexion": 2.28,
            "forearm_pronation": 1.86,
            "wrist_deviation": 1.6,
        },
        "accel_hand": {
            "wrist_flexion": 1.38,
        },
    },
    "fixed_lag": {
        "ole_shoulder": {
            "shoulder_plane": 1.56,
            "shoulder_elevation": 2.67,
            "shoulder_rotation": 1.84,
            "forearm_pronation": 2.1,
        },
        "ole_elbow": {
            "shoulder_plane": 1.02,
            "elbow_flexion": 3.47,
            "forearm_pronation": 1.52,
            "wrist_deviation": 1.34,
        },
        "ole_wrist": {
            "shoulder_plane": 1.03,
            "wrist_flexion": 1.02,
        },
        "accel_upper_arm": {
            "shoulder_plane": 1.25,
            "shoulder_elevation": 4.99,
            "shoulder_rotation": 2.97,
            "forearm_pronation": 2.94,
        },
        "accel_forearm": {
            "shoulder_plane": 1.02,
            "elbow_flexion": 2.61,
            "forearm_pronation": 2.23,
            "wrist_deviation": 1.95,
        },
        "accel_hand": {
            "shoulder_plane": 1.03,
            "wrist_flexion": 1.41,
        },
    },
    "smoother": {
        "ole_shoulder": {
            "shoulder_plane": 2.17,
            "shoulder_elevation": 3.81,
            "shoulder_rotation": 2.42,
            "forearm_pronation": 2.92,
        },
        "ole_elbow": {
            "shoulder_plane": 1.06,
            "shoulder_elevation": 1.34,
            "shoulder_rotation": 1.5,
            "elbow_flexion": 7.96,
            "forearm_pronation": 2.73,
            "wrist_deviation": 2.1,
        },
        "ole_wrist": {
            "shoulder_plane": 1.04,
            "wrist_flexion": 1.2,
        },
        "accel_upper_arm": {
            "shoulder_plane": 1.73,
            "shoulder_elevation": 6.6,
            "shoulder_rotation": 4.5,
            "forearm_pronation": 4.4,
        },
        "accel_forearm": {
            "shoulder_plane": 1.07,
            "shoulder_elevation": 1.45,
            "shoulder_rotation": 1.17,
            "elbow_flexion": 4.62,
            "forearm_pronation": 3.66,
            "wrist_flexion": 1.02,
            "wrist_deviation": 2.75,
        },
        "accel_hand": {
            "shoulder_plane": 1.04,
        },
    },
}
"""Per method, per sensor channel (:data:`~olearm.sensors.channels.DEFAULT_LAYOUT` names)
and joint: the factor on the filter's SD while that channel is out (flagged faulty, stuck,
implausible or dead: :data:`~olearm.estimation.health.OUT_BITS`): with a sensor missing,
the joints it helped to see are seen through the others, more non-linearly, and the
covariance is too sure of itself (the smoother's most). Fitted by
``tools/fit_degraded_sd.py``: the 95 % quantile of |error| / 2σ where the channel is out,
over every fault kind on every node of 5 simulated protocol trials and one real-motion
trial of each UE-ADL subject. Joints and channels not named: 1."""


def first_module_past(joint: str) -> str:
    """The sensor frame of the first module distal to (or at) a joint: the one whose
    orientation resolves that joint when gravity does."""
    k = JOINT_NAMES.index(joint)
    best = min(
        (SEGMENT_END_JOINT[sp.parent], sp.frame)
        for sp in SENSOR_PLACEMENTS
        if SEGMENT_END_JOINT[sp.parent] >= k
    )
    return best[1]


@dataclass(frozen=True)
class ReportedSd:
    """What the reported SD of each joint adds to the filter's (module docstring).

    Attributes:
        offset_var: constant variance per joint [rad²] (nq,): OLE offsets, mountings.
        gain_var: variance per joint proportional to the angle squared (nq,): OLE gains.
        floor: model-mismatch SD per joint [rad] (nq,).
        degraded: factor on the filter's SD per sensor channel out and joint
            (n_channels, nq), channels as :data:`~olearm.sensors.channels.DEFAULT_LAYOUT`.
    """

    offset_var: np.ndarray
    gain_var: np.ndarray
    floor: np.ndarray
    degraded: np.ndarray | None = None

    @classmethod
    def build(
        cls,
        uncertainty: CalibrationUncertainty,
        method: str,
        floors_deg: Mapping[str, Mapping[str, float]] | None = None,
    ) -> ReportedSd:
        """The additions for a calibration's uncertainty and a method.

        Args:
            uncertainty: the calibration's uncertainty.
            method: "ekf", "fixed_lag" or "smoother" (``ekf_naive`` as ``ekf``).
            floors_deg: method -> joint -> model-mismatch SD [deg];
                :data:`MODEL_MISMATCH_FLOOR_DEG` if None, ``{}`` for none.
        """
        table = MODEL_MISMATCH_FLOOR_DEG if floors_deg is None else floors_deg
        key = "ekf" if method == "ekf_naive" else method
        if key not in ("ekf", "fixed_lag", "smoother"):
            raise UnknownNameError(
                "method with a reported SD", method, ["ekf", "fixed_lag", "smoother"]
            )
        per_joint = table.get(key, {})
        unknown = [j for j in per_joint if j not in JOINT_NAMES]
        if unknown:
            raise UnknownNameError("joint", unknown[0], list(JOINT_NAMES))
        nq = len(JOINTS)
        offset_var, gain_var = np.zeros(nq), np.zeros(nq)
        for k, j in enumerate(JOINT_NAMES):
            if j in OLE_JOINTS:
                offset_var[k] = uncertainty.ole_offset_sd[j] ** 2
                gain_var[k] = uncertainty.ole_gain_sd[j] ** 2
            else:
                offset_var[k] = uncertainty.mounting_sd[first_module_past(j)] ** 2
        floor = np.deg2rad([float(per_joint.get(j, 0.0)) for j in JOINT_NAMES])
        if not np.all(np.isfinite(floor) & (floor >= 0)):
            raise OlearmError(f"model-mismatch floors must be >= 0 deg, got {per_joint}")
        names = DEFAULT_LAYOUT.names
        degraded = np.ones((len(names), nq))
        for m, channel in enumerate(names):
            for j, c in DEGRADED_SD_FACTOR.get(key, {}).get(channel, {}).items():
                degraded[m, JOINT_NAMES.index(j)] = c
        return cls(offset_var, gain_var, floor, degraded)

    def joint_sd(self, q: np.ndarray, sd: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The reported SDs [rad] (..., nq) for the filter's joint SDs ``sd`` [rad] at the
        estimated angles ``q`` [rad] (both (..., nq)), with ``out`` (..., n_channels) the
        sensor channels out at each step (:data:`DEGRADED_SD_FACTOR`)."""
        q = np.asarray(q, float)
        sd = np.asarray(sd, float)
        if out is not None and self.degraded is not None:
            gone = np.asarray(out, bool)
            factor = np.where(gone[..., :, None], self.degraded, 1.0).max(axis=-2)
            sd = sd * factor
        var = np.square(sd) + self.offset_var + self.gain_var * np.square(q)
        return np.sqrt(var + np.square(self.floor))
