"""Package machinery: the version, lazily exported names, and the old module paths of 0.1.

* :data:`VERSION`: olearm's version, from the installed package's metadata (its one source
  is ``pyproject.toml``).
* :func:`lazy_exports` gives a package the ``__getattr__`` and ``__dir__`` that load a name's
  module on first use, so ``import olearm.arm`` does not import Pinocchio until a name that
  needs it is asked for.
* :data:`MOVED` lists every module of olearm 0.1 that moved in 0.2, with the names it
  exported and their new homes. :class:`MovedModuleFinder` (installed by ``olearm``'s
  ``__init__``) makes ``import olearm.calibration.fit`` and ``from olearm.arm.model import
  ArmModel`` still work: they warn (:class:`DeprecationWarning`) and hand out the very objects
  of the new modules. The old paths go away in 0.3.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from collections.abc import Callable, Mapping, Sequence
from importlib.metadata import PackageNotFoundError, version
from types import ModuleType
from typing import Any

__all__ = ["MOVED", "VERSION", "MovedModuleFinder", "lazy_exports", "moved_names", "moved_target"]

try:
    VERSION = version("olearm")
except PackageNotFoundError:  # a source tree on sys.path without an install
    VERSION = "0+unknown"


def lazy_exports(
    package: str, homes: Mapping[str, str], deprecated: Mapping[str, str] | None = None
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for a package whose names live in submodules.

    Args:
        package: the package's ``__name__``.
        homes: exported name -> the module (absolute, or relative to ``package`` when it
            starts with a dot) that defines it.
        deprecated: names the package exported in olearm 0.1 that now live elsewhere ->
            their module; they still resolve, with a :class:`DeprecationWarning`.

    Returns:
        The two functions, to assign to the package's ``__getattr__`` and ``__dir__``.
    """
    pkg_globals = sys.modules[package].__dict__
    old = dict(deprecated or {})

    def __getattr__(name: str) -> Any:
        home = homes.get(name)
        if home is None and name in old:
            warnings.warn(
                f"{package}.{name} is deprecated since olearm 0.2: import it from "
                f"{old[name]} (the old name goes away in 0.3)",
                DeprecationWarning,
                stacklevel=2,
            )
            return getattr(importlib.import_module(old[name]), name)
        if home is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module = importlib.import_module(home if not home.startswith(".") else package + home)
        value = getattr(module, name)
        pkg_globals[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*pkg_globals, *homes})

    return __getattr__, __dir__


def _expand(table: dict[str, dict[str, str]]) -> dict[str, dict[str, str]]:
    return {
        old: {name: home for home, names in homes.items() for name in names.split()}
        for old, homes in table.items()
    }


MOVED: dict[str, dict[str, str]] = _expand(
    {
        "olearm.anthropometry": {
            "olearm.arm.anthropometry": "CARRYING_ANGLE_RANGE HEIGHT_RATIOS SegmentLengths",
        },
        "olearm.arm_urdf": {
            "olearm.arm.spec": (
                "JOINTS JOINT_NAMES OLE_JOINTS SENSOR_FRAMES SENSOR_PLACEMENTS JointSpec "
                "SensorPlacement joint_spec mirror_axis mirror_rotation"
            ),
            "olearm.arm.urdf": "arm_robot arm_urdf_string write_default_urdfs",
        },
        "olearm.calibration_accel": {
            "olearm.calibration.accel": "ChainFit fit_chain rms",
            "olearm.calibration.bundle_adjustment": "HOLD_DIRECTION_SD_DEG",
        },
        "olearm.calibration_bench": {
            "olearm.bench.calibration": (
                "HELD_OUT_GAP_DEG effective_mounting held_out_ole_error_deg run"
            ),
        },
        "olearm.calibration_bundle": {
            "olearm.calibration.bundle_adjustment": (
                "HOLD_DIRECTION_SD_DEG MAX_ITERATIONS bundle gravity gravity_jac"
            ),
        },
        "olearm.calibration_cli": {
            "olearm.cli.calibrate": "main",
        },
        "olearm.calibration_fit": {
            "olearm.calibration.fit": "ACCEL_MODELS REQUIRED_POSES calibrate segment_lengths",
            "olearm.calibration.ole": "OLE_FITS",
            "olearm.calibration.quality": "QualityLimits",
            "olearm.calibration.report": "CalibrationReport",
        },
        "olearm.calibration_io": {
            "olearm.calibration.io": "FORMAT READ_VERSIONS VERSION CalibrationFileError",
            "olearm.calibration.report": "AccelFitReport CalibrationReport HoldReport OleFitReport",
            "olearm.calibration.subject": (
                "calibration_from_dict calibration_to_dict load_calibration "
                "load_calibration_report save_calibration"
            ),
        },
        "olearm.calibration_ole": {
            "olearm.calibration.ole": (
                "NODE_STEP_DEG OLE_FITS average_nodes fit_ole_curve gesture_poses"
            ),
        },
        "olearm.calibration_plans": {
            "olearm.calibration.plans": (
                "DEFAULT_SESSION GESTURE_ANGLES_DEG GONIOMETER_GESTURE_ANGLES_DEG POSES "
                "SESSIONS TABLE_HOLDS TABLE_MOVE_S TABLE_POSE THOROUGH_SESSION Pose"
            ),
        },
        "olearm.calibration_quality": {
            "olearm.calibration.quality": (
                "HoldData QualityLimits accel_report hold_label hold_report ole_report "
                "unread_gesture_warning"
            ),
        },
        "olearm.calibration_report": {
            "olearm.calibration.report": (
                "AccelFitReport CalibrationReport HoldReport OleFitReport json_ready"
            ),
        },
        "olearm.calibration_session": {
            "olearm.calibration.plans": (
                "DEFAULT_SESSION GESTURE_ANGLES_DEG GONIOMETER_GESTURE_ANGLES_DEG POSES "
                "SESSIONS TABLE_HOLDS TABLE_MOVE_S TABLE_POSE THOROUGH_SESSION Pose"
            ),
            "olearm.calibration.session": (
                "POSES_HEADER CalibrationSession PoseHold parse_poses read_poses "
                "read_session write_poses"
            ),
        },
        "olearm.calibration_sim": {
            "olearm.simulation.calibration_session": "fitted_calibration_for simulate_session",
        },
        "olearm.dh": {
            "olearm.arm.dh": "DHRow dh_robot dh_urdf_string table_i transform",
        },
        "olearm.estimation.measurement": {
            "olearm.sensors.specific_force": "SensorModel",
        },
        "olearm.estimation.track": {
            "olearm.estimation.methods": "METHODS",
            "olearm.estimation.tracking": "MAX_DUPLICATE_FRACTION prepare track track_measurements",
        },
        "olearm.icc": {
            "olearm.stats.intraclass": "ICC_FORMS IccResult finite_array icc",
        },
        "olearm.live_cli": {
            "olearm.cli.live": "add_live_parser cmd_live",
        },
        "olearm.live_tracker": {
            "olearm.live.tracker": "LiveEstimate LiveTracker",
        },
        "olearm.mocap_ik": {
            "olearm.arm.spec": "JOINT_NAMES SEGMENTS",
            "olearm.mocap.ik": (
                "JOINT_LIMITS_DEG fit_carrying_angle fit_joint_angles segment_rotations "
                "sensor_points"
            ),
        },
        "olearm.mocap_trial": {
            "olearm.mocap.trial": "MocapTrial available_trials load_trial save_trial",
        },
        "olearm.model": {
            "olearm.arm.model": "GRAVITY_WORLD ArmModel SensorKinematics",
        },
        "olearm.normalise": {
            "olearm.stats.normalise": "DEFAULT_N_POINTS stack_trials time_normalise",
        },
        "olearm.recording_model": {
            "olearm.recording.model": (
                "LOCATIONS NODES AlignedSamples DeviceConstants NodeStream Recording RecordingMeta"
            ),
        },
        "olearm.simulate": {
            "olearm.simulation.synth": (
                "SensorErrorModel Simulation Truth sample_subject simulate_mocap "
                "simulate_protocol simulate_trajectory"
            ),
        },
        "olearm.study": {
            "olearm.arm.spec": "JOINT_NAMES",
            "olearm.cli.stats": "main",
            "olearm.stats.study": "DEFAULT_ICC_FORM format_report format_validity report validity",
            "olearm.stats.study_io": (
                "UE_ADL_COLUMNS UE_ADL_RATE_HZ UE_ADL_TASKS load_estimates load_study load_ue_adl"
            ),
            "olearm.stats.study_model": "Study",
        },
        "olearm.study_cli": {
            "olearm.cli.stats": "main",
        },
        "olearm.study_io": {
            "olearm.arm.spec": "JOINT_NAMES",
            "olearm.stats.study_io": (
                "UE_ADL_COLUMNS UE_ADL_RATE_HZ UE_ADL_TASKS load_estimates load_study load_ue_adl"
            ),
            "olearm.stats.study_model": "Study",
        },
        "olearm.study_model": {
            "olearm.stats.study_model": "Study",
        },
        "olearm.trajectory": {
            "olearm.simulation.trajectory": (
                "PROTOCOL_STEPS JointTrajectory min_jerk paper_protocol"
            ),
        },
        "olearm.ue_adl": {
            "olearm.arm.spec": "JOINT_NAMES SEGMENTS",
            "olearm.mocap.ik": "JOINT_LIMITS_DEG fit_joint_angles segment_rotations sensor_points",
            "olearm.mocap.trial": "MocapTrial available_trials load_trial save_trial",
            "olearm.mocap.ue_adl": (
                "ACCEL_CUTOFF_HZ R_LAB_THORAX Participant calibrate_subject process_trial "
                "read_adlinfo subject_carrying_angle trial_from_markers"
            ),
            "olearm.mocap.ue_adl:ClusterCalibration": "SubjectCalibration",
        },
        "olearm.vicon_csv": {
            "olearm.mocap.vicon": "MarkerData read_vicon_csv",
        },
        "olearm.viz._files": {
            "olearm._files": "atomic_write atomic_write_text",
        },
        "olearm.viz.cli": {
            "olearm.cli.view": "main_view",
            "olearm.viz.demo": "PRIMARY_METHODS DemoItem write_demo_outputs",
        },
    }
)
"""Every module path of olearm 0.1 that is gone in 0.2: old module -> {name it exported:
its new home}, the home as ``module`` or ``module:new_name`` for a renamed object."""


def moved_names(old: str) -> tuple[str, ...]:
    """The names an old module exported (its 0.1 ``__all__``)."""
    return tuple(MOVED[old])


def moved_target(old: str, name: str) -> tuple[str, str]:
    """Where an old module's name lives now: (module, name there)."""
    module, _, new_name = MOVED[old][name].partition(":")
    return module, new_name or name


def _homes(old: str) -> list[str]:
    return sorted({moved_target(old, n)[0] for n in MOVED[old]})


class _MovedModule(ModuleType):
    """An old module path: its names resolve to the new modules' objects."""

    def __init__(self, name: str) -> None:
        super().__init__(name, f"Deprecated: moved to {', '.join(_homes(name))} in olearm 0.2.")
        self.__all__ = list(MOVED[name])

    def __getattr__(self, attr: str) -> Any:
        if attr not in MOVED[self.__name__]:
            raise AttributeError(f"module {self.__name__!r} has no attribute {attr!r}")
        module, name = moved_target(self.__name__, attr)
        return getattr(importlib.import_module(module), name)

    def __dir__(self) -> list[str]:
        return sorted(self.__all__)


class _MovedLoader(importlib.abc.Loader):
    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        return _MovedModule(spec.name)

    def exec_module(self, module: ModuleType) -> None:
        warnings.warn(
            f"{module.__name__} is deprecated since olearm 0.2: import from "
            f"{' or '.join(_homes(module.__name__))} instead (the old path goes away in 0.3)",
            DeprecationWarning,
            stacklevel=_caller_level(),
        )


def _caller_level() -> int:
    """Stack level of the first frame outside the import machinery (for the warning)."""
    frame = sys._getframe(1)
    level = 1
    while frame is not None and (
        frame.f_code.co_filename.startswith("<frozen importlib")
        or frame.f_globals.get("__name__") == __name__
    ):
        frame = frame.f_back  # type: ignore[assignment]
        level += 1
    return level


class MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Finds the old module paths listed in :data:`MOVED` (installed once by ``olearm``)."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _MovedLoader())

    @classmethod
    def install(cls) -> None:
        """Put the finder on ``sys.meta_path`` (idempotent)."""
        if not any(isinstance(f, cls) for f in sys.meta_path):
            sys.meta_path.append(cls())
