"""Benchmarks (``olearm bench``): tracking accuracy and speed, and calibration fits, scored
against truth.

Names load their module on first use (``import olearm.bench`` is cheap).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from olearm._package import lazy_exports

if TYPE_CHECKING:
    from olearm.bench.calibration import (
        HELD_OUT_GAP_DEG,
        effective_mounting,
        held_out_ole_error_deg,
        run,
    )
    from olearm.bench.faults import (
        DETECTION_FLAGS,
        FAULT_METHODS,
        SETTLE_S,
        FaultTrial,
        fault_start,
        observable_from,
        protocol_fault_trials,
        run_faults,
        ue_adl_fault_trials,
    )
    from olearm.bench.scoring import TrialErrors, coverage, fit_floor, pooled, summarize
    from olearm.bench.still import STILL_METHODS, STILL_POSES, run_still
    from olearm.bench.tracking import (
        BENCH_METHODS,
        DYNAMIC_SPEED_M_S,
        TIMING_REPEATS,
        format_table,
        run_bench,
        score,
        ue_adl_simulations,
    )
    from olearm.bench.ue_adl_loso import (
        FLOOR_TARGET,
        INJECTED_UNCERTAINTY,
        LOSO_METHODS,
        PROCESSING_VERSION,
        SEED,
        LosoTrial,
        find_source,
        processed_subjects,
        run_loso,
        synthesize,
    )

__all__ = [
    "BENCH_METHODS",
    "DETECTION_FLAGS",
    "DYNAMIC_SPEED_M_S",
    "FAULT_METHODS",
    "FLOOR_TARGET",
    "HELD_OUT_GAP_DEG",
    "INJECTED_UNCERTAINTY",
    "LOSO_METHODS",
    "PROCESSING_VERSION",
    "SEED",
    "SETTLE_S",
    "STILL_METHODS",
    "STILL_POSES",
    "TIMING_REPEATS",
    "FaultTrial",
    "LosoTrial",
    "TrialErrors",
    "coverage",
    "effective_mounting",
    "fault_start",
    "find_source",
    "fit_floor",
    "format_table",
    "held_out_ole_error_deg",
    "observable_from",
    "pooled",
    "processed_subjects",
    "protocol_fault_trials",
    "run",
    "run_bench",
    "run_faults",
    "run_loso",
    "run_still",
    "score",
    "summarize",
    "synthesize",
    "ue_adl_fault_trials",
    "ue_adl_simulations",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "BENCH_METHODS": ".tracking",
        "DETECTION_FLAGS": ".faults",
        "DYNAMIC_SPEED_M_S": ".tracking",
        "FAULT_METHODS": ".faults",
        "FLOOR_TARGET": ".ue_adl_loso",
        "FaultTrial": ".faults",
        "HELD_OUT_GAP_DEG": ".calibration",
        "INJECTED_UNCERTAINTY": ".ue_adl_loso",
        "LOSO_METHODS": ".ue_adl_loso",
        "LosoTrial": ".ue_adl_loso",
        "PROCESSING_VERSION": ".ue_adl_loso",
        "SEED": ".ue_adl_loso",
        "SETTLE_S": ".faults",
        "STILL_METHODS": ".still",
        "STILL_POSES": ".still",
        "TIMING_REPEATS": ".tracking",
        "TrialErrors": ".scoring",
        "coverage": ".scoring",
        "effective_mounting": ".calibration",
        "fault_start": ".faults",
        "find_source": ".ue_adl_loso",
        "fit_floor": ".scoring",
        "format_table": ".tracking",
        "held_out_ole_error_deg": ".calibration",
        "observable_from": ".faults",
        "pooled": ".scoring",
        "processed_subjects": ".ue_adl_loso",
        "protocol_fault_trials": ".faults",
        "run": ".calibration",
        "run_bench": ".tracking",
        "run_faults": ".faults",
        "run_loso": ".ue_adl_loso",
        "run_still": ".still",
        "score": ".tracking",
        "summarize": ".scoring",
        "synthesize": ".ue_adl_loso",
        "ue_adl_fault_trials": ".faults",
        "ue_adl_simulations": ".tracking",
    },
)
