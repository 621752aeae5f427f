"""The mission's configuration: one small config per phase, and the mission's own.
Times in s (the station's clock unless said), lengths in m, angles in rad."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

APPROACHES = ("visual", "open-loop")
# the visual approach's old name, read for one release with a deprecation line
DEPRECATED_APPROACH = {"servo": "visual"}


def approach_name(name: str) -> str:
    """`name` as the approach is called now ("servo" is "visual", deprecated)."""
    if name in DEPRECATED_APPROACH:
        warnings.warn(
            f"approach {name!r} is now {DEPRECATED_APPROACH[name]!r} ({name!r} goes in pegbot 0.3)",
            DeprecationWarning,
            stacklevel=3,
        )
        return DEPRECATED_APPROACH[name]
    if name not in APPROACHES:
        raise ValueError(f"approach {name!r}: one of {', '.join(APPROACHES)}")
    return name


@dataclass(frozen=True)
class SearchConfig:
    """Driving along until the target is seen."""

    timeout_s: float = 25.0
    control_period_s: float = 0.1  # perception and base control, one step
    # wrist pitch offsets scanned, one per control period: level, down for low holes, up
    # for high ones (beyond +0.3 the forearm's wrist servo enters the view)
    tilts_rad: tuple[float, ...] = (0.0, -0.2, 0.3)


@dataclass(frozen=True)
class AlignConfig:
    """Bringing the car abreast of the hole and holding it still."""

    timeout_s: float = 20.0
    control_period_s: float = 0.1
    settle_s: float = 0.5  # still this long before measuring


@dataclass(frozen=True)
class ReacquireConfig:
    """Looking for a target lost during align or measure, where it was last seen: the car
    held, the camera aimed at it, the wrist's tilts scanned about the aim for `scan_s` (s);
    lost closing in (the visual approach): withdrawn along the tool's axis to the plan's
    standoff, held a quarter of `scan_s`, and approached again. At most `tries` times,
    each logged."""

    tries: int = 3
    scan_s: float = 2.0
    control_period_s: float = 0.1
    tilts_rad: tuple[float, ...] = (0.0, -0.12, 0.12)


@dataclass(frozen=True)
class MeasureConfig:
    """The hole measured over a few frames with the car still."""

    timeout_s: float = 5.0
    frames: int = 5


@dataclass(frozen=True)
class PlanConfig:
    """The verified insertion plan."""

    timeout_s: float = 30.0  # wall-clock
    axis_miss_tol_m: float = 0.006


@dataclass(frozen=True)
class VisualApproachConfig:
    """The visual approach: closing the loop on the camera from the standoff."""

    mode: str = "pbvs"  # or "ibvs"
    timeout_s: float = 8.0
    lost_frames: int = 5  # consecutive frames without the target: back off and report
    settled_frames: int = 3
    stall_frames: int = 8  # no better frame for this long: settle on the best one seen
    final_standoff_m: float = 0.004  # the loop closes in to here; the rest is open-loop
    closing_speed_m_s: float = 0.05
    closing_score: float = 3.0  # start closing in once within this many times every tolerance
    resolution_factor: float = 1.3  # settle on the best frame if it is this near the tolerances
    # the car's tracks take the sideways miss the yaw's counts leave (one count moves the
    # tip some 2 mm): once closing in, the yaw holds and the car is nudged, a frame at a time
    base_nudge: bool = True
    nudge_tol_m: float = 0.0003  # sideways miss at the insertion's depth left to the car
    nudge_settle_frames: int = 4  # frames after a nudge before the next (the car coasts)
    max_nudges: int = 12


@dataclass(frozen=True)
class MissionConfig:
    """The phases' configs and what the mission itself decides: the final approach
    ("visual": close the loop on the camera from the standoff; "open-loop"), the detector's
    confidence a sighting needs, how often it realigns, how far it backs off (m)."""

    search: SearchConfig = field(default_factory=SearchConfig)
    align: AlignConfig = field(default_factory=AlignConfig)
    measure: MeasureConfig = field(default_factory=MeasureConfig)
    reacquire: ReacquireConfig = field(default_factory=ReacquireConfig)
    plan: PlanConfig = field(default_factory=PlanConfig)
    visual: VisualApproachConfig = field(default_factory=VisualApproachConfig)
    approach: str = "visual"
    min_confidence: float = 0.5
    max_realigns: int = 2
    back_off_m: float = 0.03

    def __post_init__(self):
        object.__setattr__(self, "approach", approach_name(self.approach))
