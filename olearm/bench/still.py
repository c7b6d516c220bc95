"""A still arm for minutes: whether any joint's estimate drifts further from the truth than
its SD allows, and how the SD of a joint gravity cannot see grows.

Two poses (:data:`STILL_POSES`): the protocol's rest (arm hanging: shoulder rotation and
pronation turn every module about the vertical) and the forearm horizontal with the palm
down (wrist deviation's axis vertical). Simulated with the default sensor errors and the
true calibration, tracked by each method; scored after the first second (the start's
transient): the largest |error|/σ per joint, the share of samples beyond 3σ, the RMSE, and
the SD of each joint at 1 s and at the end.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from tqdm import tqdm

from olearm.arm.model import ArmModel
from olearm.arm.spec import JOINT_NAMES
from olearm.estimation.config import EkfConfig
from olearm.estimation.tracking import track_measurements
from olearm.simulation.synth import simulate_trajectory
from olearm.simulation.trajectory import hold

__all__ = ["STILL_METHODS", "STILL_POSES", "run_still"]

STILL_POSES: dict[str, dict[str, float]] = {
    "hanging": {
        "shoulder_plane": 30.0,
        "shoulder_elevation": 8.0,
        "shoulder_rotation": 10.0,
        "elbow_flexion": 12.0,
        "forearm_pronation": 10.0,
        "wrist_flexion": 5.0,
        "wrist_deviation": 5.0,
    },
    "palm_down": {
        "shoulder_plane": 50.0,
        "shoulder_elevation": 20.0,
        "elbow_flexion": 90.0,
        "forearm_pronation": 70.0,
        "wrist_deviation": 5.0,
    },
}
"""The still poses [deg] (joints not named: 0)."""
STILL_METHODS = ("ekf", "fixed_lag", "smoother")
_SETTLE_S = 1.0


def run_still(
    seconds: float = 600.0,
    *,
    poses: Mapping[str, Mapping[str, float]] = STILL_POSES,
    methods: Sequence[str] = STILL_METHODS,
    seed: int = 2010,
    config: EkfConfig | None = None,
    progress: bool = False,
) -> dict[str, object]:
    """Track a still arm held ``seconds`` [s] in each pose (module docstring)."""
    out: dict[str, object] = {"seconds": seconds}
    for k, (name, pose) in enumerate(poses.items()):
        sim = simulate_trajectory(
            hold(pose, seconds), seed=np.random.default_rng([seed, k]), subject="still"
        )
        cal = sim.truth.calibration
        arm = ArmModel.default(cal.side, lengths=cal.lengths)
        meas = cal.apply(sim.recording, warn=False)
        res: dict[str, object] = {}
        for method in tqdm(methods, disable=not progress, desc=name, leave=False):
            est = track_measurements(meas, arm, method, config, calibration=cal)
            n = min(est.t.size, sim.truth.traj.t.size)
            late = est.t[:n] >= est.t[0] + _SETTLE_S
            err = est.q[:n][late] - sim.truth.traj.q[:n][late]
            sd = est.q_sd[:n][late]
            z = np.abs(err) / sd
            at_1s = int(np.argmax(late))

            def per(v: np.ndarray) -> dict[str, float]:
                return {j: float(x) for j, x in zip(JOINT_NAMES, v, strict=True)}

            res[method] = {
                "max_abs_z": per(z.max(axis=0)),
                "beyond_3sd_fraction": per((z > 3.0).mean(axis=0)),
                "rmse_deg": per(np.rad2deg(np.sqrt(np.mean(err**2, axis=0)))),
                "sd_deg_at_1s": per(np.rad2deg(est.q_sd[at_1s])),
                "sd_deg_at_end": per(np.rad2deg(est.q_sd[n - 1])),
                "rest_fraction": float(np.mean(est.rest)) if est.rest is not None else 0.0,
                "worst_max_abs_z": float(z.max()),
            }
        out[name] = res
    return out
