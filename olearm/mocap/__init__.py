"""Optical motion capture: Vicon CSV, marker gaps and rigid clusters, functional joint
centres, IK onto the arm spec, and the UE_ADL database's real arm motion.

Names load their module on first use (``import olearm.mocap`` is cheap).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from olearm._package import lazy_exports

if TYPE_CHECKING:
    from olearm.mocap.ik import (
        JOINT_LIMITS_DEG,
        fit_carrying_angle,
        fit_joint_angles,
        segment_rotations,
        sensor_points,
    )
    from olearm.mocap.markers import (
        Gap,
        RigidCluster,
        differentiate,
        fill_gaps,
        fill_marker_gaps,
        find_gaps,
        functional_joint_centre,
        lowpass,
        reconstruct,
    )
    from olearm.mocap.trial import MocapTrial, available_trials, load_trial, save_trial
    from olearm.mocap.ue_adl import (
        ACCEL_CUTOFF_HZ,
        R_LAB_THORAX,
        ClusterCalibration,
        Participant,
        calibrate_subject,
        process_trial,
        read_adlinfo,
        subject_carrying_angle,
        trial_from_markers,
    )
    from olearm.mocap.vicon import MarkerData, read_vicon_csv

__all__ = [
    "ACCEL_CUTOFF_HZ",
    "JOINT_LIMITS_DEG",
    "R_LAB_THORAX",
    "ClusterCalibration",
    "Gap",
    "MarkerData",
    "MocapTrial",
    "Participant",
    "RigidCluster",
    "available_trials",
    "calibrate_subject",
    "differentiate",
    "fill_gaps",
    "fill_marker_gaps",
    "find_gaps",
    "fit_carrying_angle",
    "fit_joint_angles",
    "functional_joint_centre",
    "load_trial",
    "lowpass",
    "process_trial",
    "read_adlinfo",
    "read_vicon_csv",
    "reconstruct",
    "save_trial",
    "segment_rotations",
    "sensor_points",
    "subject_carrying_angle",
    "trial_from_markers",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "ACCEL_CUTOFF_HZ": ".ue_adl",
        "ClusterCalibration": ".ue_adl",
        "Gap": ".markers",
        "JOINT_LIMITS_DEG": ".ik",
        "MarkerData": ".vicon",
        "MocapTrial": ".trial",
        "Participant": ".ue_adl",
        "R_LAB_THORAX": ".ue_adl",
        "RigidCluster": ".markers",
        "available_trials": ".trial",
        "calibrate_subject": ".ue_adl",
        "differentiate": ".markers",
        "fill_gaps": ".markers",
        "fill_marker_gaps": ".markers",
        "find_gaps": ".markers",
        "fit_carrying_angle": ".ik",
        "fit_joint_angles": ".ik",
        "functional_joint_centre": ".markers",
        "load_trial": ".trial",
        "lowpass": ".markers",
        "process_trial": ".ue_adl",
        "read_adlinfo": ".ue_adl",
        "read_vicon_csv": ".vicon",
        "reconstruct": ".markers",
        "save_trial": ".trial",
        "segment_rotations": ".ik",
        "sensor_points": ".ik",
        "subject_carrying_angle": ".ue_adl",
        "trial_from_markers": ".ue_adl",
    },
)
