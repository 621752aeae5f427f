"""The room around the robot: its lights, and the print's gloss.

A light is a ceiling lamp (a spot light at `position_m` in W, pointing down, its cone
`cone_deg` wide), a window (a directional light along `direction`, in W: daylight through
a window is near parallel) or, in the kind world only, a headlamp along the camera's view
("camera": `direction` in C), under which no shadow falls where the camera looks. Its
colour is a black body's at `kelvin` (2700 K: a warm bulb, 6500 K: overcast daylight;
None: white), its `intensity` Drake's (1 = a light of unit strength along the normal).
Units: m, K, degrees only in `cone_deg` (Drake's LightParameter takes degrees there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

LIGHT_KINDS = ("ceiling", "window", "camera")
KELVIN_RANGE = (1000.0, 40000.0)  # where the colour fit below holds
ROOM_KELVIN = (2700.0, 6500.0)  # a warm bulb to overcast daylight: the range a room draws
FILL_DIRECTION = (0.0, -0.5, -1.0)  # the room's fill light: 63 degrees below level, towards the board


def kelvin_rgb(kelvin: float) -> tuple[float, float, float]:
    """A black body's colour at `kelvin` (K) as linear RGB, its largest channel 1: Tanner
    Helland's fit to Mitchell Charity's black-body table (sRGB, 1000-40000 K), within a
    few grey levels of it over the range."""
    if not KELVIN_RANGE[0] <= kelvin <= KELVIN_RANGE[1]:
        raise ValueError(f"colour temperature {kelvin:g} K outside {KELVIN_RANGE[0]:g}-{KELVIN_RANGE[1]:g} K")
    t = kelvin / 100.0
    if t <= 66:
        r = 255.0
        g = 99.4708025861 * math.log(t) - 161.1195681661
        b = 0.0 if t <= 19 else 138.5177312231 * math.log(t - 10) - 305.0447927307
    else:
        r = 329.698727446 * (t - 60) ** -0.1332047592
        g = 288.1221695283 * (t - 60) ** -0.0755148492
        b = 255.0
    rgb = np.clip([r, g, b], 0.0, 255.0) / 255.0
    return tuple(float(x) for x in rgb / rgb.max())


@dataclass(frozen=True)
class Light:
    """One light of the room (see the module's docstring): kind "ceiling" (position_m, m in
    W, pointing straight down, cone_deg wide) or "window" (direction, in W, the way the
    light travels); intensity (Drake's, >= 0) and colour temperature kelvin (K)."""

    kind: str = "ceiling"
    position_m: tuple[float, float, float] = (0.8, 0.5, 2.4)
    direction: tuple[float, float, float] = (0.0, 0.0, -1.0)
    intensity: float = 1.0
    kelvin: float | None = 4000.0
    cone_deg: float = 75.0

    def __post_init__(self):
        if self.kind not in LIGHT_KINDS:
            raise ValueError(f"light kind {self.kind!r}: one of {', '.join(LIGHT_KINDS)}")
        if self.intensity < 0:
            raise ValueError(f"light intensity {self.intensity:g} must be >= 0")
        if np.linalg.norm(self.direction) < 1e-9:
            raise ValueError(f"light direction {list(self.direction)} has no length")
        if self.kelvin is not None:
            kelvin_rgb(self.kelvin)

    def rgb(self) -> tuple[float, float, float]:
        """The light's colour (linear RGB, its largest channel 1)."""
        return (1.0, 1.0, 1.0) if self.kelvin is None else kelvin_rgb(self.kelvin)

    def to_json(self) -> dict:
        return {
            "kind": self.kind,
            "position_m": list(self.position_m),
            "direction": list(self.direction),
            "intensity": self.intensity,
            "kelvin": self.kelvin,
            "cone_deg": self.cone_deg,
        }


def kind_lights() -> tuple[Light, ...]:
    """The kind world's: a white headlamp along the camera's view and a white light from
    above, both directional: no shadow where the camera looks."""
    return (
        Light("camera", direction=(0.0, 0.0, 1.0), intensity=0.6, kelvin=None),
        Light("window", direction=(0.3, -0.2, -1.0), intensity=0.5, kelvin=None),
    )


def classroom_lights() -> tuple[Light, ...]:
    """A classroom's: two ceiling panels at 2.4 m, one over the path and one beyond the
    board (4000 K), and a window behind the path, its daylight 30 degrees below level
    (5500 K)."""
    return (
        Light("ceiling", (0.7, 0.6, 2.4), intensity=1.6, kelvin=4000.0),
        Light("ceiling", (1.4, -1.2, 2.4), intensity=1.2, kelvin=4000.0),
        Light("window", direction=(0.25, -0.83, -0.5), intensity=0.45, kelvin=5500.0),
    )


@dataclass(frozen=True)
class Room:
    """The room's lights, whether they cast shadows (where the renderer can), and the
    print's gloss: the peak (grey levels over 255, at nominal exposure) and the angular
    width (rad) of the lights' mirror highlight on the board; gloss 0 is matte paper. The
    default is the kind world (`kind_lights`, no shadows, matte); `classroom()` a room's."""

    lights: tuple[Light, ...] = field(default_factory=kind_lights)
    shadows: bool = False
    gloss: float = 0.0
    gloss_width_rad: float = 0.06
    ambient: float = 0.0

    @classmethod
    def classroom(cls) -> Room:
        """A classroom: `classroom_lights`, shadows, a print of some gloss, the light its
        walls and ceiling throw back."""
        return cls(classroom_lights(), True, 0.35, ambient=0.3)

    def fill_lights(self) -> tuple[Light, ...]:
        """The light the room's walls and ceiling throw back (Drake's engines have no
        ambient term: a face no lamp reaches would be black), as one directional light of
        the lamps' mean colour, steeply down towards the board (FILL_DIRECTION): the board's
        face gets about `ambient` of it, and the hard shadow Drake casts of it (soft light
        casts none) falls some twice the arm's distance from the board below the arm, off
        the target."""
        if self.ambient <= 0:
            return ()
        kelvins = [light.kelvin for light in self.lights if light.kelvin is not None]
        kelvin = float(np.mean(kelvins)) if kelvins else None
        d = np.asarray(FILL_DIRECTION) / np.linalg.norm(FILL_DIRECTION)
        return (
            Light("window", direction=FILL_DIRECTION, intensity=float(self.ambient / -d[1]), kelvin=kelvin),
        )

    def __post_init__(self):
        if not self.lights:
            raise ValueError("a room needs at least one light")
        if not 0.0 <= self.gloss <= 2.0:
            raise ValueError(f"gloss {self.gloss:g} must be within 0-2")
        if self.gloss_width_rad <= 0:
            raise ValueError(f"gloss_width_rad {self.gloss_width_rad:g} must be > 0")
        if not 0.0 <= self.ambient <= 1.0:
            raise ValueError(f"ambient {self.ambient:g} must be within 0-1")

    def to_json(self) -> dict:
        return {
            "lights": [light.to_json() for light in self.lights],
            "shadows": self.shadows,
            "gloss": self.gloss,
            "gloss_width_rad": self.gloss_width_rad,
            "ambient": self.ambient,
        }


def draw_room(rng: np.random.Generator, x_board_m: float) -> Room:
    """A room drawn as a sweep's episode has it: one to three lights, each a ceiling lamp
    (2.2-2.8 m up, within 1.2 m of the board along the path, -1.5-1.0 m across) or, one
    time in three, a window (daylight 15-45 degrees below level, from behind the path or
    its ends), at 2700-6500 K; gloss 0-0.6 (matte to glossy paper); the light thrown back
    0.2-0.45."""
    lights = []
    for _ in range(int(rng.integers(1, 4))):
        kelvin = float(rng.uniform(*ROOM_KELVIN))
        if rng.uniform() < 1 / 3:
            elevation = math.radians(rng.uniform(15, 45))
            azimuth = rng.uniform(-0.6, 0.6)  # about -y: from behind the path, to its ends
            d = (
                math.sin(azimuth) * math.cos(elevation),
                -math.cos(azimuth) * math.cos(elevation),
                -math.sin(elevation),
            )
            lights.append(Light("window", direction=d, intensity=float(rng.uniform(0.3, 0.7)), kelvin=kelvin))
        else:
            p = (x_board_m + rng.uniform(-1.2, 1.2), rng.uniform(-1.5, 1.0), rng.uniform(2.2, 2.8))
            lights.append(Light("ceiling", p, intensity=float(rng.uniform(1.0, 2.4)), kelvin=kelvin))
    return Room(tuple(lights), True, float(rng.uniform(0.0, 0.6)), ambient=float(rng.uniform(0.2, 0.45)))


__all__ = ["LIGHT_KINDS", "Light", "Room", "classroom_lights", "draw_room", "kelvin_rgb", "kind_lights"]
