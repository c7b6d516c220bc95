"""Simulated calibration sessions: a subject with a known true calibration holds the poses.

The simulator's side of :mod:`olearm.calibration.session`: it writes the recording and the
pose annotations a real session would have, with the true calibration on the side, so the
fit (:func:`olearm.calibration.fit.calibrate`) is tested against truth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from olearm.arm.spec import JOINT_NAMES, JOINTS
from olearm.calibration.plans import DEFAULT_SESSION, POSES, TABLE_MOVE_S
from olearm.calibration.session import CalibrationSession, PoseHold, _suggest
from olearm.errors import OlearmError, UnknownNameError
from olearm.recording.model import DeviceConstants, Recording
from olearm.simulation.trajectory import JointTrajectory, min_jerk

if TYPE_CHECKING:
    from olearm.calibration.report import CalibrationReport
    from olearm.calibration.subject import SubjectCalibration
    from olearm.simulation.synth import SensorErrorModel, Simulation, Truth

__all__ = ["fitted_calibration_for", "simulate_session"]


def simulate_session(
    calibration_true: SubjectCalibration,
    *,
    poses: Sequence[str] = DEFAULT_SESSION,
    hold_s: float = 2.0,
    move_s: float = 1.5,
    seed: int | Sequence[int] | np.random.Generator = 0,
    pose_sd_deg: float = 3.0,
    goniometer_sd_deg: float = 1.0,
    read_joints: Sequence[str] = (),
    rate_hz: float = 100.0,
    err: SensorErrorModel | None = None,
    device: DeviceConstants | None = None,
) -> tuple[Recording, list[PoseHold], Truth]:
    """Simulate a calibration session of a subject with a known true calibration.

    The subject moves between the poses with minimum-jerk transitions of ``move_s`` and holds
    each for ``hold_s``; the actual pose of each hold is the nominal one plus N(0, pose_sd_deg)
    per joint (clipped to the joint limits). Holds of an OLE or goniometer gesture carry a
    goniometer reading of their joint (``Pose.read_joint``): the actual angle plus
    N(0, goniometer_sd_deg); so does every hold for each joint of ``read_joints``.
    :data:`~olearm.calibration.session.TABLE_POSE` holds put the modules on a table (faces,
    then edges; see :func:`_table_orientations`), with ``TABLE_MOVE_S`` to turn them and to
    strap them on after the last.

    Args:
        calibration_true: the subject's true calibration (as in its trials).
        poses: pose names, in session order.
        hold_s: duration of each hold [s].
        move_s: duration of each transition [s].
        seed: seed of every random draw.
        pose_sd_deg: SD of the subject's pose error per joint and hold [deg].
        goniometer_sd_deg: SD of the goniometer reading error [deg].
        read_joints: joints the goniometer also reads in every hold (e.g.
            ``("forearm_pronation", "wrist_deviation")``), which pins the mountings about
            those joints' axes (docs/calibration.md).
        rate_hz: polling rate [Hz].
        err: sensor error magnitudes (the simulator's defaults if None).
        device: device constants (the defaults if None).

    Returns:
        The recording, its holds (annotated exactly at the hold intervals) and the truth.
    """
    from olearm.simulation.synth import simulate_trajectory

    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if not poses:
        raise OlearmError("a session needs at least one pose")
    if hold_s <= 0 or move_s <= 0:
        raise OlearmError("hold_s and move_s must be > 0 s")
    for j in read_joints:
        if j not in JOINT_NAMES:
            raise UnknownNameError("joint", j, list(JOINT_NAMES))
    lo = np.array([j.lower for j in JOINTS])
    hi = np.array([j.upper for j in JOINTS])
    times: list[float] = []
    via: list[np.ndarray] = []
    holds: list[PoseHold] = []
    t = 0.0
    prev_off = False
    for name in poses:
        if name not in POSES:
            raise OlearmError(f"unknown pose '{name}'{_suggest(name)}")
        pose = POSES[name]
        if holds:
            t += TABLE_MOVE_S if prev_off or not pose.on_body else move_s
        prev_off = not pose.on_body
        q = np.clip(pose.q + np.deg2rad(rng.normal(0.0, pose_sd_deg, len(JOINTS))), lo, hi)
        times += [t, t + hold_s]
        via += [q, q]
        if not pose.on_body:
            holds.append(PoseHold(t, t + hold_s, name))
            t += hold_s
            continue
        gonio = {}
        if pose.read_joint is not None:
            actual = math.degrees(q[JOINT_NAMES.index(pose.read_joint)])
            gonio[pose.read_joint] = actual + float(rng.normal(0.0, goniometer_sd_deg))
        for j in read_joints:
            if j not in gonio:
                actual = math.degrees(q[JOINT_NAMES.index(j)])
                gonio[j] = actual + float(rng.normal(0.0, goniometer_sd_deg))
        holds.append(PoseHold(t, t + hold_s, name, gonio))
        t += hold_s
    tt, q, qd, qdd = min_jerk(times, np.array(via), rate_hz)
    traj = JointTrajectory(tt, q, qd, qdd, JOINT_NAMES, "calibration_session")
    table = [h for h in holds if not POSES[h.pose].on_body]
    sim = simulate_trajectory(
        traj,
        calibration=calibration_true,
        err=err,
        seed=rng,
        device=device,
        trial="calibration_session",
        R_world_sensor_off_body=_table_orientations(tt, table, rng) if table else None,
    )
    return sim.recording, holds, sim.truth


def _table_orientations(
    t: np.ndarray, table: Sequence[PoseHold], rng: np.random.Generator
) -> np.ndarray:
    """Module orientations (n, 3, 3, 3) through consecutive table holds, NaN off the table.

    Hold i puts each module on face or edge i (cycling through the six faces, then six
    edges), turned about the vertical at random and tilted by N(0, 2°) (table, placement);
    between holds the modules turn along a minimum-jerk slerp.
    """
    faces = [(0, 0.0), (0, 180.0), (1, 90.0), (1, -90.0), (0, 90.0), (0, -90.0)]
    edges = [(0, 45.0), (0, 135.0), (1, 45.0), (1, -135.0), (0, -45.0), (2, 45.0)]
    keys = []
    for i in range(len(table)):
        axis, ang = (faces + edges)[i % 12]
        base = Rotation.from_rotvec(np.eye(3)[axis] * math.radians(ang))
        keys.append(
            [
                Rotation.from_euler("z", rng.uniform(0, 360), degrees=True)
                * Rotation.from_rotvec(np.r_[rng.normal(0, math.radians(2.0), 2), 0.0])
                * base
                for _ in range(3)
            ]
        )
    out = np.full((t.size, 3, 3, 3), np.nan)
    for i, h in enumerate(table):
        sel = (t >= h.t_start) & (t <= h.t_end)
        for k in range(3):
            out[sel, k] = keys[i][k].as_matrix()
        if i + 1 < len(table):
            nxt = table[i + 1]
            mv = (t > h.t_end) & (t < nxt.t_start)
            tau = (t[mv] - h.t_end) / (nxt.t_start - h.t_end)
            s = tau**3 * (10 - 15 * tau + 6 * tau**2)
            for k in range(3):
                rel = (keys[i][k].inv() * keys[i + 1][k]).as_rotvec()
                out[mv, k] = (keys[i][k] * Rotation.from_rotvec(s[:, None] * rel)).as_matrix()
    return out


def fitted_calibration_for(
    sim: Simulation, seed: int | Sequence[int] = 0, **session_kwargs: object
) -> tuple[SubjectCalibration, CalibrationReport]:
    """Simulate a calibration session for a simulation's subject and fit it.

    The session sees the subject's true calibration (``sim.truth.calibration``); the segment
    lengths are taken as measured (the true ones), as a session does not estimate them.

    Args:
        sim: a simulated trial.
        seed: seed of the session.
        **session_kwargs: passed to :func:`simulate_session`.

    Returns:
        The fitted calibration and its quality report.
    """
    from olearm.calibration.fit import calibrate

    true = sim.truth.calibration
    rec, holds, _ = simulate_session(true, seed=seed, **session_kwargs)  # type: ignore[arg-type]
    session = CalibrationSession(rec, tuple(holds), "simulated", "simulated")
    return calibrate(session, lengths=true.lengths)
