"""Estimation: EKF, RTS smoother and the paper's method, behind :func:`track`."""

from olearm.estimation.ekf import FilterRun, run_ekf
from olearm.estimation.estimate import Estimate
from olearm.estimation.filter_model import EkfConfig
from olearm.estimation.paper import paper_method
from olearm.estimation.smoother import rts_smooth
from olearm.estimation.track import METHODS, track, track_measurements

__all__ = [
    "METHODS",
    "EkfConfig",
    "Estimate",
    "FilterRun",
    "paper_method",
    "rts_smooth",
    "run_ekf",
    "track",
    "track_measurements",
]
