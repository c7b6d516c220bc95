"""Joint trajectories: a container, minimum-jerk segments, and the paper's reaching task."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from olearm.arm.spec import JOINT_NAMES, joint_index, joint_vector
from olearm.errors import OlearmError, ShapeError

__all__ = ["PROTOCOL_STEPS", "JointTrajectory", "hold", "min_jerk", "paper_protocol"]


@dataclass(frozen=True)
class JointTrajectory:
    """Joint angles, rates and accelerations sampled on a time grid.

    Attributes:
        t: times [s], (n,), strictly increasing.
        q: joint angles [rad], (n, nq).
        qd: joint rates [rad/s], (n, nq).
        qdd: joint accelerations [rad/s²], (n, nq).
        joint_names: names of the nq joints.
        name: label of the trajectory.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    joint_names: tuple[str, ...] = JOINT_NAMES
    name: str = ""

    def __post_init__(self) -> None:
        n, nq = self.t.size, len(self.joint_names)
        for attr in ("q", "qd", "qdd"):
            arr = getattr(self, attr)
            if arr.shape != (n, nq):
                raise ShapeError(attr, f"({n}, {nq})", arr.shape)
            if not np.all(np.isfinite(arr)):
                raise OlearmError(f"trajectory {attr} has non-finite values")
        if n < 2 or np.any(np.diff(self.t) <= 0):
            raise OlearmError("trajectory times must be at least 2 and strictly increasing")

    @classmethod
    def from_positions(
        cls, t: np.ndarray, q: np.ndarray, joint_names: Sequence[str] = JOINT_NAMES, name: str = ""
    ) -> JointTrajectory:
        """Rates and accelerations by central differences of sampled angles."""
        t = np.asarray(t, float)
        q = np.asarray(q, float)
        qd = np.gradient(q, t, axis=0)
        qdd = np.gradient(qd, t, axis=0)
        return cls(t, q, qd, qdd, tuple(joint_names), name)

    @property
    def rate_hz(self) -> float:
        """Mean sample rate [Hz]."""
        return float((self.t.size - 1) / (self.t[-1] - self.t[0]))


def min_jerk(
    times: Sequence[float] | np.ndarray, poses: np.ndarray, rate_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk (quintic, rest-to-rest) motion through via poses.

    Args:
        times: via-point times [s], strictly increasing, len k.
        poses: via poses, (k, nq) [rad].
        rate_hz: sample rate [Hz].

    Returns:
        t, q, qd, qdd sampled from times[0] to times[-1].
    """
    tv = np.asarray(times, float)
    P = np.asarray(poses, float)
    if P.ndim != 2 or P.shape[0] != tv.size:
        raise ShapeError("poses", f"({tv.size}, nq)", P.shape)
    if np.any(np.diff(tv) <= 0):
        raise OlearmError("via-point times must be strictly increasing")
    n = round((tv[-1] - tv[0]) * rate_hz) + 1
    t = tv[0] + np.arange(n) / rate_hz
    seg = np.clip(np.searchsorted(tv, t, side="right") - 1, 0, tv.size - 2)
    T = tv[seg + 1] - tv[seg]
    s = ((t - tv[seg]) / T)[:, None]
    d = P[seg + 1] - P[seg]
    q = P[seg] + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    qd = d * (30 * s**2 - 60 * s**3 + 30 * s**4) / T[:, None]
    qdd = d * (60 * s - 180 * s**2 + 120 * s**3) / (T**2)[:, None]
    return t, q, qd, qdd


PROTOCOL_STEPS: tuple[str, ...] = (
    "1 initial gesture (arm at the side)",
    "2 lift the arm as vertical as possible",
    "3 bend the elbow backwards",
    "4 return to 2",
    "5 bend the wrist backwards, then return to 2",
    "6 move the arm to horizontal",
    "7 roll the wrist, then back",
    "8 return to 1",
)


_PLANE, _ELEV, _ROT = "shoulder_plane", "shoulder_elevation", "shoulder_rotation"
_ELBOW, _PRON = "elbow_flexion", "forearm_pronation"
_WFLEX, _WDEV = "wrist_flexion", "wrist_deviation"


def hold(
    pose_deg: Mapping[str, float], seconds: float, rate_hz: float = 100.0, name: str = "hold"
) -> JointTrajectory:
    """A still arm: every joint held at ``pose_deg`` (joint -> angle [deg], others 0) for
    ``seconds`` [s], sampled at ``rate_hz`` [Hz]."""
    if not (np.isfinite(seconds) and seconds > 0 and np.isfinite(rate_hz) and rate_hz > 0):
        raise OlearmError(f"hold needs seconds > 0 and rate_hz > 0, got {seconds}, {rate_hz}")
    n = round(seconds * rate_hz) + 1
    q = np.broadcast_to(np.deg2rad(joint_vector(pose_deg)), (n, len(JOINT_NAMES))).copy()
    zeros = np.zeros_like(q)
    return JointTrajectory(np.arange(n) / rate_hz, q, zeros, zeros.copy(), JOINT_NAMES, name)


def paper_protocol(
    subject: int = 0,
    trial: int = 0,
    *,
    rate_hz: float = 100.0,
    duration_s: float = 10.0,
    seed: int = 2009,
) -> JointTrajectory:
    """The paper's arm-reaching task (§V-A, Fig. 6, steps 1-8), one trial.

    Subject-to-subject variability (peak angles, rest posture, tempo) is drawn from the
    subject index, trial-to-trial variability (a few degrees, ±5 % timing) from the trial
    index; both from ``seed``, so the same arguments always give the same motion.

    Args:
        subject: subject index (0-based).
        trial: trial index (0-based).
        rate_hz: sample rate [Hz].
        duration_s: trial duration [s] (the paper's 1000 samples at 100 Hz).
        seed: base seed.

    Returns:
        The trajectory, joints in :data:`olearm.arm.spec.JOINT_NAMES` order.
    """
    rs = np.random.default_rng([seed, subject])
    rt = np.random.default_rng([seed, subject, trial + 1])

    def pose(mean_deg: Mapping[str, float], sd_deg: Mapping[str, float]) -> np.ndarray:
        """A pose [rad] by joint name: the mean plus the subject's offsets (joints not named
        at 0, without spread)."""
        return np.deg2rad(joint_vector(mean_deg) + rs.normal(0, joint_vector(sd_deg)))

    sd_all = {_PLANE: 10, _ELEV: 3, _ROT: 8, _ELBOW: 4, _PRON: 8, _WFLEX: 4, _WDEV: 3}
    rest = pose(
        {_PLANE: 30, _ELEV: 8, _ROT: 10, _ELBOW: 12, _PRON: 10, _WFLEX: 5, _WDEV: 5}, sd_all
    )
    up = pose(
        {_PLANE: 85, _ELEV: 160, _ROT: 15, _ELBOW: 10, _PRON: 20, _WDEV: 5},
        {_PLANE: 8, _ELEV: 8, _ROT: 8, _ELBOW: 3, _PRON: 8, _WFLEX: 4, _WDEV: 3},
    )
    elbow_max = np.deg2rad(120 + rs.normal(0, 8))
    wrist_ext = np.deg2rad(-55 + rs.normal(0, 6))
    horiz = pose(
        {_PLANE: 80, _ELEV: 90, _ROT: 5, _ELBOW: 10, _PRON: 10, _WDEV: 5},
        {_PLANE: 8, _ELEV: 5, _ROT: 8, _ELBOW: 3, _PRON: 6, _WFLEX: 3, _WDEV: 3},
    )
    pron_hi = np.deg2rad(70 + rs.normal(0, 6))
    pron_lo = np.deg2rad(-50 + rs.normal(0, 6))

    def jitter(p: np.ndarray, sd: float = 2.0) -> np.ndarray:
        return p + np.deg2rad(rt.normal(0, sd, p.size))

    elbow_up = up.copy()
    elbow_up[joint_index(_ELBOW)] = elbow_max
    wrist_up = up.copy()
    wrist_up[joint_index(_WFLEX)] = wrist_ext
    roll_hi = horiz.copy()
    roll_hi[joint_index(_PRON)] = pron_hi
    roll_lo = horiz.copy()
    roll_lo[joint_index(_PRON)] = pron_lo
    poses = [rest, rest, up, elbow_up, up, wrist_up, up, horiz, roll_hi, roll_lo, horiz, rest, rest]
    poses = [poses[0]] + [jitter(p) for p in poses[1:-1]] + [poses[-1]]
    durations = np.array([0.4, 1.4, 0.9, 0.8, 0.7, 0.7, 1.0, 0.8, 1.0, 0.7, 1.2, 0.4])
    tempo = rs.uniform(0.9, 1.1) * rt.uniform(0.95, 1.05, durations.size)
    durations = durations * tempo
    durations *= duration_s / durations.sum()
    times = np.concatenate([[0.0], np.cumsum(durations)])
    t, q, qd, qdd = min_jerk(times, np.array(poses), rate_hz)
    return JointTrajectory(t, q, qd, qdd, JOINT_NAMES, f"protocol_s{subject + 1}_t{trial + 1}")
