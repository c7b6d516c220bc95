"""Simulation: joint trajectories (the paper's protocol), the sensor simulator (exactly what
the hardware would record, plus truth) and simulated calibration sessions.

Names load their module on first use (``import olearm.simulation`` is cheap).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from olearm._package import lazy_exports

if TYPE_CHECKING:
    from olearm.simulation.calibration_session import fitted_calibration_for, simulate_session
    from olearm.simulation.synth import (
        SensorErrorModel,
        Simulation,
        Truth,
        sample_subject,
        simulate_mocap,
        simulate_protocol,
        simulate_trajectory,
    )
    from olearm.simulation.trajectory import (
        PROTOCOL_STEPS,
        JointTrajectory,
        min_jerk,
        paper_protocol,
    )

__all__ = [
    "PROTOCOL_STEPS",
    "JointTrajectory",
    "SensorErrorModel",
    "Simulation",
    "Truth",
    "fitted_calibration_for",
    "min_jerk",
    "paper_protocol",
    "sample_subject",
    "simulate_mocap",
    "simulate_protocol",
    "simulate_session",
    "simulate_trajectory",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "JointTrajectory": ".trajectory",
        "PROTOCOL_STEPS": ".trajectory",
        "SensorErrorModel": ".synth",
        "Simulation": ".synth",
        "Truth": ".synth",
        "fitted_calibration_for": ".calibration_session",
        "min_jerk": ".trajectory",
        "paper_protocol": ".trajectory",
        "sample_subject": ".synth",
        "simulate_mocap": ".synth",
        "simulate_protocol": ".synth",
        "simulate_session": ".calibration_session",
        "simulate_trajectory": ".synth",
    },
)
