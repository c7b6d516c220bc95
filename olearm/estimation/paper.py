"""The paper's own reconstruction (§II-B eq. 4, §IV-B eqs. 6-11), applied to the arm model.

Per sample, independently of every other sample:

1. the OLE angles give shoulder_plane, elbow_flexion and wrist_flexion (eqs. 1-3);
2. each accelerometer gives its module's pitch and roll by eq. 4, as if at rest (the
   reading is taken to be gravity alone);
3. the sequential decomposition: with shoulder_plane known, the upper-arm module's pitch
   and roll fix shoulder_elevation and shoulder_rotation (eqs. 6-7: T_1^0 = (T_0^w)⁻¹ T_1^w);
   then with every proximal joint known, the hand module's pitch and roll fix
   forearm_pronation and wrist_deviation (eqs. 8-11). As in the paper, the forearm
   module's accelerometer is not used.

Each two-angle step is solved on the model by damped Gauss-Newton from the previous
sample's solution. Its weaknesses are kept on purpose: eq. 4 cannot tell a segment
pointing up from one pointing down, roll is undefined at ±90° pitch, and motion
accelerations are read as tilt.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from olearm.arm.model import GRAVITY_WORLD, ArmModel
from olearm.calibration.model import Measurements
from olearm.estimation.estimate import Estimate
from olearm.sensors.accel import STANDARD_GRAVITY, pitch_roll

__all__ = ["paper_method"]


class _Tilt:
    """Eq. 4 pitch/roll of a module as the model predicts it at rest."""

    def __init__(self, arm: ArmModel, frame: str) -> None:
        self.model = arm.model
        self.data = arm.model.createData()
        self.fid = arm.frame_id(frame)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, q)
        f = self.data.oMf[self.fid].rotation.T @ (-GRAVITY_WORLD)
        p, r = pitch_roll(f, STANDARD_GRAVITY)
        return np.array([float(p), float(r)])


def _solve2(
    tilt: _Tilt,
    q: np.ndarray,
    idx: tuple[int, int],
    target: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    iters: int = 8,
) -> np.ndarray:
    """Damped Gauss-Newton on two joints so the modelled pitch/roll match the target."""
    q = q.copy()
    i0, i1 = idx
    eps = 1e-6
    for _ in range(iters):
        r = tilt(q) - target
        if np.max(np.abs(r)) < 1e-6:
            break
        J = np.empty((2, 2))
        for c, j in enumerate((i0, i1)):
            dq = q.copy()
            dq[j] += eps
            J[:, c] = (tilt(dq) - tilt(q)) / eps
        step = np.linalg.solve(J.T @ J + 1e-4 * np.eye(2), J.T @ r)
        step = np.clip(step, -0.3, 0.3)
        q[i0] -= step[0]
        q[i1] -= step[1]
        q[[i0, i1]] = np.clip(q[[i0, i1]], lower[[i0, i1]], upper[[i0, i1]])
    return q


def paper_method(meas: Measurements, arm: ArmModel, *, progress: bool = False) -> Estimate:
    """Joint angles by the paper's method (see the module docstring).

    Args:
        meas: calibrated measurements.
        arm: the default arm model.
        progress: show a progress bar.

    Returns:
        The estimate; SDs and rates are NaN (the method gives none). Samples where a
        needed reply is missing hold the previous value.
    """
    nq = arm.nq
    j = arm.joint_index
    ole_idx = [j("shoulder_plane"), j("elbow_flexion"), j("wrist_flexion")]
    upper_pair = (j("shoulder_elevation"), j("shoulder_rotation"))
    hand_pair = (j("forearm_pronation"), j("wrist_deviation"))
    tilt_ua = _Tilt(arm, "upper_arm_sensor")
    tilt_hand = _Tilt(arm, "hand_sensor")
    n = meas.t.size
    Q = np.empty((n, nq))
    q = np.clip(np.zeros(nq), arm.lower, arm.upper)
    q[upper_pair[0]] = np.deg2rad(10.0)
    for i in tqdm(range(n), disable=not progress, desc="paper", unit="step", leave=False):
        ole = meas.ole_angle[i]
        ok = np.isfinite(ole)
        q[np.array(ole_idx)[ok]] = ole[ok]
        f_ua = meas.f_sensor[i, 0]
        if np.all(np.isfinite(f_ua)):
            target = np.array(pitch_roll(f_ua, STANDARD_GRAVITY), dtype=float)
            q = _solve2(tilt_ua, q, upper_pair, target, arm.lower, arm.upper)
        f_h = meas.f_sensor[i, 2]
        if np.all(np.isfinite(f_h)):
            target = np.array(pitch_roll(f_h, STANDARD_GRAVITY), dtype=float)
            q = _solve2(tilt_hand, q, hand_pair, target, arm.lower, arm.upper)
        Q[i] = q
    nan = np.full((n, nq), np.nan)
    return Estimate(
        meas.t.copy(), Q, nan, nan.copy(), arm.joint_names, "paper", counts={"steps": n}
    )
