"""The EKF's state-space model: process (in motion and at rest), stacked measurement, row
layouts.

State (dim 3 nq + 15): ``[q, v, a, δ_upper_arm, δ_forearm, δ_hand, a_root, s_ole (3)]``.
Joint angles, rates
and accelerations follow a Singer model by default: the joint acceleration is a
first-order Gauss-Markov process, so it cannot stay large for long, as in human movement.
That matters: an accelerometer alone cannot tell tilt from acceleration, and a model that
lets acceleration wander (white jerk, also available) lets the filter explain a tilt
error by a sustained acceleration at poses where gravity says little. ``δ_k`` is the small
rotation [rad] of module k on the skin relative to its segment (soft-tissue artefact),
a first-order Gauss-Markov process with SD ``sta_sd`` and time constant ``sta_tau_s``:
modelling it, rather than inflating the accelerometer noise, keeps the filter both
consistent and quick when the skin wobbles. ``a_root`` [m/s², world frame] is the linear
acceleration of the arm's root (thorax and shoulder girdle: the model's shoulder centre is
fixed, a real one is not), a first-order Gauss-Markov process with SD ``root_accel_sd`` and
time constant ``root_accel_tau_s``; every module feels it, rotated into its own frame.
``s_j`` [rad] is OLE j's skin slip (the wire's attachment moving on the skin), a
first-order Gauss-Markov process of SD ``ole_slip_sd_m`` / R_j (R_j the joint radius of the
subject's calibration) and time constant ``ole_slip_tau_s``: coloured, so the smoothers do
not average it away as if it were white.

At rest (:mod:`olearm.estimation.rest`) the prediction uses ``F_rest`` and ``Q_rest``: the
rates and accelerations go to zero, the angles follow a random walk of
``rest_walk_rad_sqrt_s``, the other states as in motion.

Stacked measurement z = [the sensor channels' rows | neutral-pose prior (nq)], the channels
in :class:`~olearm.sensors.channels.ChannelLayout` order (by default OLE (3) | specific
force (9)); each kind's h(x) and H(x) are :mod:`olearm.sensors.measurement` (a module reads
``h_k = exp(-[δ_k]) f_k ≈ f_k - δ_k × f_k``).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.stats import chi2

from olearm.arm.model import ArmModel
from olearm.calibration.model import NOMINAL_OLE_RADIUS_M
from olearm.errors import OlearmError
from olearm.estimation.config import EkfConfig
from olearm.estimation.kalman import constant_acceleration, singer
from olearm.sensors.channels import DEFAULT_LAYOUT, ChannelLayout
from olearm.sensors.measurement import AccelMeasurement, OleMeasurement, measurement_models

__all__ = ["FilterModel", "Layout"]


class FilterModel:
    """Process and measurement model of the arm EKF at a fixed time step, built from a list
    of sensor channels.

    Args:
        arm: the arm model.
        cfg: tuning.
        dt: time step [s].
        layout: the sensor channels (:data:`olearm.sensors.channels.DEFAULT_LAYOUT`: the
            three OLEs and the three accelerometers).

    Attributes:
        layout: the channels; the stacked measurement is their rows, then the neutral-pose
            prior (nq rows).
        models: each channel kind's measurement model (:mod:`olearm.sensors.measurement`).
        n_sensor: sensor rows (before the prior).
        nx: state dimension: ``[q, v, a]`` and the states the channel kinds add.
        ole_idx: the joint of each OLE channel; ole_rows, accel_rows: their rows.
        sm: the accelerometers' specific-force model (None without accelerometers).
        i_sta, i_root: the modules' soft-tissue rotations and the root's acceleration in x.
    """

    def __init__(
        self,
        arm: ArmModel,
        cfg: EkfConfig,
        dt: float,
        layout: ChannelLayout = DEFAULT_LAYOUT,
        ole_radius_m: Mapping[str, float] | None = None,
    ) -> None:
        nq = arm.nq
        self.nq = nq
        self.dt = dt
        self.layout = layout
        self.models = measurement_models(
            arm,
            layout,
            {"ole": np.asarray(cfg.ole_sd_rad, float), "accel": cfg.accel_sd},
            ole_slip=cfg.ole_slip_sd_m > 0,
            ole_offset=bool(cfg.ole_offset_states),
        )
        self.n_sensor = layout.n_rows
        self.nx = 3 * nq + sum(m.n_aux for m in self.models)
        ole = next((m for m in self.models if isinstance(m, OleMeasurement)), None)
        acc = next((m for m in self.models if isinstance(m, AccelMeasurement)), None)
        if acc is None:
            raise OlearmError("the arm EKF needs accelerometer channels")
        self.ole_idx = ole.joint_idx if ole is not None else np.zeros(0, np.int64)
        self.i_slip = ole.i_slip if ole is not None else slice(0, 0)
        self.i_offset = ole.i_offset if ole is not None else slice(0, 0)
        self.ole_rows = layout.kind_rows("ole")
        self.accel_rows = layout.kind_rows("accel")
        self.sm = acc.sm
        self.i_sta, self.i_root = acc.i_sta, acc.i_root
        n_sta = self.i_sta.stop - self.i_sta.start
        for name in ("accel_sd_joint", "jerk_psd"):
            if np.size(getattr(cfg, name)) not in (1, nq):
                raise OlearmError(f"EkfConfig.{name} must be one value or {nq} (one per joint)")
        if cfg.process == "singer":
            sd = np.broadcast_to(np.asarray(cfg.accel_sd_joint, float), (nq,))
            F_ca, Q_ca = singer(nq, dt, cfg.accel_tau_s, sd)
        else:
            jerk = np.broadcast_to(np.asarray(cfg.jerk_psd, float), (nq,))
            F_ca, Q_ca = constant_acceleration(nq, dt, jerk)
        sta_var = np.deg2rad(cfg.sta_sd_deg) ** 2
        phi = np.exp(-dt / cfg.sta_tau_s) if cfg.sta_sd_deg > 0 else 0.0
        self.F = np.zeros((self.nx, self.nx))
        self.Q = np.zeros((self.nx, self.nx))
        self.F[: 3 * nq, : 3 * nq] = F_ca
        self.Q[: 3 * nq, : 3 * nq] = Q_ca
        self.F[self.i_sta, self.i_sta] = phi * np.eye(n_sta)
        tiny = 1e-12  # a disabled block keeps a tiny variance: the smoother inverts P⁻
        self.Q[self.i_sta, self.i_sta] = max(sta_var * (1 - phi**2), tiny) * np.eye(n_sta)
        self.sta_var = sta_var
        root_var = cfg.root_accel_sd**2
        phi_r = np.exp(-dt / cfg.root_accel_tau_s) if cfg.root_accel_sd > 0 else 0.0
        self.F[self.i_root, self.i_root] = phi_r * np.eye(3)
        self.Q[self.i_root, self.i_root] = max(root_var * (1 - phi_r**2), tiny) * np.eye(3)
        self.slip_sd = self._slip_sd(cfg, ole, ole_radius_m)
        n_slip = self.slip_sd.size
        if n_slip:
            phs = np.exp(-dt / cfg.ole_slip_tau_s)
            ii = np.arange(self.i_slip.start, self.i_slip.stop)
            self.F[ii, ii] = phs
            self.Q[ii, ii] = np.maximum(self.slip_sd**2 * (1 - phs**2), tiny)
        io = np.arange(self.i_offset.start, self.i_offset.stop)
        self.F[io, io] = 1.0  # a constant; certain (tiny variance) until the encoder jumps
        self.Q[io, io] = tiny
        self.F_rest, self.Q_rest = self._rest_process(cfg, dt)
        m = self.n_sensor + nq
        self.H0 = np.zeros((m, self.nx))
        for model in self.models:
            model.set_constant_jacobian(self.H0[model.rows])
        self.H0[self.n_sensor + np.arange(nq), np.arange(nq)] = 1.0
        half = (arm.upper - arm.lower) / 2
        mean = np.zeros(nq)
        sd = cfg.prior_sd_frac * half
        for j, v in (cfg.prior_mean_deg or {}).items():
            mean[arm.joint_index(j)] = np.deg2rad(v)
        for j, v in (cfg.prior_sd_deg or {}).items():
            sd[arm.joint_index(j)] = np.deg2rad(v)
        self.prior_mean = np.clip(mean, arm.lower, arm.upper)
        self.prior_sd = sd
        self.prior_every = int(cfg.prior_every)
        prior_var = sd**2 * (cfg.prior_window_s / (dt * cfg.prior_every))
        self.R = np.concatenate([*(model.noise_var for model in self.models), prior_var])
        self.block_thr = np.array([chi2.ppf(1 - cfg.gate_prob, c.size) for c in layout.channels])
        self.P0_diag = np.concatenate(
            [
                np.full(nq, cfg.init_sd_q**2),
                np.full(nq, cfg.init_sd_v**2),
                np.full(nq, cfg.init_sd_a**2),
                np.full(n_sta, max(sta_var, 1e-12)),
                np.full(3, max(root_var, 1e-12)),
                np.maximum(self.slip_sd**2, 1e-12),
                np.full(io.size, 1e-12),
            ]
        )

    @staticmethod
    def _slip_sd(
        cfg: EkfConfig, ole: OleMeasurement | None, radius_m: Mapping[str, float] | None
    ) -> np.ndarray:
        """The slip states' SD [rad], one per OLE channel (none without slip)."""
        if ole is None or not ole.slip:
            return np.zeros(0)
        radius = []
        for c in ole.channels:
            r = NOMINAL_OLE_RADIUS_M[c.target] if radius_m is None else radius_m[c.target]
            if not np.isfinite(r) or r <= 0:
                raise OlearmError(f"the OLE radius of {c.target} must be > 0 m, got {r}")
            radius.append(float(r))
        return cfg.ole_slip_sd_m / np.array(radius)

    def _rest_process(self, cfg: EkfConfig, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """F and Q at rest: q held (a random walk), v and a zero, the other states as moving."""
        nq = self.nq
        F, Q = self.F.copy(), self.Q.copy()
        F[nq : 3 * nq, :] = 0.0
        F[:nq, nq : 3 * nq] = 0.0
        Q[: 3 * nq, : 3 * nq] = 0.0
        ii = np.arange(nq)
        Q[ii, ii] = max(cfg.rest_walk_rad_sqrt_s**2 * dt, 1e-12)
        Q[nq + ii, nq + ii] = cfg.rest_rate_sd_rad_s**2
        Q[2 * nq + ii, 2 * nq + ii] = cfg.rest_accel_sd_rad_s2**2
        return F, Q

    def measure(self, x: np.ndarray, hx: np.ndarray, H: np.ndarray) -> None:
        """Fill hx (m,) and the state-dependent rows of H (m, nx) at state x (analytic)."""
        nq = self.nq
        for model in self.models:
            model.fill(x, nq, hx[model.rows], H[model.rows])
        hx[self.n_sensor :] = x[:nq]

    def h(self, x: np.ndarray) -> np.ndarray:
        """The stacked measurement at x (one kinematics pass, no Jacobian)."""
        nq = self.nq
        return np.concatenate([*(m.predict(x, nq) for m in self.models), x[:nq]])

    def jacobian_fd(self, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
        """dh/dx by central differences (2 nx kinematics passes)."""
        H = np.empty((self.H0.shape[0], x.size))
        for i in range(x.size):
            dx = np.zeros_like(x)
            dx[i] = eps
            H[:, i] = (self.h(x + dx) - self.h(x - dx)) / (2 * eps)
        return H


class Layout:
    """Row selection for one pattern of usable channels (cached per pattern).

    Attributes:
        idx: rows of the stacked z in use.
        rows: the same as a slice when they are the leading rows (a view, no copy), else idx.
        n_meas: how many of them are sensor rows (they come first).
        with_prior: whether the prior rows are included.
        scalar_blocks, triple_blocks: the usable channels of one and of three rows.
        scalar_rows, triple_rows: their rows within idx.
        block_ids: usable channels, scalar ones first (the gate numbers blocks this way).
        s_thr, t_thr: gate thresholds of the usable channels.
    """

    def __init__(
        self,
        mask: np.ndarray,
        channels: ChannelLayout,
        nq: int,
        with_prior: bool,
        block_thr: np.ndarray,
    ) -> None:
        mask = np.asarray(mask, bool)
        avail = np.concatenate([channels.expand(mask), np.full(nq, with_prior)])
        self.with_prior = with_prior
        self.idx = np.flatnonzero(avail)
        prefix = bool(np.array_equal(self.idx, np.arange(self.idx.size)))
        self.rows: np.ndarray | slice = slice(0, self.idx.size) if prefix else self.idx
        self.n_meas = int(np.count_nonzero(avail[: channels.n_rows]))
        remap = np.full(avail.size, -1)
        remap[self.idx] = np.arange(self.idx.size)
        sizes = channels.sizes
        if np.any((sizes != 1) & (sizes != 3)):
            raise OlearmError("the innovation gate handles channels of 1 or 3 rows")
        self.scalar_blocks = np.flatnonzero(mask & (sizes == 1))
        self.scalar_rows = remap[channels.offsets[self.scalar_blocks]]
        self.triple_blocks = np.flatnonzero(mask & (sizes == 3))
        self.triple_rows = np.array(
            [remap[channels.offsets[b] + np.arange(3)] for b in self.triple_blocks], dtype=np.int64
        ).reshape(-1, 3)
        self.block_ids = np.concatenate([self.scalar_blocks, self.triple_blocks])
        self.s_thr = block_thr[self.scalar_blocks]
        self.t_thr = block_thr[self.triple_blocks]
        present_thr = np.concatenate([self.s_thr, self.t_thr])
        self.thr_min = float(present_thr.min()) if present_thr.size else float("inf")
