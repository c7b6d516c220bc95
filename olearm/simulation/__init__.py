"""Simulation: joint trajectories (the paper's protocol), the sensor simulator (exactly what
the hardware would record, plus truth) and simulated calibration sessions.

Names load their module on first use (``import olearm.simulation`` is cheap).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from olearm._package import lazy_exports

if TYPE_CHECKING:
    from olearm.simulation.calibration_session import fitted_calibration_for, simulate_session
    from olearm.simulation.faults import (
        DEFAULT_SLIP_COUNTS,
        FAULT_KINDS,
        SensorFault,
        affected_channels,
        encoder_count_range,
        inject,
        inject_all,
    )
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
        hold,
        min_jerk,
        paper_protocol,
    )

__all__ = [
    "DEFAULT_SLIP_COUNTS",
    "FAULT_KINDS",
    "PROTOCOL_STEPS",
    "JointTrajectory",
    "SensorErrorModel",
    "SensorFault",
    "Simulation",
    "Truth",
    "affected_channels",
    "encoder_count_range",
    "fitted_calibration_for",
    "hold",
    "inject",
    "inject_all",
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
        "DEFAULT_SLIP_COUNTS": ".faults",
        "FAULT_KINDS": ".faults",
        "JointTrajectory": ".trajectory",
        "PROTOCOL_STEPS": ".trajectory",
        "SensorErrorModel": ".synth",
        "SensorFault": ".faults",
        "Simulation": ".synth",
        "Truth": ".synth",
        "affected_channels": ".faults",
        "encoder_count_range": ".faults",
        "fitted_calibration_for": ".calibration_session",
        "hold": ".trajectory",
        "inject": ".faults",
        "inject_all": ".faults",
        "min_jerk": ".trajectory",
        "paper_protocol": ".trajectory",
        "sample_subject": ".synth",
        "simulate_mocap": ".synth",
        "simulate_protocol": ".synth",
        "simulate_session": ".calibration_session",
        "simulate_trajectory": ".synth",
    },
)
