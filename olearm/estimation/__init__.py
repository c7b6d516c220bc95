"""Estimation: EKF, RTS smoother (full and fixed-lag) and the paper's method behind
:func:`track`, the estimate and its files.

Names load their module on first use (``import olearm.estimation`` is cheap).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from olearm._package import lazy_exports

if TYPE_CHECKING:
    from olearm.estimation.angles import (
        FLAGS_PREFIX,
        AngleTable,
        angles_header,
        format_angle_rows,
        read_angles_csv,
        write_angles_csv,
    )
    from olearm.estimation.config import PROCESS_MODELS, EkfConfig
    from olearm.estimation.ekf import FilterRun, measurement_masks, run_ekf
    from olearm.estimation.estimate import Estimate
    from olearm.estimation.filter_model import FilterModel, Layout
    from olearm.estimation.health import (
        FLAG_BITS,
        OUT_BITS,
        REANCHOR_MAX_UNCHANGED,
        STEP_FLAGS,
        SensorHealth,
        describe_flags,
        judge_kernel,
        screen_kernel,
    )
    from olearm.estimation.kalman import GatedEKF, GateResult, constant_acceleration, gate, singer
    from olearm.estimation.kernels import (
        clamp_to_limits,
        schmidt_restore,
        sparse_predict,
        symmetric_update,
        weak_joints,
    )
    from olearm.estimation.lag_window import SMOOTHER_WINDOW_STEPS, FixedLagWindow, LagWindow
    from olearm.estimation.methods import METHODS
    from olearm.estimation.naive import naive_update
    from olearm.estimation.paper import paper_method
    from olearm.estimation.rest import RestDetector, rest_step
    from olearm.estimation.smoother import fixed_lag_smooth, rts_smooth
    from olearm.estimation.start import initial_fit
    from olearm.estimation.tracker import (
        OFFSET_FLOOR_FRACTION,
        OLE_PLAUSIBLE_MARGIN_DEG,
        EkfTracker,
        StepResult,
    )
    from olearm.estimation.tracking import (
        MAX_DUPLICATE_FRACTION,
        prepare,
        track,
        track_measurements,
    )
    from olearm.estimation.uncertainty import (
        DEGRADED_SD_FACTOR,
        MODEL_MISMATCH_FLOOR_DEG,
        ReportedSd,
        first_module_past,
    )

__all__ = [
    "DEGRADED_SD_FACTOR",
    "FLAGS_PREFIX",
    "FLAG_BITS",
    "MAX_DUPLICATE_FRACTION",
    "METHODS",
    "MODEL_MISMATCH_FLOOR_DEG",
    "OFFSET_FLOOR_FRACTION",
    "OLE_PLAUSIBLE_MARGIN_DEG",
    "OUT_BITS",
    "PROCESS_MODELS",
    "REANCHOR_MAX_UNCHANGED",
    "SMOOTHER_WINDOW_STEPS",
    "STEP_FLAGS",
    "AngleTable",
    "EkfConfig",
    "EkfTracker",
    "Estimate",
    "FilterModel",
    "FilterRun",
    "FixedLagWindow",
    "GateResult",
    "GatedEKF",
    "LagWindow",
    "Layout",
    "ReportedSd",
    "RestDetector",
    "SensorHealth",
    "StepResult",
    "angles_header",
    "clamp_to_limits",
    "constant_acceleration",
    "describe_flags",
    "first_module_past",
    "fixed_lag_smooth",
    "format_angle_rows",
    "gate",
    "initial_fit",
    "judge_kernel",
    "measurement_masks",
    "naive_update",
    "paper_method",
    "prepare",
    "read_angles_csv",
    "rest_step",
    "rts_smooth",
    "run_ekf",
    "schmidt_restore",
    "screen_kernel",
    "singer",
    "sparse_predict",
    "symmetric_update",
    "track",
    "track_measurements",
    "weak_joints",
    "write_angles_csv",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "AngleTable": ".angles",
        "DEGRADED_SD_FACTOR": ".uncertainty",
        "EkfConfig": ".config",
        "EkfTracker": ".tracker",
        "Estimate": ".estimate",
        "FLAGS_PREFIX": ".angles",
        "FLAG_BITS": ".health",
        "FilterModel": ".filter_model",
        "FilterRun": ".ekf",
        "FixedLagWindow": ".lag_window",
        "GateResult": ".kalman",
        "GatedEKF": ".kalman",
        "LagWindow": ".lag_window",
        "Layout": ".filter_model",
        "MAX_DUPLICATE_FRACTION": ".tracking",
        "METHODS": ".methods",
        "MODEL_MISMATCH_FLOOR_DEG": ".uncertainty",
        "OFFSET_FLOOR_FRACTION": ".tracker",
        "OLE_PLAUSIBLE_MARGIN_DEG": ".tracker",
        "OUT_BITS": ".health",
        "PROCESS_MODELS": ".config",
        "REANCHOR_MAX_UNCHANGED": ".health",
        "ReportedSd": ".uncertainty",
        "RestDetector": ".rest",
        "SMOOTHER_WINDOW_STEPS": ".lag_window",
        "STEP_FLAGS": ".health",
        "SensorHealth": ".health",
        "StepResult": ".tracker",
        "angles_header": ".angles",
        "clamp_to_limits": ".kernels",
        "constant_acceleration": ".kalman",
        "describe_flags": ".health",
        "first_module_past": ".uncertainty",
        "fixed_lag_smooth": ".smoother",
        "format_angle_rows": ".angles",
        "gate": ".kalman",
        "initial_fit": ".start",
        "judge_kernel": ".health",
        "measurement_masks": ".ekf",
        "naive_update": ".naive",
        "paper_method": ".paper",
        "prepare": ".tracking",
        "read_angles_csv": ".angles",
        "rest_step": ".rest",
        "rts_smooth": ".smoother",
        "run_ekf": ".ekf",
        "schmidt_restore": ".kernels",
        "screen_kernel": ".health",
        "singer": ".kalman",
        "sparse_predict": ".kernels",
        "symmetric_update": ".kernels",
        "track": ".tracking",
        "track_measurements": ".tracking",
        "weak_joints": ".kernels",
        "write_angles_csv": ".angles",
    },
)
