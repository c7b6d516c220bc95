"""The EKF's tuning (:class:`EkfConfig`), SI units, validated on construction.

Where each default comes from is ``docs/estimation.md``: the motion and sensor models from
the simulator's and the device's physics, the rest and fault thresholds from the protocol
simulation and still arms (what a 10-minute still arm, the reaching task and the real clips'
rest phases need), never from the subject being scored.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from olearm.arm.spec import OLE_JOINTS
from olearm.errors import OlearmError, UnknownNameError

__all__ = ["PROCESS_MODELS", "EkfConfig"]

PROCESS_MODELS = ("singer", "white_jerk")
"""Process models of the joint motion (see :class:`EkfConfig`)."""

_G = 9.80665


@dataclass(frozen=True)
class EkfConfig:
    """Tuning of the EKF (SI units).

    Motion and sensors:
        process: "singer" (joint acceleration a Gauss-Markov process: bounded, as in
            human movement) or "white_jerk" (triple integrator driven by white jerk).
        accel_sd_joint: Singer model: stationary SD of joint acceleration [rad/s²].
        accel_tau_s: Singer model: correlation time of joint acceleration [s].
        jerk_psd: white-jerk model: PSD per joint [rad²/s⁵] (scalar or (nq,)).
        ole_sd_rad: OLE angle white-noise SD [rad] (scalar or one per OLE joint).
        ole_slip_sd_m: SD of the OLE wire's skin slip, a displacement [m] (its angle is
            this over the joint radius of the subject's calibration); 0: not modelled.
        ole_slip_tau_s: its correlation time [s].
        ole_offset_states: give each OLE a constant offset state, certain until its encoder
            jumps (then as uncertain as the jump: a slipped strip, or a joint that really
            moved that fast; the accelerometers tell which where they see the joint).
        accel_sd: specific-force white-noise SD per axis [m/s²].
        sta_sd_deg: SD of the modules' soft-tissue rotation per axis [deg] (0: not
            modelled).
        sta_tau_s: its correlation time [s].
        root_accel_sd: SD of the root's linear acceleration per world axis [m/s²] (0: not
            modelled).
        root_accel_tau_s: its correlation time [s].
        prior_sd_frac: neutral-pose prior SD as a fraction of each joint's half range.
        prior_mean_deg: joint -> the prior's mean [deg] (others 0, the neutral pose).
        prior_sd_deg: joint -> the prior's SD [deg] (others ``prior_sd_frac`` of their
            half range).
        prior_window_s: the prior's information is spread over this time [s].
        prior_every: the prior rows join the update every this many steps (their
            weight scaled to match), so most updates are smaller.
        init_sd_q: initial angle SD [rad] (after the static initial fit).
        init_sd_v: initial rate SD [rad/s].
        init_sd_a: initial acceleration SD [rad/s²].

    Rest (:mod:`olearm.estimation.rest`):
        rest_detect: detect rest and use it.
        rest_window_s: the detector's trailing window [s].
        rest_ole_rate_rad_s: OLE slope threshold [rad/s].
        rest_accel_m_s2: module spread threshold [m/s²] (above the soft-tissue wobble).
        rest_hysteresis: rest lasts while the statistic is below this.
        rest_exit_ole_rad, rest_exit_accel_m_s2: a new sample this far from its window's
            mean ends rest at once [rad], [m/s²].
        rest_walk_rad_sqrt_s: at rest the angles are a random walk of this [rad/√s] (the
            true joints creep 0.4-1.1°/√s inside the real clips' rests).
        rest_rate_sd_rad_s, rest_accel_sd_rad_s2: the rates' and accelerations' process SD
            per step at rest [rad/s], [rad/s²].
        rest_weak_sensitivity_m_s2: at rest a joint no OLE reads whose accelerometer
            sensitivity is below this [m/s² per rad] keeps its value and its own variance
            (a Schmidt update): gravity cannot see it, and a slightly wrong linearisation
            point would make it look seen.

    Faults (:mod:`olearm.estimation.health`):
        gate_prob: false-alarm probability of the innovation gate per channel.
        max_rejects: after this many consecutive rejections a channel is declared faulty
            and stays out (it is never forced in).
        recover_s: a faulty channel comes back after this long consistent with the
            prediction [s]: each step within the ``recover_prob`` quantile of its
            innovation's chi-square, with an OLE's innovation SD under
            ``recover_max_sd_rad`` or a quarter of the jump that put it out (a wide
            prediction would pass any reading).
        recover_prob: that quantile.
        recover_max_sd_rad: that SD [rad].
        stuck_ole_s: an OLE reading unchanged this long while the arm moves and the model
            predicts it elsewhere (``stuck_ole_d2``) is stuck [s]; a still joint's
            encoder may not change for seconds, so an unchanged count alone says nothing.
        stuck_ole_d2: the squared normalised innovation above which the model "predicts it
            elsewhere".
        stuck_ole_long_s: an OLE reading unchanged this long while the arm moves is stuck
            whatever the model predicts [s] (a joint the accelerometers cannot see, such
            as the shoulder plane, gives no innovation to go by).
        stuck_accel_s: an accelerometer reading unchanged (all three axes) this long is
            stuck [s] (its noise moves it every sample).
        dead_node_s: a node silent this long is dead (flagged) [s].
        jump_ole_rad_s: an OLE step faster than this is a jump [rad/s]: its offset state
            becomes as uncertain as the step (without offset states the channel is held
            faulty until consistent again).
        jump_accel_m_s2: a specific-force step larger than this is a jump [m/s² per step].
        accel_norm_range_m_s2: |f| outside this range is out of physics for an arm [m/s²].
        restart_after_s: after this long without a usable sample the next one restarts the
            filter by the static fit of its start [s] (inf: never); across a restart the
            smoothers pass no information.

    Smoothing:
        fixed_lag_s: lag of the "fixed_lag" method [s]: each estimate uses the data up to
            this much later.

    Reported SDs (:mod:`olearm.estimation.uncertainty`):
        model_mismatch_deg: method -> joint -> model-mismatch SD added to the reported SD
            [deg]; None: the floors measured on real motion
            (:data:`~olearm.estimation.uncertainty.MODEL_MISMATCH_FLOOR_DEG`), ``{}``: none.
    """

    process: str = "singer"
    accel_sd_joint: float | tuple[float, ...] = 5.0
    accel_tau_s: float = 0.1
    jerk_psd: float | tuple[float, ...] = 100.0
    ole_sd_rad: float | tuple[float, float, float] = float(np.deg2rad(0.5))
    ole_slip_sd_m: float = 0.2e-3
    ole_slip_tau_s: float = 0.7
    ole_offset_states: bool = True
    accel_sd: float = 0.3
    sta_sd_deg: float = 2.0
    sta_tau_s: float = 0.1
    root_accel_sd: float = 0.3
    root_accel_tau_s: float = 0.2
    prior_sd_frac: float = 1.0
    prior_mean_deg: Mapping[str, float] | None = None
    prior_sd_deg: Mapping[str, float] | None = None
    prior_window_s: float = 1.0
    prior_every: int = 10
    init_sd_q: float = float(np.deg2rad(10.0))
    init_sd_v: float = 0.5
    init_sd_a: float = 5.0
    rest_detect: bool = True
    rest_window_s: float = 0.5
    rest_ole_rate_rad_s: float = float(np.deg2rad(4.0))
    rest_accel_m_s2: float = 0.4
    rest_hysteresis: float = 1.3
    rest_exit_ole_rad: float = float(np.deg2rad(1.2))
    rest_exit_accel_m_s2: float = 0.9
    rest_walk_rad_sqrt_s: float = float(np.deg2rad(1.0))
    rest_rate_sd_rad_s: float = float(np.deg2rad(0.2))
    rest_accel_sd_rad_s2: float = 0.02
    rest_weak_sensitivity_m_s2: float = 1.5
    gate_prob: float = 1e-4
    max_rejects: int = 10
    recover_s: float = 0.5
    recover_prob: float = 0.9
    recover_max_sd_rad: float = float(np.deg2rad(3.0))
    stuck_ole_s: float = 0.3
    stuck_ole_d2: float = 4.0
    stuck_ole_long_s: float = 0.45
    stuck_accel_s: float = 0.2
    dead_node_s: float = 0.3
    jump_ole_rad_s: float = float(np.deg2rad(1000.0))
    jump_accel_m_s2: float = 2.0 * _G
    accel_norm_range_m_s2: tuple[float, float] = (0.25 * _G, 2.5 * _G)
    restart_after_s: float = 1.0
    fixed_lag_s: float = 0.1
    model_mismatch_deg: Mapping[str, Mapping[str, float]] | None = None

    def __post_init__(self) -> None:
        if self.process not in PROCESS_MODELS:
            raise UnknownNameError("process model", self.process, list(PROCESS_MODELS))
        for name in ("accel_sd_joint", "jerk_psd", "ole_sd_rad", "accel_sd", "accel_tau_s",
                     "sta_tau_s", "root_accel_tau_s", "prior_sd_frac", "prior_window_s",
                     "init_sd_q", "init_sd_v", "init_sd_a", "ole_slip_tau_s", "rest_window_s",
                     "rest_ole_rate_rad_s", "rest_accel_m_s2", "rest_exit_ole_rad",
                     "rest_exit_accel_m_s2", "rest_rate_sd_rad_s", "rest_accel_sd_rad_s2",
                     "recover_s", "stuck_ole_s", "stuck_accel_s", "dead_node_s",
                     "jump_ole_rad_s", "jump_accel_m_s2", "recover_max_sd_rad",
                     "stuck_ole_d2", "stuck_ole_long_s"):  # fmt: skip
            _check_values(name, getattr(self, name), zero_ok=False)
        for name in ("sta_sd_deg", "root_accel_sd", "fixed_lag_s", "ole_slip_sd_m",
                     "rest_walk_rad_sqrt_s", "rest_weak_sensitivity_m_s2"):  # fmt: skip
            _check_values(name, getattr(self, name), zero_ok=True)
        if np.size(self.ole_sd_rad) not in (1, len(OLE_JOINTS)):
            raise OlearmError(
                f"ole_sd_rad must be one value or {len(OLE_JOINTS)}, got {np.size(self.ole_sd_rad)}"
            )
        if self.restart_after_s != np.inf:
            _check_values("restart_after_s", self.restart_after_s, zero_ok=False)
        for name in ("prior_every", "max_rejects"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise OlearmError(f"EkfConfig.{name} must be an integer >= 1, got {v!r}")
        for name in ("rest_detect", "ole_offset_states"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise OlearmError(
                    f"EkfConfig.{name} must be True or False, got {getattr(self, name)!r}"
                )
        _check_values("rest_hysteresis", self.rest_hysteresis, zero_ok=False)
        if self.rest_hysteresis < 1.0:
            raise OlearmError(f"EkfConfig.rest_hysteresis must be >= 1, got {self.rest_hysteresis}")
        lo, hi = _pair("accel_norm_range_m_s2", self.accel_norm_range_m_s2)
        if not 0 <= lo < hi:
            raise OlearmError(
                f"EkfConfig.accel_norm_range_m_s2 must be 0 <= low < high, got {(lo, hi)}"
            )
        if self.model_mismatch_deg is not None:
            for method, floors in self.model_mismatch_deg.items():
                for joint, v in floors.items():
                    _check_values(f"model_mismatch_deg[{method!r}][{joint!r}]", v, zero_ok=True)
        if not 0.0 < self.recover_prob < 1.0:
            raise OlearmError(
                f"EkfConfig.recover_prob must be a probability in (0, 1), got {self.recover_prob!r}"
            )
        if not 0.0 < self.gate_prob < 1.0:  # also refuses NaN
            raise OlearmError(
                f"EkfConfig.gate_prob must be a probability in (0, 1), got {self.gate_prob!r}"
            )


def _pair(name: str, value: object) -> tuple[float, float]:
    try:
        a = np.asarray(value, float)
    except (TypeError, ValueError):
        raise OlearmError(f"EkfConfig.{name} must be two numbers, got {value!r}") from None
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise OlearmError(f"EkfConfig.{name} must be two finite numbers, got {value!r}")
    return float(a[0]), float(a[1])


def _check_values(name: str, value: object, zero_ok: bool) -> None:
    try:
        a = np.asarray(value, float)
    except (TypeError, ValueError):
        raise OlearmError(f"EkfConfig.{name} must be a number, got {value!r}") from None
    ok = np.isfinite(a) & ((a >= 0) if zero_ok else (a > 0))
    if a.ndim > 1 or a.size == 0 or not ok.all():
        bound = ">= 0" if zero_ok else "> 0"
        raise OlearmError(f"EkfConfig.{name} must be finite and {bound}, got {value!r}")
