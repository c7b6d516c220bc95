"""Statistics of the paper's §V: repeatability (eqs. 12-13), ICC, validity, range of motion,
and studies of many trials with their report.

Names load their module on first use (``import olearm.stats`` is cheap).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from olearm._package import lazy_exports

if TYPE_CHECKING:
    from olearm.stats.core import (
        PAIRINGS,
        Agreement,
        Reliability,
        Repeatability,
        agreement,
        range_of_motion,
        reliability,
        repeatability,
    )
    from olearm.stats.intraclass import ICC_FORMS, IccResult, finite_array, icc
    from olearm.stats.normalise import DEFAULT_N_POINTS, stack_trials, time_normalise
    from olearm.stats.study import (
        DEFAULT_ICC_FORM,
        format_report,
        format_validity,
        report,
        validity,
    )
    from olearm.stats.study_io import (
        UE_ADL_COLUMNS,
        UE_ADL_RATE_HZ,
        UE_ADL_TASKS,
        load_estimates,
        load_study,
        load_ue_adl,
    )
    from olearm.stats.study_model import Study

__all__ = [
    "DEFAULT_ICC_FORM",
    "DEFAULT_N_POINTS",
    "ICC_FORMS",
    "PAIRINGS",
    "UE_ADL_COLUMNS",
    "UE_ADL_RATE_HZ",
    "UE_ADL_TASKS",
    "Agreement",
    "IccResult",
    "Reliability",
    "Repeatability",
    "Study",
    "agreement",
    "finite_array",
    "format_report",
    "format_validity",
    "icc",
    "load_estimates",
    "load_study",
    "load_ue_adl",
    "range_of_motion",
    "reliability",
    "repeatability",
    "report",
    "stack_trials",
    "time_normalise",
    "validity",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "Agreement": ".core",
        "DEFAULT_ICC_FORM": ".study",
        "DEFAULT_N_POINTS": ".normalise",
        "ICC_FORMS": ".intraclass",
        "IccResult": ".intraclass",
        "PAIRINGS": ".core",
        "Reliability": ".core",
        "Repeatability": ".core",
        "Study": ".study_model",
        "UE_ADL_COLUMNS": ".study_io",
        "UE_ADL_RATE_HZ": ".study_io",
        "UE_ADL_TASKS": ".study_io",
        "agreement": ".core",
        "finite_array": ".intraclass",
        "format_report": ".study",
        "format_validity": ".study",
        "icc": ".intraclass",
        "load_estimates": ".study_io",
        "load_study": ".study_io",
        "load_ue_adl": ".study_io",
        "range_of_motion": ".core",
        "reliability": ".core",
        "repeatability": ".core",
        "report": ".study",
        "stack_trials": ".normalise",
        "time_normalise": ".normalise",
        "validity": ".study",
    },
)
