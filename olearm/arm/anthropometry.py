"""Segment lengths of the arm model, from body height or from measurements.

Ratios of body height H are Drillis & Contini (1966) as tabulated by Winter,
*Biomechanics and Motor Control of Human Movement* (4th ed., 2009, Fig. 4.1):
upper arm 0.186 H (glenohumeral centre to elbow), forearm 0.146 H (elbow to wrist),
hand 0.108 H (wrist to fingertip). The glenohumeral centres sit 0.100 H either side
of the mid-line (biacromial breadth 0.259 H less the acromion-to-joint-centre offset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from olearm.errors import OlearmError

__all__ = ["CARRYING_ANGLE_RANGE", "HEIGHT_RATIOS", "SegmentLengths"]

HEIGHT_RATIOS: dict[str, float] = {
    "upper_arm": 0.186,
    "forearm": 0.146,
    "hand": 0.108,
    "shoulder_half_width": 0.100,
}

_PLAUSIBLE_M: dict[str, tuple[float, float]] = {
    "upper_arm": (0.15, 0.50),
    "forearm": (0.12, 0.45),
    "hand": (0.08, 0.30),
    "shoulder_half_width": (0.10, 0.35),
}


CARRYING_ANGLE_RANGE = (math.radians(-15.0), math.radians(35.0))
"""Plausible carrying angles [rad] (cubitus varus to marked valgus)."""


@dataclass(frozen=True)
class SegmentLengths:
    """Lengths of the arm segments, in metres.

    Attributes:
        upper_arm: glenohumeral centre to elbow centre [m].
        forearm: elbow centre to wrist centre [m].
        hand: wrist centre to fingertip [m].
        shoulder_half_width: thorax mid-line to glenohumeral centre [m].
        carrying_angle: the elbow's carrying angle [rad]: the forearm's valgus tilt from
            the humerus at full extension, positive when the forearm deviates laterally
            (typically 0.17-0.26 rad, 10-15°, in adults). A fixed rotation about the
            anterior axis between elbow flexion and pronation; 0 by default.
    """

    upper_arm: float = 0.186 * 1.75
    forearm: float = 0.146 * 1.75
    hand: float = 0.108 * 1.75
    shoulder_half_width: float = 0.100 * 1.75
    carrying_angle: float = 0.0

    def __post_init__(self) -> None:
        for name, (lo, hi) in _PLAUSIBLE_M.items():
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise OlearmError(f"segment length '{name}' must be a finite number, got {value!r}")
            if not lo <= value <= hi:
                raise OlearmError(
                    f"segment length '{name}' = {value:.3f} m is outside the plausible "
                    f"adult range [{lo}, {hi}] m (lengths are in metres, not mm)"
                )
        c = self.carrying_angle
        if not isinstance(c, (int, float)) or not math.isfinite(c):
            raise OlearmError(f"carrying_angle must be a finite number [rad], got {c!r}")
        if not CARRYING_ANGLE_RANGE[0] <= c <= CARRYING_ANGLE_RANGE[1]:
            raise OlearmError(
                f"carrying_angle = {math.degrees(c):.1f}° is outside the plausible range "
                f"[{math.degrees(CARRYING_ANGLE_RANGE[0]):g}, "
                f"{math.degrees(CARRYING_ANGLE_RANGE[1]):g}]° "
                "(SegmentLengths.carrying_angle is in radians)"
            )

    @classmethod
    def from_height(cls, height_m: float) -> SegmentLengths:
        """Segment lengths from body height by the standard ratios.

        Args:
            height_m: standing height [m], 1.2 to 2.3.

        Returns:
            The segment lengths.

        Raises:
            OlearmError: if the height is not plausible (e.g. given in cm).
        """
        if not math.isfinite(height_m) or not 1.2 <= height_m <= 2.3:
            raise OlearmError(f"height_m = {height_m!r} is not a plausible height in metres")
        return cls(**{k: r * height_m for k, r in HEIGHT_RATIOS.items()})

    @classmethod
    def measured(
        cls,
        upper_arm_m: float,
        forearm_m: float,
        *,
        height_m: float | None = None,
        hand_m: float | None = None,
        carrying_angle_deg: float = 0.0,
    ) -> SegmentLengths:
        """Measured upper-arm and forearm lengths; the rest from height (or defaults).

        Args:
            upper_arm_m: measured upper-arm length [m].
            forearm_m: measured forearm length [m].
            height_m: standing height [m], for the hand and shoulder width.
            hand_m: measured hand length [m], overrides the height ratio.
            carrying_angle_deg: measured carrying angle [deg] (goniometer, elbow extended
                and supinated).

        Returns:
            The segment lengths.
        """
        base = cls.from_height(height_m) if height_m is not None else cls()
        return cls(
            upper_arm=upper_arm_m,
            forearm=forearm_m,
            hand=hand_m if hand_m is not None else base.hand,
            shoulder_half_width=base.shoulder_half_width,
            carrying_angle=math.radians(carrying_angle_deg),
        )

    def as_dict(self) -> dict[str, float]:
        """The lengths as a plain dict [m]."""
        return {k: float(getattr(self, k)) for k in _PLAUSIBLE_M}
