"""The EKF tracker: OLE joint angles and three accelerometers fused on the arm model.

Process model: each joint a triple integrator (angle, rate, acceleration) driven by white
jerk of power spectral density ``jerk_psd`` [rad²/s⁵]. Measurements per polling cycle,
whatever arrived: the OLE angles (h = q_j), the specific force of each module
(:class:`~olearm.estimation.measurement.SensorModel`, gravity *and* the segment's own
acceleration), and a weak Gaussian prior on each joint around the neutral pose (σ = half
its range, spread over ``prior_window_s``) that keeps joints gravity cannot see bounded.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2
from tqdm import tqdm

from olearm.arm_urdf import OLE_JOINTS, SENSOR_FRAMES
from olearm.calibration import Measurements
from olearm.errors import OlearmError
from olearm.estimation.kalman import GatedEKF, GateResult, constant_acceleration, gate
from olearm.estimation.measurement import SensorModel
from olearm.model import ArmModel

__all__ = ["EkfConfig", "FilterRun", "run_ekf"]


@dataclass(frozen=True)
class EkfConfig:
    """Tuning of the EKF (SI units).

    Attributes:
        jerk_psd: white-jerk PSD per joint [rad²/s⁵] (scalar or (nq,)).
        ole_sd_rad: OLE angle noise SD [rad].
        accel_sd: specific-force noise SD per axis [m/s²] (sensor noise plus soft tissue).
        prior_sd_frac: neutral-pose prior SD as a fraction of each joint's half range.
        prior_window_s: the prior's information is spread over this time [s].
        gate_prob: false-alarm probability of the innovation gate per block.
        max_rejects: after this many consecutive rejections a block is let through.
        init_sd_q: initial angle SD [rad] (after the static initial fit).
        init_sd_v: initial rate SD [rad/s].
        init_sd_a: initial acceleration SD [rad/s²].
    """

    jerk_psd: float | tuple[float, ...] = 2.0e3
    ole_sd_rad: float = float(np.deg2rad(0.8))
    accel_sd: float = 0.25
    prior_sd_frac: float = 1.0
    prior_window_s: float = 1.0
    gate_prob: float = 1e-4
    max_rejects: int = 10
    init_sd_q: float = float(np.deg2rad(10.0))
    init_sd_v: float = 0.5
    init_sd_a: float = 5.0


@dataclass
class FilterRun:
    """What one EKF pass produced, per step.

    Attributes:
        t: step times [s], (n,).
        x: posterior states (n, 3nq).
        sd: posterior SDs (n, 3nq).
        innovation: innovations (n, 12), [OLE (3) rad, accel (9) m/s²], NaN where absent.
        nis: NIS per step (n,), NaN where nothing was used.
        dof: measurement rows used per step (without the prior rows) (n,).
        rejected: rejected blocks per step (n, 6): 3 OLE then 3 modules.
        saturated_skipped: module samples not used because saturated (3,).
        x_prior, P_prior, P_post, F: kept for the smoother when requested.
    """

    t: np.ndarray
    x: np.ndarray
    sd: np.ndarray
    innovation: np.ndarray
    nis: np.ndarray
    dof: np.ndarray
    rejected: np.ndarray
    saturated_skipped: np.ndarray
    x_prior: np.ndarray | None = None
    P_prior: np.ndarray | None = None
    P_post: np.ndarray | None = None
    F: np.ndarray | None = None
    info: dict[str, float] = field(default_factory=dict)


class _Rows:
    """Constant parts of the stacked measurement: z = [ole 3 | accel 9 | prior nq]."""

    def __init__(self, arm: ArmModel, cfg: EkfConfig, dt: float) -> None:
        nq = arm.nq
        self.nq = nq
        self.ole_idx = np.array([arm.joint_index(j) for j in OLE_JOINTS])
        m = 12 + nq
        self.H = np.zeros((m, 3 * nq))
        self.H[np.arange(3), self.ole_idx] = 1.0
        self.H[12 + np.arange(nq), np.arange(nq)] = 1.0
        half = (arm.upper - arm.lower) / 2
        self.prior_mean = np.clip(np.zeros(nq), arm.lower, arm.upper)
        prior_var = (cfg.prior_sd_frac * half) ** 2 * (cfg.prior_window_s / dt)
        self.R = np.concatenate(
            [np.full(3, cfg.ole_sd_rad**2), np.full(9, cfg.accel_sd**2), prior_var]
        )
        self.block_rows = [np.array([i]) for i in range(3)] + [
            np.arange(3 + 3 * k, 6 + 3 * k) for k in range(3)
        ]
        self.block_thr = np.array(
            [chi2.ppf(1 - cfg.gate_prob, 1)] * 3 + [chi2.ppf(1 - cfg.gate_prob, 3)] * 3
        )


class _Layout:
    """Row selection for one pattern of available measurements (cached per pattern)."""

    def __init__(self, mask: np.ndarray, nq: int) -> None:
        avail = np.concatenate([mask[:3], np.repeat(mask[3:], 3), np.ones(nq, bool)])
        self.idx = np.flatnonzero(avail)
        self.n_meas = int(np.count_nonzero(avail[:12]))
        remap = np.full(avail.size, -1)
        remap[self.idx] = np.arange(self.idx.size)
        self.scalar_blocks = np.flatnonzero(mask[:3])
        self.scalar_rows = remap[self.scalar_blocks]
        self.triple_blocks = 3 + np.flatnonzero(mask[3:])
        self.triple_rows = np.array(
            [remap[3 + 3 * (b - 3) + np.arange(3)] for b in self.triple_blocks], dtype=np.int64
        ).reshape(-1, 3)
        self.block_ids = np.concatenate([self.scalar_blocks, self.triple_blocks])


def _initial_q(sm: SensorModel, rows: _Rows, z_ole: np.ndarray, f: np.ndarray, arm: ArmModel) -> np.ndarray:
    """Static Gauss-Newton fit of q to the first sample (v = a = 0)."""
    nq = arm.nq
    q = rows.prior_mean.copy()
    ole_ok = np.isfinite(z_ole)
    q[rows.ole_idx[ole_ok]] = z_ole[ole_ok]
    q[1] = np.deg2rad(20.0)
    q = arm.clip(q)
    zeros = np.zeros(nq)
    acc_ok = np.repeat(np.all(np.isfinite(f), axis=1), 3)
    fz = f.ravel()
    for _ in range(30):
        h, H = sm.specific_force_jacobian(q, zeros, zeros)
        Hq = H[acc_ok, :nq]
        r = (fz - h)[acc_ok]
        A = np.vstack([Hq / 0.3, np.eye(nq)[rows.ole_idx[ole_ok]] / 0.01, np.eye(nq) / 3.0])
        b = np.concatenate(
            [r / 0.3, (z_ole[ole_ok] - q[rows.ole_idx[ole_ok]]) / 0.01, (rows.prior_mean - q) / 3.0]
        )
        dq = np.linalg.lstsq(A, b, rcond=None)[0]
        q = arm.clip(q + np.clip(dq, -0.5, 0.5))
        if np.max(np.abs(dq)) < 1e-7:
            break
    return q


def run_ekf(
    meas: Measurements,
    arm: ArmModel,
    cfg: EkfConfig | None = None,
    *,
    keep_covariances: bool = False,
    naive: bool = False,
    progress: bool = False,
    on_step: Callable[[int, np.ndarray], None] | None = None,
) -> FilterRun:
    """Run the EKF forward over calibrated measurements.

    Args:
        meas: calibrated measurements on a uniform grid.
        arm: the arm model (default human arm).
        cfg: tuning.
        keep_covariances: keep priors and covariances (needed by the RTS smoother).
        naive: finite-difference Jacobians, a separate h(x) pass and filterpy's stock
            update (the reference implementation the fast path is timed against).
        progress: show a tqdm progress bar.
        on_step: called after each step with (index, posterior state).

    Returns:
        The per-step results.
    """
    cfg = cfg or EkfConfig()
    if not arm.is_arm:
        raise OlearmError("the EKF needs the human arm model with its three sensor frames")
    t = np.asarray(meas.t, float)
    n, nq = t.size, arm.nq
    if n < 2:
        raise OlearmError("need at least two samples to track")
    dts = np.diff(t)
    dt = float(np.median(dts))
    if np.any(np.abs(dts - dt) > 1e-6 * max(dt, 1e-9) + 1e-9):
        raise OlearmError("measurements must be on a uniform time grid (use Recording.aligned)")
    jerk = np.broadcast_to(np.asarray(cfg.jerk_psd, float), (nq,))
    F, Q = constant_acceleration(nq, dt, jerk)
    rows = _Rows(arm, cfg, dt)
    sm = SensorModel(arm, SENSOR_FRAMES)

    kf = GatedEKF(dim_x=3 * nq, dim_z=12 + nq)
    kf.F, kf.Q = F, Q
    first = int(np.argmax(meas.present.any(axis=1)))
    q0 = _initial_q(sm, rows, meas.ole_angle[first], meas.f_sensor[first], arm)
    kf.x = np.concatenate([q0, np.zeros(2 * nq)])[:, None]
    kf.P = np.diag(
        np.concatenate(
            [np.full(nq, cfg.init_sd_q**2), np.full(nq, cfg.init_sd_v**2), np.full(nq, cfg.init_sd_a**2)]
        )
    )
    X = np.empty((n, 3 * nq))
    SD = np.empty((n, 3 * nq))
    innov = np.full((n, 12), np.nan)
    nis = np.full(n, np.nan)
    dof = np.zeros(n, np.int64)
    rejected = np.zeros((n, 6), bool)
    streak = np.zeros(6, np.int64)
    sat_skipped = np.zeros(3, np.int64)
    if keep_covariances:
        Xp = np.empty((n, 3 * nq))
        Pp = np.empty((n, 3 * nq, 3 * nq))
        Pu = np.empty((n, 3 * nq, 3 * nq))
    z = np.empty(12 + nq)
    z[12:] = rows.prior_mean
    hx = np.empty(12 + nq)
    H = rows.H.copy()
    lower, upper = arm.lower, arm.upper
    ole_ok_all = np.isfinite(meas.ole_angle) & meas.present
    acc_ok_all = np.all(np.isfinite(meas.f_sensor), axis=2) & meas.present & ~meas.accel_saturated
    sat_skipped[:] = np.sum(meas.present & meas.accel_saturated, axis=0)
    layouts: dict[bytes, _Layout] = {}
    ole_z = meas.ole_angle
    f_z = meas.f_sensor.reshape(n, 9)

    for i in tqdm(range(n), disable=not progress, desc="ekf", unit="step", leave=False):
        if i > first:
            kf.predict()
        if keep_covariances:
            Xp[i] = kf.x[:, 0]
            Pp[i] = kf.P
        x = kf.x[:, 0]
        q, v, a = x[:nq], x[nq : 2 * nq], x[2 * nq :]
        mask = np.concatenate([ole_ok_all[i], acc_ok_all[i]])
        key = mask.tobytes()
        lay = layouts.get(key)
        if lay is None:
            lay = layouts[key] = _Layout(mask, nq)
        if naive:
            f, Hf = sm.specific_force_jacobian_fd(q, v, a)
        else:
            f, Hf = sm.specific_force_jacobian(q, v, a)
        z[:3] = ole_z[i]
        z[3:12] = f_z[i]
        hx[:3] = q[rows.ole_idx]
        hx[3:12] = f
        hx[12:] = q
        H[3:12] = Hf
        open_gate = streak < cfg.max_rejects
        s_thr = np.where(open_gate[lay.scalar_blocks], rows.block_thr[lay.scalar_blocks], np.inf)
        t_thr = np.where(open_gate[lay.triple_blocks], rows.block_thr[lay.triple_blocks], np.inf)
        idx = lay.idx
        if naive:
            res = _naive_update(kf, z[idx], idx, rows, sm, lay, s_thr, t_thr)
        else:
            res = kf.update_gated(
                z[idx], hx[idx], H[idx], rows.R[idx], lay.scalar_rows, s_thr, lay.triple_rows, t_thr
            )
        present_blocks = lay.block_ids
        rej = np.zeros(6, bool)
        if res.rejected_blocks:
            rej[present_blocks[list(res.rejected_blocks)]] = True
        streak[rej] += 1
        ok_blocks = np.zeros(6, bool)
        ok_blocks[present_blocks] = True
        streak[ok_blocks & ~rej] = 0
        rejected[i] = rej
        innov[i, idx[: lay.n_meas]] = res.innovation[: lay.n_meas]
        dof[i] = int(np.count_nonzero(res.used < lay.n_meas))
        if res.dof:
            nis[i] = res.nis
        xs = kf.x[:, 0]
        qs = xs[:nq]
        lo_hit, hi_hit = qs < lower, qs > upper
        if lo_hit.any() or hi_hit.any():
            qs[lo_hit], qs[hi_hit] = lower[lo_hit], upper[hi_hit]
            vs = xs[nq : 2 * nq]
            vs[lo_hit & (vs < 0)] = 0.0
            vs[hi_hit & (vs > 0)] = 0.0
        X[i] = xs
        SD[i] = np.sqrt(np.diagonal(kf.P))
        if keep_covariances:
            Pu[i] = kf.P
        if on_step is not None:
            on_step(i, xs)
    run = FilterRun(t, X, SD, innov, nis, dof, rejected, sat_skipped)
    if keep_covariances:
        run.x_prior, run.P_prior, run.P_post, run.F = Xp, Pp, Pu, F
    run.info = {"dt": dt, "first_step": float(first)}
    return run


def _naive_update(
    kf: GatedEKF,
    z: np.ndarray,
    idx: np.ndarray,
    rows: _Rows,
    sm: SensorModel,
    lay: _Layout,
    s_thr: np.ndarray,
    t_thr: np.ndarray,
) -> GateResult:
    """Reference update: FD Jacobian, h(x) evaluated again, filterpy's stock update."""
    nq = rows.nq

    def h_full(xc: np.ndarray) -> np.ndarray:
        x = xc[:, 0]
        f = sm.specific_force(x[:nq], x[nq : 2 * nq], x[2 * nq :]).ravel()
        return np.concatenate([x[rows.ole_idx], f, x[:nq]])[idx]

    def H_full(xc: np.ndarray) -> np.ndarray:
        x = xc[:, 0]
        _, Hf = sm.specific_force_jacobian_fd(x[:nq], x[nq : 2 * nq], x[2 * nq :])
        H = rows.H.copy()
        H[3:12] = Hf
        return H[idx]

    H = H_full(kf.x)
    y = z - h_full(kf.x)
    R = np.diag(rows.R[idx])
    S = H @ kf.P @ H.T + R
    keep, rejected = gate(y, S, lay.scalar_rows, s_thr, lay.triple_rows, t_thr)
    used = np.flatnonzero(keep)
    nis = 0.0
    if used.size:
        kf.update(
            z[used][:, None],
            lambda xc: H_full(xc)[used],
            lambda xc: h_full(xc)[used][:, None],
            R=R[np.ix_(used, used)],
        )
        yu = y[used]
        nis = float(yu @ np.linalg.solve(S[np.ix_(used, used)], yu))
    return GateResult(used, tuple(rejected), nis, int(used.size), y)
