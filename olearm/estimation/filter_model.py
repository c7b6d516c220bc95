"""The EKF's state-space model: process, stacked measurement, row layouts.

State (dim 3 nq + 12): ``[q, v, a, δ_upper_arm, δ_forearm, δ_hand, a_root]``. Joint angles, rates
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

Stacked measurement z = [OLE (3) | specific force (9) | neutral-pose prior (nq)]. The
module reads ``h_k = exp(-[δ_k]) f_k ≈ f_k - δ_k × f_k`` with ``f_k`` from
:class:`~olearm.estimation.measurement.SensorModel`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from olearm.arm.model import ArmModel
from olearm.arm.spec import OLE_JOINTS
from olearm.errors import OlearmError, UnknownNameError
from olearm.estimation.kalman import constant_acceleration, singer
from olearm.estimation.measurement import SensorModel

__all__ = ["PROCESS_MODELS", "EkfConfig", "FilterModel", "Layout"]


PROCESS_MODELS = ("singer", "white_jerk")
"""Process models of the joint motion (see :class:`EkfConfig`)."""


@dataclass(frozen=True)
class EkfConfig:
    """Tuning of the EKF (SI units).

    Attributes:
        process: "singer" (joint acceleration a Gauss-Markov process: bounded, as in
            human movement) or "white_jerk" (triple integrator driven by white jerk).
        accel_sd_joint: Singer model: stationary SD of joint acceleration [rad/s²].
        accel_tau_s: Singer model: correlation time of joint acceleration [s].
        jerk_psd: white-jerk model: PSD per joint [rad²/s⁵] (scalar or (nq,)).
        ole_sd_rad: OLE angle noise SD [rad] (scalar or one per OLE joint).
        accel_sd: specific-force white-noise SD per axis [m/s²].
        sta_sd_deg: SD of the modules' soft-tissue rotation per axis [deg] (0: not
            modelled).
        sta_tau_s: its correlation time [s].
        root_accel_sd: SD of the root's linear acceleration per world axis [m/s²] (0: not
            modelled).
        root_accel_tau_s: its correlation time [s].
        prior_sd_frac: neutral-pose prior SD as a fraction of each joint's half range.
        prior_window_s: the prior's information is spread over this time [s].
        prior_every: the prior rows join the update every this many steps (their
            weight scaled to match), so most updates are smaller.
        gate_prob: false-alarm probability of the innovation gate per block.
        max_rejects: after this many consecutive rejections a block is let through.
        init_sd_q: initial angle SD [rad] (after the static initial fit).
        init_sd_v: initial rate SD [rad/s].
        init_sd_a: initial acceleration SD [rad/s²].
        fixed_lag_s: lag of the "fixed_lag" method [s]: each estimate uses the data up to
            this much later.
        restart_after_s: after this long without a usable sample the next one restarts the
            filter by the static fit of its start [s] (inf: never); across a restart the
            smoothers pass no information.
    """

    process: str = "singer"
    accel_sd_joint: float | tuple[float, ...] = 5.0
    accel_tau_s: float = 0.1
    jerk_psd: float | tuple[float, ...] = 100.0
    ole_sd_rad: float | tuple[float, float, float] = float(np.deg2rad(0.8))
    accel_sd: float = 0.3
    sta_sd_deg: float = 2.0
    sta_tau_s: float = 0.1
    root_accel_sd: float = 0.3
    root_accel_tau_s: float = 0.2
    prior_sd_frac: float = 1.0
    prior_window_s: float = 1.0
    prior_every: int = 10
    gate_prob: float = 1e-4
    max_rejects: int = 10
    init_sd_q: float = float(np.deg2rad(10.0))
    init_sd_v: float = 0.5
    init_sd_a: float = 5.0
    fixed_lag_s: float = 0.1
    restart_after_s: float = 1.0

    def __post_init__(self) -> None:
        if self.process not in PROCESS_MODELS:
            raise UnknownNameError("process model", self.process, list(PROCESS_MODELS))
        for name in ("accel_sd_joint", "jerk_psd", "ole_sd_rad", "accel_sd", "accel_tau_s",
                     "sta_tau_s", "root_accel_tau_s", "prior_sd_frac", "prior_window_s",
                     "init_sd_q", "init_sd_v", "init_sd_a"):  # fmt: skip
            _check_values(name, getattr(self, name), zero_ok=False)
        for name in ("sta_sd_deg", "root_accel_sd", "fixed_lag_s"):
            _check_values(name, getattr(self, name), zero_ok=True)
        if self.restart_after_s != np.inf:
            _check_values("restart_after_s", self.restart_after_s, zero_ok=False)
        if np.size(self.ole_sd_rad) not in (1, 3):
            raise OlearmError(f"ole_sd_rad must be one value or 3, got {np.size(self.ole_sd_rad)}")
        for name in ("prior_every", "max_rejects"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise OlearmError(f"EkfConfig.{name} must be an integer >= 1, got {v!r}")
        if not 0.0 < self.gate_prob < 1.0:  # also refuses NaN
            raise OlearmError(
                f"EkfConfig.gate_prob must be a probability in (0, 1), got {self.gate_prob!r}"
            )


def _check_values(name: str, value: object, zero_ok: bool) -> None:
    try:
        a = np.asarray(value, float)
    except (TypeError, ValueError):
        raise OlearmError(f"EkfConfig.{name} must be a number, got {value!r}") from None
    ok = np.isfinite(a) & ((a >= 0) if zero_ok else (a > 0))
    if a.ndim > 1 or a.size == 0 or not ok.all():
        bound = ">= 0" if zero_ok else "> 0"
        raise OlearmError(f"EkfConfig.{name} must be finite and {bound}, got {value!r}")


class FilterModel:
    """Process and measurement model of the arm EKF at a fixed time step."""

    def __init__(self, arm: ArmModel, cfg: EkfConfig, dt: float) -> None:
        nq = arm.nq
        self.nq = nq
        self.nx = 3 * nq + 12
        self.i_sta = slice(3 * nq, 3 * nq + 9)
        self.i_root = slice(3 * nq + 9, 3 * nq + 12)
        self.sm = SensorModel(arm)
        self.ole_idx = np.array([arm.joint_index(j) for j in OLE_JOINTS])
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
        self.F[self.i_sta, self.i_sta] = phi * np.eye(9)
        tiny = 1e-12  # a disabled block keeps a tiny variance: the smoother inverts P⁻
        self.Q[self.i_sta, self.i_sta] = max(sta_var * (1 - phi**2), tiny) * np.eye(9)
        self.sta_var = sta_var
        root_var = cfg.root_accel_sd**2
        phi_r = np.exp(-dt / cfg.root_accel_tau_s) if cfg.root_accel_sd > 0 else 0.0
        self.F[self.i_root, self.i_root] = phi_r * np.eye(3)
        self.Q[self.i_root, self.i_root] = max(root_var * (1 - phi_r**2), tiny) * np.eye(3)
        m = 12 + nq
        self.H0 = np.zeros((m, self.nx))
        self.H0[np.arange(3), self.ole_idx] = 1.0
        self.H0[12 + np.arange(nq), np.arange(nq)] = 1.0
        half = (arm.upper - arm.lower) / 2
        self.prior_mean = np.clip(np.zeros(nq), arm.lower, arm.upper)
        self.prior_sd = cfg.prior_sd_frac * half
        self.prior_every = int(cfg.prior_every)
        prior_var = (cfg.prior_sd_frac * half) ** 2 * (cfg.prior_window_s / (dt * cfg.prior_every))
        self.R = np.concatenate(
            [
                np.broadcast_to(np.asarray(cfg.ole_sd_rad, float) ** 2, (3,)),
                np.full(9, cfg.accel_sd**2),
                prior_var,
            ]
        )
        self.block_thr = np.array(
            [chi2.ppf(1 - cfg.gate_prob, 1)] * 3 + [chi2.ppf(1 - cfg.gate_prob, 3)] * 3
        )
        self.P0_diag = np.concatenate(
            [
                np.full(nq, cfg.init_sd_q**2),
                np.full(nq, cfg.init_sd_v**2),
                np.full(nq, cfg.init_sd_a**2),
                np.full(9, max(sta_var, 1e-12)),
                np.full(3, max(root_var, 1e-12)),
            ]
        )

    def measure(self, x: np.ndarray, hx: np.ndarray, H: np.ndarray) -> None:
        """Fill hx (m,) and the accelerometer rows of H (m, nx) at state x (analytic)."""
        nq = self.nq
        q = x[:nq]
        hx[:3] = q[self.ole_idx]
        hx[12:] = q
        self.sm.measure_into(
            q, x[nq : 2 * nq], x[2 * nq : 3 * nq], x[self.i_sta], x[self.i_root],
            hx[3:12], H[3:12],
        )  # fmt: skip

    def h(self, x: np.ndarray) -> np.ndarray:
        """The stacked measurement at x (one kinematics pass, no Jacobian)."""
        nq = self.nq
        q, v, a = x[:nq], x[nq : 2 * nq], x[2 * nq : 3 * nq]
        f = self.sm.specific_force(q, v, a, x[self.i_root])
        d = x[self.i_sta].reshape(3, 3)
        acc = f - np.cross(d, f)
        return np.concatenate([q[self.ole_idx], acc.ravel(), q])

    def jacobian_fd(self, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
        """dh/dx by central differences (2 nx kinematics passes)."""
        H = np.empty((self.H0.shape[0], x.size))
        for i in range(x.size):
            dx = np.zeros_like(x)
            dx[i] = eps
            H[:, i] = (self.h(x + dx) - self.h(x - dx)) / (2 * eps)
        return H


class Layout:
    """Row selection for one pattern of available measurements (cached per pattern).

    Attributes:
        idx: rows of the stacked z in use.
        rows: the same as a slice when they are the leading rows (a view, no copy), else idx.
        n_meas: how many of them are sensor rows (they come first).
        with_prior: whether the prior rows are included.
        scalar_blocks, triple_blocks: block numbers present (0-2 OLE, 3-5 modules).
        scalar_rows, triple_rows: their rows within idx.
        block_ids: present block numbers, scalar blocks first.
        s_thr, t_thr: gate thresholds of the present blocks.
    """

    def __init__(self, mask: np.ndarray, nq: int, with_prior: bool, block_thr: np.ndarray) -> None:
        avail = np.concatenate([mask[:3], np.repeat(mask[3:], 3), np.full(nq, with_prior)])
        self.with_prior = with_prior
        self.idx = np.flatnonzero(avail)
        prefix = bool(np.array_equal(self.idx, np.arange(self.idx.size)))
        self.rows: np.ndarray | slice = slice(0, self.idx.size) if prefix else self.idx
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
        self.s_thr = block_thr[self.scalar_blocks]
        self.t_thr = block_thr[self.triple_blocks]
        present_thr = np.concatenate([self.s_thr, self.t_thr])
        self.thr_min = float(present_thr.min()) if present_thr.size else float("inf")
