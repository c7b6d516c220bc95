"""Sensor simulator: joint motion -> exactly what the hardware would record, plus truth.

Error sources (all seeded; see ``docs/simulator.md`` for the reasoning behind each value):

* OLE: a subject-specific true displacement curve Δx = R·(α + β·α²/2) (so the true SF
  is not 1 and varies with angle), R off its nominal value by ~10 %, skin slip as
  band-limited displacement noise, encoder quantization, an arbitrary zero count.
* Accelerometer: per-axis bias, scale and cross-axis error, white noise, 1/1024 g
  quantization and saturation at ±2 g; a mounting rotation of a few degrees; soft-tissue
  artefact as band-limited wobble of the module (rotation and translation).
* Link: node replies staggered within a polling cycle, timestamp jitter, random loss.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, sosfiltfilt
from scipy.spatial.transform import Rotation

from olearm.arm.anthropometry import SegmentLengths
from olearm.arm.model import GRAVITY_WORLD, ArmModel
from olearm.arm.spec import JOINT_NAMES, JOINTS, OLE_JOINTS, SENSOR_FRAMES
from olearm.calibration.model import NOMINAL_OLE_RADIUS_M, AccelCalibration
from olearm.calibration.subject import SubjectCalibration
from olearm.calibration.uncertainty import CalibrationUncertainty
from olearm.errors import OlearmError, ShapeError
from olearm.recording.model import DeviceConstants, Recording, RecordingMeta
from olearm.sensors.accel import STANDARD_GRAVITY, AccelErrors
from olearm.sensors.ole import OleSensor, ScaleFactorTable
from olearm.simulation.trajectory import JointTrajectory, paper_protocol

__all__ = [
    "SensorErrorModel",
    "Simulation",
    "Truth",
    "sample_subject",
    "simulate_mocap",
    "simulate_protocol",
    "simulate_trajectory",
]

SEGMENT_OF_SENSOR = {
    "upper_arm_sensor": "upper_arm",
    "forearm_sensor": "forearm",
    "hand_sensor": "hand",
}


@dataclass(frozen=True)
class SensorErrorModel:
    """Magnitudes of the simulated error sources (SI units unless the name says).

    Attributes:
        ole_radius_sd_frac: subject's true joint radius vs nominal, relative SD.
        ole_curvature_sd: SD of β in Δx = R·(α + β·α²/2) [1/rad].
        ole_skin_sd_mm: skin-slip displacement noise SD [mm].
        ole_skin_bw_hz: its bandwidth [Hz].
        accel_bias_sd_g: bias SD per axis [g].
        accel_scale_sd: scale-factor SD per axis (relative).
        accel_cross_sd: cross-axis coupling SD (off-diagonal of M).
        accel_noise_sd_g: white noise SD per sample [g].
        mount_sd_deg: module mounting rotation SD per axis [deg].
        sta_rot_sd_deg: soft-tissue wobble rotation SD per axis [deg].
        sta_rot_bw_hz: its bandwidth [Hz].
        sta_disp_sd_mm: soft-tissue wobble displacement SD per axis [mm].
        sta_disp_bw_hz: its bandwidth [Hz].
        node_offsets_s: time of each node's reply within the polling cycle [s].
        time_jitter_sd_s: host timestamp jitter SD [s].
        drop_prob: probability that a reply is lost.
    """

    ole_radius_sd_frac: float = 0.10
    ole_curvature_sd: float = 0.12
    ole_skin_sd_mm: float = 0.20
    ole_skin_bw_hz: float = 0.5
    accel_bias_sd_g: float = 0.020
    accel_scale_sd: float = 0.02
    accel_cross_sd: float = 0.01
    accel_noise_sd_g: float = 0.004
    mount_sd_deg: float = 5.0
    sta_rot_sd_deg: float = 1.0
    sta_rot_bw_hz: float = 2.0
    sta_disp_sd_mm: float = 0.3
    sta_disp_bw_hz: float = 3.0
    node_offsets_s: tuple[float, float, float] = (0.0, 0.001, 0.002)
    time_jitter_sd_s: float = 0.0003
    drop_prob: float = 0.005

    @classmethod
    def ideal(cls) -> SensorErrorModel:
        """No errors at all except the unavoidable quantization."""
        return cls(0, 0, 0, 0.5, 0, 0, 0, 0, 0, 0, 2.0, 0, 3.0, (0.0, 0.0, 0.0), 0, 0)


@dataclass(frozen=True)
class Truth:
    """Ground truth of a simulated recording.

    Attributes:
        traj: the true joint trajectory (on the recording's step grid).
        calibration: the subject's true calibration.
        hand_speed: speed of the wrist centre [m/s], (n,).
        subject: subject label.
        trial: trial label.
    """

    traj: JointTrajectory
    calibration: SubjectCalibration
    hand_speed: np.ndarray
    subject: str = ""
    trial: str = ""


@dataclass(frozen=True)
class Simulation:
    """A simulated recording and its truth."""

    recording: Recording
    truth: Truth


def _band_noise(
    rng: np.random.Generator, n: int, dims: int, sd: float, bw_hz: float, rate: float
) -> np.ndarray:
    if sd == 0 or n < 16:
        return np.zeros((n, dims))
    pad = int(rate / max(bw_hz, 0.05)) * 2
    w = rng.standard_normal((n + 2 * pad, dims))
    sos = butter(2, min(bw_hz / (rate / 2), 0.99), output="sos")
    x = sosfiltfilt(sos, w, axis=0)[pad : pad + n]
    return x / max(float(np.std(x)), 1e-12) * sd


def _true_curve(radius: float, beta: float, alpha: np.ndarray) -> np.ndarray:
    return radius * (alpha + 0.5 * beta * alpha**2)


def sample_subject(
    rng: np.random.Generator,
    *,
    lengths: SegmentLengths | None = None,
    side: str = "right",
    err: SensorErrorModel | None = None,
    device: DeviceConstants | None = None,
) -> tuple[SubjectCalibration, dict[str, float]]:
    """Draw one subject's true calibration.

    Returns:
        The true calibration (its OLE tables sample the true curve every 2.5°) and the
        curvature β per OLE joint [1/rad].
    """
    err = err or SensorErrorModel()
    dev = device or DeviceConstants()
    lengths = lengths or SegmentLengths.from_height(
        float(np.clip(rng.normal(1.75, 0.07), 1.5, 2.0))
    )
    ole, betas = {}, {}
    arm_limits = {j.name: (j.lower, j.upper) for j in JOINTS}
    for j in OLE_JOINTS:
        R = NOMINAL_OLE_RADIUS_M[j] * (1 + rng.normal(0, err.ole_radius_sd_frac))
        beta = float(np.clip(rng.normal(0, err.ole_curvature_sd), -0.3, 0.3))
        lo, hi = arm_limits[j]
        alpha = np.arange(lo - 0.2, hi + 0.2 + 1e-9, np.deg2rad(2.5))
        table = ScaleFactorTable(alpha, _true_curve(R, beta, alpha), R)
        zero = float(rng.integers(-500, 500))
        ole[j] = OleSensor(R, dev.ole_mm_per_count, zero, table)
        betas[j] = beta
    accel = {}
    for f in SENSOR_FRAMES:
        cross = rng.normal(0, err.accel_cross_sd, (3, 3))
        np.fill_diagonal(cross, 0.0)
        errors = AccelErrors(
            bias_g=rng.normal(0, err.accel_bias_sd_g, 3),
            scale=1 + rng.normal(0, err.accel_scale_sd, 3),
            misalignment=np.eye(3) + cross,
        )
        mount = Rotation.from_rotvec(np.deg2rad(rng.normal(0, err.mount_sd_deg, 3))).as_matrix()
        accel[f] = AccelCalibration(errors, mount)
    cal = SubjectCalibration(
        ole, accel, lengths, side, {"kind": "simulated truth"}, CalibrationUncertainty.zero()
    )
    return cal, betas


def simulate_trajectory(
    traj: JointTrajectory,
    *,
    arm: ArmModel | None = None,
    calibration: SubjectCalibration | None = None,
    err: SensorErrorModel | None = None,
    seed: int | np.random.Generator = 0,
    device: DeviceConstants | None = None,
    R_world_segment: Mapping[str, np.ndarray] | None = None,
    a_world_sensor: Mapping[str, np.ndarray] | None = None,
    subject: str = "",
    trial: str = "",
    R_world_sensor_off_body: np.ndarray | None = None,
) -> Simulation:
    """Synthesize a recording from a joint trajectory.

    Args:
        traj: true joint motion, sampled at the polling rate.
        arm: arm model; the default arm for the calibration's lengths if None.
        calibration: the subject's true calibration; drawn from ``seed`` if None.
        err: error magnitudes.
        seed: seed or generator for every random draw.
        device: device constants.
        R_world_segment: real segment orientations (n, 3, 3) per segment name
            ('upper_arm', 'forearm', 'hand') from motion capture; the model's if None.
        a_world_sensor: real sensor-point accelerations (n, 3) [m/s²] per segment name;
            the model's if None. Both or neither.
        subject: subject label.
        trial: trial label.
        R_world_sensor_off_body: (n, 3, 3, 3) module orientations, finite at the steps at
            which the modules lie still off the body (a table test before strapping on; no
            acceleration, no soft tissue; the mounting does not apply), NaN elsewhere.

    Returns:
        The recording and its truth.
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    err = err or SensorErrorModel()
    dev = device or DeviceConstants()
    if calibration is None:
        calibration, _ = sample_subject(rng, err=err, device=dev)
    arm = arm or ArmModel.default(calibration.side, lengths=calibration.lengths)
    if tuple(traj.joint_names) != JOINT_NAMES:
        raise OlearmError(f"trajectory joints {traj.joint_names} are not the arm's {JOINT_NAMES}")
    if (R_world_segment is None) != (a_world_sensor is None):
        raise OlearmError("give both R_world_segment and a_world_sensor, or neither")
    n = traj.t.size
    rate = traj.rate_hz
    kin_R = np.empty((n, 3, 3, 3))
    kin_a = np.empty((n, 3, 3))
    hand_speed = np.empty(n)
    for i in range(n):
        kin = arm.sensor_kinematics(traj.q[i], traj.qd[i], traj.qdd[i], (*SENSOR_FRAMES, "hand"))
        for k, f in enumerate(SENSOR_FRAMES):
            kin_R[i, k] = kin[f].R_world_sensor
            kin_a[i, k] = kin[f].a_world_sensor
        hand_speed[i] = float(np.linalg.norm(kin["hand"].v_world_sensor))
    if R_world_segment is not None and a_world_sensor is not None:
        for k, f in enumerate(SENSOR_FRAMES):
            seg = SEGMENT_OF_SENSOR[f]
            R_seg = np.asarray(R_world_segment[seg], float)
            a_real = np.asarray(a_world_sensor[seg], float)
            if R_seg.shape != (n, 3, 3) or a_real.shape != (n, 3):
                raise ShapeError(f"real motion of {seg}", f"({n}, 3, 3) and ({n}, 3)", R_seg.shape)
            R_seg_sensor = np.asarray(arm.model.frames[arm.frame_id(f)].placement.rotation)
            kin_R[:, k] = R_seg @ R_seg_sensor
            kin_a[:, k] = a_real

    off = np.zeros(n, bool)
    if R_world_sensor_off_body is not None:
        R_off = np.asarray(R_world_sensor_off_body, float)
        if R_off.shape != (n, 3, 3, 3):
            raise ShapeError("R_world_sensor_off_body", f"({n}, 3, 3, 3)", R_off.shape)
        off = np.all(np.isfinite(R_off.reshape(n, -1)), axis=1)

    encoder = np.empty((n, 3))
    for k, j in enumerate(OLE_JOINTS):
        ole = calibration.ole[j]
        alpha = traj.q[:, arm.joint_index(j)]
        dx = ole.angle_to_displacement(alpha)
        dx = dx + _band_noise(rng, n, 1, err.ole_skin_sd_mm * 1e-3, err.ole_skin_bw_hz, rate)[:, 0]
        encoder[:, k] = ole.displacement_to_counts(dx)

    accel = np.empty((n, 3, 3))
    spec = dev.accel
    for k, f in enumerate(SENSOR_FRAMES):
        cal = calibration.accel[f]
        wob_rot = np.deg2rad(_band_noise(rng, n, 3, err.sta_rot_sd_deg, err.sta_rot_bw_hz, rate))
        disp = _band_noise(rng, n, 3, err.sta_disp_sd_mm * 1e-3, err.sta_disp_bw_hz, rate)
        wob_acc = np.gradient(np.gradient(disp, traj.t, axis=0), traj.t, axis=0)
        R_true = kin_R[:, k] @ cal.R_model_sensor @ Rotation.from_rotvec(wob_rot).as_matrix()
        f_world = kin_a[:, k] + wob_acc - GRAVITY_WORLD
        if off.any():
            R_true[off] = R_off[off, k]
            f_world[off] = -GRAVITY_WORLD
        f_true = np.einsum("nji,nj->ni", R_true, f_world) / STANDARD_GRAVITY
        reading = cal.errors.apply(f_true) + rng.normal(0, err.accel_noise_sd_g, (n, 3))
        accel[:, k] = spec.g_to_counts(reading)

    present = rng.random((n, 3)) >= err.drop_prob
    jitter = rng.normal(0, err.time_jitter_sd_s, (n, 3))
    meta = RecordingMeta(rate_hz=round(rate, 6), subject=subject, side=calibration.side, device=dev)
    streams_t = traj.t[:, None] + np.asarray(err.node_offsets_s)[None, :] + jitter
    rec = Recording.from_arrays(streams_t, encoder, accel, present, meta)
    truth = Truth(traj, calibration, hand_speed, subject, trial)
    return Simulation(rec, truth)


def simulate_protocol(
    n_subjects: int = 5,
    n_trials: int = 10,
    *,
    seed: int = 2009,
    err: SensorErrorModel | None = None,
    rate_hz: float = 100.0,
) -> list[list[Simulation]]:
    """The paper's §V study: n_subjects x n_trials of the reaching task.

    Each subject gets its own anthropometry and true calibration (one session: the same
    for all of that subject's trials).

    Returns:
        simulations[subject][trial].
    """
    if n_subjects < 1 or n_trials < 1:
        raise OlearmError("need at least one subject and one trial")
    out = []
    for s in range(n_subjects):
        rng = np.random.default_rng([seed, 7, s])
        cal, _ = sample_subject(rng, err=err)
        arm = ArmModel.default(cal.side, lengths=cal.lengths)
        row = []
        for k in range(n_trials):
            traj = paper_protocol(s, k, rate_hz=rate_hz, seed=seed)
            row.append(
                simulate_trajectory(
                    traj,
                    arm=arm,
                    calibration=cal,
                    err=err,
                    seed=np.random.default_rng([seed, 11, s, k]),
                    subject=f"S{s + 1}",
                    trial=f"T{k + 1}",
                )
            )
        out.append(row)
    return out


def simulate_mocap(
    trial: object,
    *,
    seed: int | Sequence[int] = 0,
    err: SensorErrorModel | None = None,
    max_samples: int | None = None,
) -> Simulation:
    """Synthesize a recording from a real motion clip (:class:`olearm.mocap.ue_adl.MocapTrial`).

    The modules see the clip's real segment orientations and real sensor-point
    accelerations (the glenohumeral centre moves in reality, not in the model); the OLEs
    see the fitted joint angles; the truth is the fitted joint trajectory. The subject's
    true calibration is drawn from ``seed`` with the clip's measured segment lengths.

    Args:
        trial: a MocapTrial.
        seed: seed of every random draw.
        err: error magnitudes.
        max_samples: keep only the first samples (for quick runs).

    Returns:
        The recording and its truth.
    """
    rng = np.random.default_rng(seed)
    sl = slice(0, max_samples)
    t = np.asarray(trial.t)[sl]  # type: ignore[attr-defined]
    t = t - t[0]
    traj = JointTrajectory(
        t,
        np.asarray(trial.q)[sl],  # type: ignore[attr-defined]
        np.asarray(trial.qd)[sl],  # type: ignore[attr-defined]
        np.asarray(trial.qdd)[sl],  # type: ignore[attr-defined]
        JOINT_NAMES,
        str(trial.name),  # type: ignore[attr-defined]
    )
    lengths_d = dict(trial.lengths)  # type: ignore[attr-defined]
    lengths = SegmentLengths.measured(
        lengths_d["upper_arm"],
        lengths_d["forearm"],
        carrying_angle_deg=math.degrees(trial.carrying_angle),  # type: ignore[attr-defined]
    )
    cal, _ = sample_subject(rng, lengths=lengths, err=err)
    R = {k: np.asarray(v)[sl] for k, v in trial.R_thorax_segment.items()}  # type: ignore[attr-defined]
    a = {k: np.asarray(v)[sl] for k, v in trial.a_thorax_sensor.items()}  # type: ignore[attr-defined]
    subject = str(trial.name)[:6]  # type: ignore[attr-defined]
    return simulate_trajectory(
        traj,
        calibration=cal,
        err=err,
        seed=rng,
        R_world_segment=R,
        a_world_sensor=a,
        subject=subject,
        trial=str(trial.name),  # type: ignore[attr-defined]
    )
