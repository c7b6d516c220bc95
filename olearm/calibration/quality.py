"""Quality of a calibration fit: the limits and the report items built from a fit.

:func:`olearm.calibration.fit.calibrate` fits; this module judges each OLE joint, module and
hold against :class:`QualityLimits` and writes the report records of
:mod:`olearm.calibration.report`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from olearm.arm.spec import OLE_JOINTS, SENSOR_FRAMES
from olearm.calibration.accel import rms
from olearm.calibration.model import AccelCalibration
from olearm.calibration.plans import POSES
from olearm.calibration.report import AccelFitReport, HoldReport, OleFitReport
from olearm.calibration.session import PoseHold
from olearm.sensors.ole import OleSensor

__all__ = [
    "HoldData",
    "QualityLimits",
    "accel_report",
    "hold_label",
    "hold_report",
    "ole_report",
    "unread_gesture_warning",
]


@dataclass(frozen=True)
class QualityLimits:
    """Limits beyond which a report item is flagged (not ok).

    Attributes:
        ole_rms_deg: RMS OLE residual at the holds [deg].
        ole_hold_deg: OLE residual at any one hold [deg].
        accel_norm_rms_mg: RMS of |f| - 1 g over the holds [mg].
        accel_dir_rms_deg: RMS gravity-direction residual at the reference poses [deg].
        hold_dir_deg: gravity-direction residual at any one hold and module [deg].
        hold_adjust_deg: joint change from the reference pose at any one hold [deg].
        bias_sd_mg: predicted SD of a fitted bias [mg].
        mounting_sd_deg: predicted SD of the mounting rotation about any axis [deg].
        still_accel_sd_mg: SD of an accelerometer axis within a hold on the body [mg].
        still_table_sd_mg: the same in a table hold (nothing but sensor noise) [mg].
        still_ole_sd_deg: SD of an OLE angle within a hold [deg].
        table_norm_mg: |f| - 1 g of a module in a table hold [mg].
    """

    ole_rms_deg: float = 2.0
    ole_hold_deg: float = 4.0
    accel_norm_rms_mg: float = 10.0
    accel_dir_rms_deg: float = 8.0
    hold_dir_deg: float = 20.0
    hold_adjust_deg: float = 15.0
    bias_sd_mg: float = 5.0
    mounting_sd_deg: float = 1.5
    still_accel_sd_mg: float = 60.0
    still_ole_sd_deg: float = 2.0
    still_table_sd_mg: float = 15.0
    table_norm_mg: float = 20.0


@dataclass(frozen=True)
class HoldData:
    hold: PoseHold
    n: np.ndarray
    count_mean: np.ndarray
    count_sd: np.ndarray
    accel_mean_g: np.ndarray
    accel_sd_g: np.ndarray


def hold_label(i: int, h: PoseHold) -> str:
    return f"hold {i + 1} ({h.pose}, {h.t_start:g}-{h.t_end:g} s)"


def unread_gesture_warning(data: list[HoldData], pose_sd_deg: float) -> str:
    """The warning for goniometer gestures without their reading ('' if there are none)."""
    unread = [
        hold_label(i, d.hold)
        for i, d in enumerate(data)
        if (j := POSES[d.hold.pose].read_joint) is not None
        and POSES[d.hold.pose].ole_joint is None
        and j not in d.hold.goniometer_deg
    ]
    if not unread:
        return ""
    return (
        f"{len(unread)} goniometer gesture hold(s) without a reading of their joint, nominal "
        f"angle trusted to {pose_sd_deg:g}° instead: " + ", ".join(unread)
    )


def ole_report(
    joint: str,
    sensor: OleSensor,
    resid: np.ndarray,
    idx: list[int],
    holds: tuple[PoseHold, ...],
    note: str,
    lim: QualityLimits,
) -> OleFitReport:
    r, worst = rms(resid), float(np.max(np.abs(resid)))
    warn = [note] if note else []
    if r > lim.ole_rms_deg:
        warn.append(f"RMS residual {r:.2f}° > {lim.ole_rms_deg:g}°")
    for i, e in zip(idx, resid, strict=True):
        if abs(e) > lim.ole_hold_deg:
            warn.append(f"{hold_label(i, holds[i])}: residual {e:+.1f}°: wrong pose or reading?")
    a = sensor.table.alpha_c if sensor.table is not None else np.zeros(2)
    rng = (math.degrees(a[0]), math.degrees(a[-1]))
    ok = r <= lim.ole_rms_deg and worst <= lim.ole_hold_deg
    return OleFitReport(
        joint, len(idx), rng, sensor.radius_m, sensor.zero_count, tuple(resid.tolist()), r,
        worst, ok, tuple(warn),
    )  # fmt: skip


def _t3(x: np.ndarray) -> tuple[float, float, float]:
    return (float(x[0]), float(x[1]), float(x[2]))


def accel_report(
    frame: str,
    cal: AccelCalibration,
    norm_mg: np.ndarray,
    dir_deg: np.ndarray,
    bias_sd_mg: np.ndarray,
    mount_sd_deg: np.ndarray,
    lim: QualityLimits,
) -> AccelFitReport:
    rn, rd = rms(norm_mg), rms(dir_deg)
    checks = [
        (rn > lim.accel_norm_rms_mg, f"RMS |f|-1g {rn:.1f} mg > {lim.accel_norm_rms_mg:g} mg"),
        (rd > lim.accel_dir_rms_deg, f"RMS direction {rd:.1f}° > {lim.accel_dir_rms_deg:g}°"),
        (
            np.max(bias_sd_mg) > lim.bias_sd_mg,
            f"bias poorly determined (SD up to {np.max(bias_sd_mg):.1f} mg)",
        ),
        (
            np.max(mount_sd_deg) > lim.mounting_sd_deg,
            f"mounting poorly determined (SD up to {np.max(mount_sd_deg):.2f}°)",
        ),
    ]
    warn = [msg for bad, msg in checks if bad]
    rot = Rotation.from_matrix(cal.R_model_sensor).as_rotvec(degrees=True)
    return AccelFitReport(
        frame, int(norm_mg.size), _t3(cal.errors.bias_g), _t3(cal.errors.scale), _t3(rot), rn,
        rd, float(np.max(dir_deg)), _t3(bias_sd_mg), _t3(mount_sd_deg), not warn, tuple(warn),
    )  # fmt: skip


def hold_report(
    i: int, d: HoldData, dir_deg: np.ndarray, adjust_deg: float, norm_mg: np.ndarray,
    ole: dict[str, OleSensor], lim: QualityLimits,
) -> HoldReport:  # fmt: skip
    acc = np.max(d.accel_sd_g, axis=1) * 1e3
    per_count = np.array([ole[j].mm_per_count * 1e-3 / ole[j].radius_m for j in OLE_JOINTS])
    ole_sd = np.rad2deg(d.count_sd * per_count)
    where = hold_label(i, d.hold)
    on_body = POSES[d.hold.pose].on_body
    still = lim.still_accel_sd_mg if on_body else lim.still_table_sd_mg
    warn = [
        f"{where}: {f} moved (SD {acc[k]:.0f} mg)"
        for k, f in enumerate(SENSOR_FRAMES)
        if acc[k] > still
    ]
    warn += [
        f"{where}: {j} moved (SD {ole_sd[k]:.1f}°)"
        for k, j in enumerate(OLE_JOINTS)
        if ole_sd[k] > lim.still_ole_sd_deg
    ]
    warn += [
        f"{where}: {f} gravity {dir_deg[k]:.0f}° off the pose's: wrong pose?"
        for k, f in enumerate(SENSOR_FRAMES)
        if dir_deg[k] > lim.hold_dir_deg
    ]
    if not on_body:
        warn += [
            f"{where}: {f} reads |f| - 1 g = {norm_mg[k]:+.0f} mg: not lying still?"
            for k, f in enumerate(SENSOR_FRAMES)
            if abs(norm_mg[k]) > lim.table_norm_mg
        ]
    if adjust_deg > lim.hold_adjust_deg:
        warn.append(f"{where}: fits only {adjust_deg:.0f}° away from the pose: wrong pose?")
    return HoldReport(
        i + 1, d.hold.pose, d.hold.t_start, d.hold.t_end, int(d.n.min()), _t3(acc),
        _t3(ole_sd), _t3(dir_deg), adjust_deg, not warn, tuple(warn),
    )  # fmt: skip
