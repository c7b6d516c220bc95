"""Estimation: EKF, RTS smoother (full and fixed-lag) and the paper's method behind
:func:`track`, the estimate and its files.

Names load their module on first use (``import olearm.estimation`` is cheap).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from olearm._package import lazy_exports

if TYPE_CHECKING:
    from olearm.estimation.angles import (
        AngleTable,
        angles_header,
        format_angle_rows,
        read_angles_csv,
        write_angles_csv,
    )
    from olearm.estimation.ekf import (
        OLE_PLAUSIBLE_MARGIN_DEG,
        EkfTracker,
        FilterRun,
        StepResult,
        measurement_masks,
        run_ekf,
    )
    from olearm.estimation.estimate import Estimate
    from olearm.estimation.filter_model import PROCESS_MODELS, EkfConfig, FilterModel, Layout
    from olearm.estimation.kalman import GatedEKF, GateResult, constant_acceleration, gate, singer
    from olearm.estimation.kernels import clamp_to_limits, sparse_predict, symmetric_update
    from olearm.estimation.methods import METHODS
    from olearm.estimation.naive import naive_update
    from olearm.estimation.paper import paper_method
    from olearm.estimation.smoother import FixedLagWindow, fixed_lag_smooth, rts_smooth
    from olearm.estimation.start import initial_fit
    from olearm.estimation.tracking import (
        MAX_DUPLICATE_FRACTION,
        prepare,
        track,
        track_measurements,
    )

__all__ = [
    "MAX_DUPLICATE_FRACTION",
    "METHODS",
    "OLE_PLAUSIBLE_MARGIN_DEG",
    "PROCESS_MODELS",
    "AngleTable",
    "EkfConfig",
    "EkfTracker",
    "Estimate",
    "FilterModel",
    "FilterRun",
    "FixedLagWindow",
    "GateResult",
    "GatedEKF",
    "Layout",
    "StepResult",
    "angles_header",
    "clamp_to_limits",
    "constant_acceleration",
    "fixed_lag_smooth",
    "format_angle_rows",
    "gate",
    "initial_fit",
    "measurement_masks",
    "naive_update",
    "paper_method",
    "prepare",
    "read_angles_csv",
    "rts_smooth",
    "run_ekf",
    "singer",
    "sparse_predict",
    "symmetric_update",
    "track",
    "track_measurements",
    "write_angles_csv",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "AngleTable": ".angles",
        "EkfConfig": ".filter_model",
        "EkfTracker": ".ekf",
        "Estimate": ".estimate",
        "FilterModel": ".filter_model",
        "FilterRun": ".ekf",
        "FixedLagWindow": ".smoother",
        "GateResult": ".kalman",
        "GatedEKF": ".kalman",
        "Layout": ".filter_model",
        "MAX_DUPLICATE_FRACTION": ".tracking",
        "METHODS": ".methods",
        "OLE_PLAUSIBLE_MARGIN_DEG": ".ekf",
        "PROCESS_MODELS": ".filter_model",
        "StepResult": ".ekf",
        "angles_header": ".angles",
        "clamp_to_limits": ".kernels",
        "constant_acceleration": ".kalman",
        "fixed_lag_smooth": ".smoother",
        "format_angle_rows": ".angles",
        "gate": ".kalman",
        "initial_fit": ".start",
        "measurement_masks": ".ekf",
        "naive_update": ".naive",
        "paper_method": ".paper",
        "prepare": ".tracking",
        "read_angles_csv": ".angles",
        "rts_smooth": ".smoother",
        "run_ekf": ".ekf",
        "singer": ".kalman",
        "sparse_predict": ".kernels",
        "symmetric_update": ".kernels",
        "track": ".tracking",
        "track_measurements": ".tracking",
        "write_angles_csv": ".angles",
    },
)
