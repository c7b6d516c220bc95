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
    from olearm.bench.tracking import (
        BENCH_METHODS,
        DYNAMIC_SPEED_M_S,
        TIMING_REPEATS,
        format_table,
        run_bench,
        score,
        ue_adl_simulations,
    )

__all__ = [
    "BENCH_METHODS",
    "DYNAMIC_SPEED_M_S",
    "HELD_OUT_GAP_DEG",
    "TIMING_REPEATS",
    "effective_mounting",
    "format_table",
    "held_out_ole_error_deg",
    "run",
    "run_bench",
    "score",
    "ue_adl_simulations",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "BENCH_METHODS": ".tracking",
        "DYNAMIC_SPEED_M_S": ".tracking",
        "HELD_OUT_GAP_DEG": ".calibration",
        "TIMING_REPEATS": ".tracking",
        "effective_mounting": ".calibration",
        "format_table": ".tracking",
        "held_out_ole_error_deg": ".calibration",
        "run": ".calibration",
        "run_bench": ".tracking",
        "score": ".tracking",
        "ue_adl_simulations": ".tracking",
    },
)
