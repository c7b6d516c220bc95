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
from olearm.sensors.channels import DEFAULT_LAYOUT, ChannelLayout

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
        innovation: innovations (n, n_rows) in the channels' row order and units (by default
            [OLE (3) rad, accel (9) m/s²]), NaN where absent.
        nis: NIS per step over the sensor rows used (n,), NaN where none was used.
        dof: sensor rows used per step (n,).
        rejected: channels rejected by the gate per step (n, n_channels).
        saturated_skipped: module samples not used because saturated (3,).
        implausible_ole: OLE samples not used because impossible for the joint (3,).
        restarted: steps at which the filter restarted after a long silence (n,) bool.
        layout: the sensor channels of ``innovation`` and ``rejected``.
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
    layout: ChannelLayout = field(default=DEFAULT_LAYOUT, repr=False)
    x_prior: np.ndarray | None = None
    P_prior: np.ndarray | None = None
    P_post: np.ndarray | None = None
    F: np.ndarray | None = None
    info: dict[str, float] = field(default_factory=dict)


OLE_PLAUSIBLE_MARGIN_DEG = 30.0
"""An OLE angle further than this beyond its joint's limits is a fault, not used [deg]."""


@dataclass
class StepResult:
    """One EKF step.

    Attributes:
        x: posterior state (nx,) (a view: copy it to keep it).
        innovation: innovation of the stacked rows used (len(layout.idx),).
        rows: which sensor rows the innovation's first entries are.
        nis: NIS over the sensor rows used (NaN if none).
        dof: sensor rows used.
        rejected: channels rejected by the gate (n_channels,).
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
        self,
        arm: ArmModel,
        cfg: EkfConfig | None,
        dt: float,
        *,
        naive: bool = False,
        layout: ChannelLayout = DEFAULT_LAYOUT,
    ) -> None:
        if not arm.is_arm:
            raise OlearmError("the EKF needs the human arm model with its three sensor frames")
        if not np.isfinite(dt) or dt <= 0:
            raise OlearmError(f"time step must be > 0 s, got {dt}")
        self.arm = arm
        self.cfg = cfg or EkfConfig()
        self.fm = FilterModel(arm, self.cfg, dt, layout)
        self.layout = self.fm.layout
        self.kf = GatedEKF(dim_x=self.fm.nx, dim_z=self.fm.H0.shape[0])
        self.kf.F, self.kf.Q = self.fm.F, self.fm.Q
        self.naive = naive
        self.started = False
        self.steps = 0
        n = self.fm.n_sensor
        self._z = np.empty(self.fm.H0.shape[0])
        self._z[n:] = self.fm.prior_mean
        self._hx = np.empty_like(self._z)
        self._H = self.fm.H0.copy()
        self._layouts: dict[int, Layout] = {}
        self._bits = 1 << np.arange(len(self.layout), dtype=np.int64)
        self._prior_bit = 1 << len(self.layout)
        self._no_rejects = np.zeros(len(self.layout), bool)
        self._no_rejects.flags.writeable = False
        self._streak = np.zeros(len(self.layout), np.int64)
        self._streaking = False
        self._ole_channels = self.layout.kind_indices("ole")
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

    def plausible(self, z: np.ndarray) -> np.ndarray:
        """Which channels (..., n_channels) of stacked readings z (..., n_rows) could be
        real: OLE angles within their joints' limits widened by
        :data:`OLE_PLAUSIBLE_MARGIN_DEG` (see :meth:`plausible_ole`); others True."""
        z = np.asarray(z, float)
        out = np.ones((*z.shape[:-1], len(self.layout)), bool)
        out[..., self._ole_channels] = self.plausible_ole(z[..., self.fm.ole_rows])
        return out

    def plausible_ole(self, ole: np.ndarray) -> np.ndarray:
        """Which OLE angles [rad] (..., 3) a joint could have: within its limits widened by
        :data:`OLE_PLAUSIBLE_MARGIN_DEG` (False for NaN). A reading beyond is a fault (a
        stuck or wrapped encoder, a slipped wire), not motion, and is never used."""
        a = np.asarray(ole, float)
        return np.asarray((a >= self._ole_lo) & (a <= self._ole_hi))

    def start(self, z: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Initialise from a first sample by a static fit.

        Args:
            z: the stacked sensor readings (n_rows,), NaN where absent.
            mask: usable channels (n_channels,), e.g. False for a saturated module; all
                finite ones if None. Implausible OLE angles are never used.
        """
        nq = self.arm.nq
        z = np.array(z, float)
        usable = np.isfinite(z)
        if mask is not None:
            usable &= self.layout.expand(mask)
        usable &= self.layout.expand(self.plausible(z))
        z[~usable] = np.nan
        q0, P_q = initial_fit(self.fm, z, self.arm)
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

    def update(self, z_sensor: np.ndarray, mask: np.ndarray) -> StepResult:
        """Update with one cycle's measurements.

        Args:
            z_sensor: the stacked sensor readings (n_rows,), in the layout's units.
            mask: usable channels (n_channels,) bool.

        Returns:
            The step's result; the state is clamped into the joint limits.
        """
        if not self.started:
            raise OlearmError("EkfTracker.update before start()")
        fm, kf, cfg, nq = self.fm, self.kf, self.cfg, self.arm.nq
        with_prior = self.steps % fm.prior_every == 0
        self.steps += 1
        key = int(mask @ self._bits) + (self._prior_bit if with_prior else 0)
        lay = self._layouts.get(key)
        if lay is None:
            lay = self._layouts[key] = Layout(mask, self.layout, nq, with_prior, fm.block_thr)
        z = self._z
        z[: fm.n_sensor] = z_sensor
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
        rej = self._no_rejects
        if res.rejected_blocks or self._streaking:
            rej = np.zeros(len(self.layout), bool)
            if res.rejected_blocks:
                rej[lay.block_ids[list(res.rejected_blocks)]] = True
            seen = np.zeros(len(self.layout), bool)
            seen[lay.block_ids] = True
            streak[rej] += 1
            streak[seen & ~rej] = 0
            self._streaking = bool(streak.any())
        xs = kf.x[:, 0]
        clamp_to_limits(xs, self.arm.lower, self.arm.upper)
        nis = res.nis if res.dof else float("nan")
        return StepResult(xs, res.innovation, idx[: lay.n_meas], nis, res.dof, rej)


def measurement_masks(meas: Measurements, tracker: EkfTracker | None = None) -> np.ndarray:
    """Usable channels per step (n, n_channels): replied, finite, not saturated (see
    :meth:`~olearm.calibration.model.Measurements.stacked`) and, for the tracker's arm if
    given, plausible."""
    layout = tracker.layout if tracker is not None else DEFAULT_LAYOUT
    z, usable = meas.stacked(layout)
    if tracker is not None:
        usable &= tracker.plausible(z)
    return usable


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
    layout, nx = tracker.layout, tracker.fm.nx
    Z, readable = meas.stacked(layout)
    plausible = tracker.plausible(Z)
    masks = readable & plausible
    usable = np.asarray(masks.any(axis=1), bool)
    first = int(np.argmax(usable)) if usable.any() else 0
    tracker.start(Z[first], masks[first])
    X = np.empty((n, nx))
    SD = np.empty((n, nx))
    innov = np.full((n, layout.n_rows), np.nan)
    nis = np.full(n, np.nan)
    dof = np.zeros(n, np.int64)
    rejected = np.zeros((n, len(layout)), bool)
    if keep_covariances:
        Xp = np.empty((n, nx))
        Pp = np.empty((n, nx, nx))
        Pu = np.empty((n, nx, nx))
    sat_skipped = np.sum(meas.present & meas.accel_saturated, axis=0).astype(np.int64)
    implausible = np.sum(readable & ~plausible, axis=0)[layout.kind_indices("ole")].astype(np.int64)
    kf = tracker.kf
    restarted = np.zeros(n, bool)
    restart_steps = tracker.restart_steps
    silent = 0
    usable_at = [bool(u) for u in usable]
    for i in tqdm(range(n), disable=not progress, desc="ekf", unit="step", leave=False):
        ok = usable_at[i]
        if i > first and ok and silent >= restart_steps:
            tracker.start(Z[i], masks[i])
            restarted[i] = True
        elif i > first:
            tracker.predict()
        silent = 0 if ok else silent + 1
        if keep_covariances:
            Xp[i] = kf.x[:, 0]
            Pp[i] = kf.P
        res = tracker.update(Z[i], masks[i])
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
    run = FilterRun(
        t, X, SD, innov, nis, dof, rejected, sat_skipped, implausible, restarted, layout
    )
    if keep_covariances:
        run.x_prior, run.P_prior, run.P_post, run.F = Xp, Pp, Pu, tracker.fm.F
    run.info = {"dt": dt, "first_step": float(first)}
    return run
