"""Live tracking: replies from the sensor network, cycle by cycle into the same EKF.

Names load their module on first use (``import olearm.live`` is cheap).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from olearm._package import lazy_exports

if TYPE_CHECKING:
    from olearm.live.run import AnglesWriter, run_live
    from olearm.live.tracker import LiveEstimate, LiveTracker

__all__ = [
    "AnglesWriter",
    "LiveEstimate",
    "LiveTracker",
    "run_live",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "AnglesWriter": ".run",
        "LiveEstimate": ".tracker",
        "LiveTracker": ".tracker",
        "run_live": ".run",
    },
)
