"""The EKF tracker: OLE joint angles and three accelerometers fused on the arm model.

See :mod:`olearm.estimation.filter_model` for the state-space model. Per polling cycle
the filter predicts, then updates with whatever arrived: missing replies simply drop
their rows, saturated accelerometer samples are not used, and each OLE angle and each
module's specific force is gated by its Mahalanobis distance (a block rejected
``max_rejects`` times in a row is let through, so the filter can re-acquire). Joint
limits are enforced after each update.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from olearm.arm.model import ArmModel
from olearm.calibration.model import Measurements
from olearm.errors import OlearmError
from olearm.estimation.filter_model import EkfConfig, FilterModel, Layout
from olearm.estimation.kalman import GatedEKF
from olearm.estimation.kernels import clamp_to_limits
from olearm.estimation.naive import naive_update
from olearm.estimation.start import initial_fit

__all__ = [
    "OLE_PLAUSIBLE_MARGIN_DEG",
    "EkfTracker",
    "FilterRun",
    "StepResult",
    "measurement_masks",
    "run_ekf",
]


@dataclass
class FilterRun:
    """What one EKF pass produced, per step.

    Attributes:
        t: step times [s], (n,).
        x: posterior states (n, nx).
        sd: posterior SDs (n, nx).
        innovation: innovations (n, 12), [OLE (3) rad, accel (9) m/s²], NaN where absent.
        nis: NIS per step over the sensor rows used (n,), NaN where none was used.
        dof: sensor rows used per step (n,).
        rejected: rejected blocks per step (n, 6): 3 OLE then 3 modules.
        saturated_skipped: module samples not used because saturated (3,).
        implausible_ole: OLE samples not used because impossible for the joint (3,).
        restarted: steps at which the filter restarted after a long silence (n,) bool.
        x_prior, P_prior, P_post, F: kept for the smoother when requested.
        info: time step, first step.
    """

    t: np.ndarray
    x: np.ndarray
    sd: np.ndarray
    innovation: np.ndarray
    nis: np.ndarray
    dof: np.ndarray
    rejected: np.ndarray
    saturated_skipped: np.ndarray
    implausible_ole: np.ndarray = field(default_factory=lambda: np.zeros(3, np.int64))
    restarted: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    x_prior: np.ndarray | None = None
    P_prior: np.ndarray | None = None
    P_post: np.ndarray | None = None
    F: np.ndarray | None = None
    info: dict[str, float] = field(default_factory=dict)


OLE_PLAUSIBLE_MARGIN_DEG = 30.0
"""An OLE angle further than this beyond its joint's limits is a fault, not used [deg]."""

_BITS = 1 << np.arange(6)
_NO_REJECTS = np.zeros(6, bool)
_NO_REJECTS.flags.writeable = False


@dataclass
class StepResult:
    """One EKF step.

    Attributes:
        x: posterior state (nx,) (a view: copy it to keep it).
        innovation: innovation of the stacked rows used (len(layout.idx),).
        rows: which of the 12 sensor rows the innovation's first entries are.
        nis: NIS over the sensor rows used (NaN if none).
        dof: sensor rows used.
        rejected: rejected blocks (6,): 3 OLE then 3 modules.
    """

    x: np.ndarray
    innovation: np.ndarray
    rows: np.ndarray
    nis: float
    dof: int
    rejected: np.ndarray


class EkfTracker:
    """The EKF, one polling cycle at a time (what :func:`run_ekf` and live tracking use).

    Args:
        arm: the default human arm model.
        cfg: tuning.
        dt: polling period [s].
        naive: finite-difference Jacobians and filterpy's stock predict and update
            (reference).
    """

    def __init__(
        self, arm: ArmModel, cfg: EkfConfig | None, dt: float, *, naive: bool = False
    ) -> None:
        if not arm.is_arm:
            raise OlearmError("the EKF needs the human arm model with its three sensor frames")
        if not np.isfinite(dt) or dt <= 0:
            raise OlearmError(f"time step must be > 0 s, got {dt}")
        self.arm = arm
        self.cfg = cfg or EkfConfig()
        self.fm = FilterModel(arm, self.cfg, dt)
        self.kf = GatedEKF(dim_x=self.fm.nx, dim_z=self.fm.H0.shape[0])
        self.kf.F, self.kf.Q = self.fm.F, self.fm.Q
        self.naive = naive
        self.started = False
        self.steps = 0
        self._z = np.empty(self.fm.H0.shape[0])
        self._z[12:] = self.fm.prior_mean
        self._hx = np.empty_like(self._z)
        self._H = self.fm.H0.copy()
        self._layouts: dict[int, Layout] = {}
        self._streak = np.zeros(6, np.int64)
        self._streaking = False
        ra = self.cfg.restart_after_s
        self.restart_steps = int(np.ceil(ra / dt - 1e-9)) if np.isfinite(ra) else 2**62
        margin = np.deg2rad(OLE_PLAUSIBLE_MARGIN_DEG)
        self._ole_lo = arm.lower[self.fm.ole_idx] - margin
        self._ole_hi = arm.upper[self.fm.ole_idx] + margin

    def warm_up(self) -> None:
        """Load the compiled kernels now (the first call otherwise costs ~0.2 s: a live
        tracker must not spend that on its first cycle). Leaves the filter untouched."""
        from olearm.estimation.kernels import sparse_predict, symmetric_update

        nq = self.arm.nq
        x = np.concatenate([self.fm.prior_mean, np.zeros(self.fm.nx - nq)])
        hx, H = np.empty_like(self._hx), self.fm.H0.copy()
        self.fm.measure(x, hx, H)
        P0 = np.diag(self.fm.P0_diag)
        symmetric_update(P0, np.ascontiguousarray(H), self.fm.R, hx * 0)
        ptr = np.arange(x.size + 1, dtype=np.int64)
        sparse_predict(ptr, ptr[:-1], np.ones(x.size), x, P0, P0)
        clamp_to_limits(x.copy(), self.arm.lower, self.arm.upper)

    @property
    def x(self) -> np.ndarray:
        """Current state estimate (nx,)."""
        return self.kf.x[:, 0]

    @property
    def P(self) -> np.ndarray:
        """Current state covariance (nx, nx)."""
        return self.kf.P

    def plausible_ole(self, ole: np.ndarray) -> np.ndarray:
        """Which OLE angles [rad] (..., 3) a joint could have: within its limits widened by
        :data:`OLE_PLAUSIBLE_MARGIN_DEG` (False for NaN). A reading beyond is a fault (a
        stuck or wrapped encoder, a slipped wire), not motion, and is never used."""
        a = np.asarray(ole, float)
        return np.asarray((a >= self._ole_lo) & (a <= self._ole_hi))

    def start(self, ole: np.ndarray, f: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Initialise from a first sample by a static fit.

        Args:
            ole: OLE angles [rad] (3,), NaN where absent.
            f: specific forces [m/s²] (3, 3), NaN where absent.
            mask: usable blocks (6,) bool (3 OLE, 3 modules), e.g. False for a saturated
                module; all finite ones if None. Implausible OLE angles are never used.
        """
        nq = self.arm.nq
        ole = np.array(ole, float)
        f = np.array(f, float)
        if mask is not None:
            ole[~np.asarray(mask[:3], bool)] = np.nan
            f[~np.asarray(mask[3:], bool)] = np.nan
        ole[~self.plausible_ole(ole)] = np.nan
        q0, P_q = initial_fit(self.fm, ole, f, self.arm)
        self.kf.x = np.concatenate([q0, np.zeros(self.fm.nx - nq)])[:, None]
        P0 = np.diag(self.fm.P0_diag)
        P0[:nq, :nq] += P_q  # init_sd_q on top of what the first sample leaves open
        self.kf.P = P0
        self.started = True
        self.steps = 0
        self._streak[:] = 0
        self._streaking = False

    def predict(self) -> None:
        """Propagate the state one polling period."""
        if self.naive:
            self.kf.predict()
        else:
            self.kf.predict_sparse()

    def update(self, ole: np.ndarray, f9: np.ndarray, mask: np.ndarray) -> StepResult:
        """Update with one cycle's measurements.

        Args:
            ole: OLE angles [rad] (3,).
            f9: specific forces [m/s²] (9,), modules in SENSOR_FRAMES order.
            mask: usable blocks (6,) bool: 3 OLE then 3 modules.

        Returns:
            The step's result; the state is clamped into the joint limits.
        """
        if not self.started:
            raise OlearmError("EkfTracker.update before start()")
        fm, kf, cfg, nq = self.fm, self.kf, self.cfg, self.arm.nq
        with_prior = self.steps % fm.prior_every == 0
        self.steps += 1
        key = int(mask @ _BITS) + (64 if with_prior else 0)
        lay = self._layouts.get(key)
        if lay is None:
            lay = self._layouts[key] = Layout(mask, nq, with_prior, fm.block_thr)
        z = self._z
        z[:3] = ole
        z[3:12] = f9
        s_thr, t_thr = lay.s_thr, lay.t_thr
        streak = self._streak
        if self._streaking:
            open_gate = streak < cfg.max_rejects
            s_thr = np.where(open_gate[lay.scalar_blocks], s_thr, np.inf)
            t_thr = np.where(open_gate[lay.triple_blocks], t_thr, np.inf)
        idx = lay.idx
        if self.naive:
            res = naive_update(kf, fm, z[idx], lay, s_thr, t_thr)
        else:
            fm.measure(kf.x[:, 0], self._hx, self._H)
            rows = lay.rows
            res = kf.update_gated(
                z[rows],
                self._hx[rows],
                self._H[rows],
                fm.R[rows],
                lay.scalar_rows,
                s_thr,
                lay.triple_rows,
                t_thr,
                nis_rows=lay.n_meas if lay.with_prior else None,
                thr_min=None if self._streaking else lay.thr_min,
            )
        rej = _NO_REJECTS
        if res.rejected_blocks or self._streaking:
            rej = np.zeros(6, bool)
            if res.rejected_blocks:
                rej[lay.block_ids[list(res.rejected_blocks)]] = True
            seen = np.zeros(6, bool)
            seen[lay.block_ids] = True
            streak[rej] += 1
            streak[seen & ~rej] = 0
            self._streaking = bool(streak.any())
        xs = kf.x[:, 0]
        clamp_to_limits(xs, self.arm.lower, self.arm.upper)
        nis = res.nis if res.dof else float("nan")
        return StepResult(xs, res.innovation, idx[: lay.n_meas], nis, res.dof, rej)


def measurement_masks(meas: Measurements, tracker: EkfTracker | None = None) -> np.ndarray:
    """Usable blocks per step (n, 6): OLE present and finite (and plausible for the
    tracker's arm, if given); module present, finite and not saturated."""
    ole_ok = np.isfinite(meas.ole_angle) & meas.present
    if tracker is not None:
        ole_ok &= tracker.plausible_ole(meas.ole_angle)
    acc_ok = np.all(np.isfinite(meas.f_sensor), axis=2) & meas.present & ~meas.accel_saturated
    return np.concatenate([ole_ok, acc_ok], axis=1)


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
            predict and update (the reference implementation the fast path is timed against).
        progress: show a tqdm progress bar.
        on_step: called after each step with (index, posterior state).

    Returns:
        The per-step results.
    """
    t = np.asarray(meas.t, float)
    n = t.size
    if n < 2:
        raise OlearmError("need at least two samples to track")
    if not np.all(np.isfinite(t)):
        raise OlearmError("measurement times must be finite")
    dts = np.diff(t)
    dt = float(t[-1] - t[0]) / (n - 1)  # the mean spacing: exact to ~eps·|t|/n
    tol = 1e-6 * dt + 8 * np.finfo(float).eps * float(np.max(np.abs(t)))  # epoch clocks too
    if dt <= 0 or np.any(np.abs(dts - dt) > tol):
        raise OlearmError("measurements must be on a uniform time grid (use Recording.aligned)")
    tracker = EkfTracker(arm, cfg, dt, naive=naive)
    nx = tracker.fm.nx
    masks = measurement_masks(meas, tracker)
    usable = np.asarray(masks.any(axis=1), bool)
    first = int(np.argmax(usable)) if usable.any() else 0
    tracker.start(meas.ole_angle[first], meas.f_sensor[first], masks[first])
    X = np.empty((n, nx))
    SD = np.empty((n, nx))
    innov = np.full((n, 12), np.nan)
    nis = np.full(n, np.nan)
    dof = np.zeros(n, np.int64)
    rejected = np.zeros((n, 6), bool)
    if keep_covariances:
        Xp = np.empty((n, nx))
        Pp = np.empty((n, nx, nx))
        Pu = np.empty((n, nx, nx))
    sat_skipped = np.sum(meas.present & meas.accel_saturated, axis=0).astype(np.int64)
    # masks[:, :3] is present & finite & plausible, so what it drops of the first two is this
    implausible = np.sum(meas.present & np.isfinite(meas.ole_angle) & ~masks[:, :3], axis=0).astype(
        np.int64
    )
    ole_z = meas.ole_angle
    f_z = meas.f_sensor.reshape(n, 9)
    kf = tracker.kf
    restarted = np.zeros(n, bool)
    restart_steps = tracker.restart_steps
    silent = 0
    usable_at = [bool(u) for u in usable]
    for i in tqdm(range(n), disable=not progress, desc="ekf", unit="step", leave=False):
        ok = usable_at[i]
        if i > first and ok and silent >= restart_steps:
            tracker.start(ole_z[i], meas.f_sensor[i], masks[i])
            restarted[i] = True
        elif i > first:
            tracker.predict()
        silent = 0 if ok else silent + 1
        if keep_covariances:
            Xp[i] = kf.x[:, 0]
            Pp[i] = kf.P
        res = tracker.update(ole_z[i], f_z[i], masks[i])
        rejected[i] = res.rejected
        innov[i, res.rows] = res.innovation[: res.rows.size]
        dof[i] = res.dof
        nis[i] = res.nis
        X[i] = res.x
        SD[i] = kf.P.diagonal()
        if keep_covariances:
            Pu[i] = kf.P
        if on_step is not None:
            on_step(i, res.x)
    np.sqrt(SD, out=SD)
    run = FilterRun(t, X, SD, innov, nis, dof, rejected, sat_skipped, implausible, restarted)
    if keep_covariances:
        run.x_prior, run.P_prior, run.P_post, run.F = Xp, Pp, Pu, tracker.fm.F
    run.info = {"dt": dt, "first_step": float(first)}
    return run
