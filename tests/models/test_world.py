"""The unkind world's models: the room's lights, the clutter, the print; read from a
scenario file and written back, checked on bad input; drawn per episode."""

import math
import tomllib

import numpy as np
import pytest

from pegbot.models.clutter import Clutter, ClutterItem, draw_clutter, grain_image, page_image
from pegbot.models.exceptions import ParameterError
from pegbot.models.print_mesh import black_rectangles
from pegbot.models.printing import PrintSpec
from pegbot.models.room import Light, Room, draw_room, kelvin_rgb
from pegbot.models.scenario import Scenario, scenario_from_dict, scenario_to_toml

# sRGB of a black body (Mitchell Charity's table, 10-degree CMFs), normalised to its
# largest channel: the fit must stay within this many (of 1) of it
CHARITY = {2700: (1.0, 0.654, 0.341), 4000: (1.0, 0.784, 0.620), 6500: (1.0, 0.976, 0.976)}
COLOUR_TOL = 0.05


@pytest.mark.parametrize("kelvin", sorted(CHARITY))
def test_black_body_colour_matches_the_table(kelvin):
    assert np.allclose(kelvin_rgb(kelvin), CHARITY[kelvin], atol=COLOUR_TOL)


def test_colour_warms_as_the_temperature_falls():
    blues = [kelvin_rgb(k)[2] for k in (2700, 3500, 4500, 5500, 6500)]
    assert all(a < b for a, b in zip(blues, blues[1:], strict=False))


def test_scenario_round_trips_through_toml():
    s = Scenario(
        room=Room((Light("window", direction=(0.1, -0.9, -0.4), intensity=0.5, kelvin=6000.0),), True, 0.2),
        clutter=Clutter(
            (
                ClutterItem("rings2", "board", (0.05, -0.04), 0.01),
                ClutterItem("page", "wall", (1.0, 0.4), 0.07, 3),
            )
        ),
        printed=PrintSpec(0.95, 0.01, 1.2),
    )
    back = scenario_from_dict(tomllib.loads(scenario_to_toml(s)))
    assert back.room == s.room and back.clutter == s.clutter and back.printed == s.printed


def test_kind_world_is_bare_and_flat():
    s = Scenario.kind()
    assert not s.clutter.items and not s.clutter.wall and s.printed == PrintSpec.flat()
    assert not s.room.shadows and s.room.gloss == 0.0 and not s.white_balance
    assert any(light.kind == "camera" for light in s.room.lights)
    back = scenario_from_dict(tomllib.loads(scenario_to_toml(s)))
    assert back == s


def test_the_default_world_is_a_classroom_and_a_file_without_world_keys_gets_it():
    s = Scenario()
    assert s.room.shadows and s.room.gloss > 0 and s.room.ambient > 0 and s.white_balance
    assert not any(light.kind == "camera" for light in s.room.lights)  # no light rides the camera
    assert s.clutter.wall and any(i.surface == "board" for i in s.clutter.items)
    assert s.printed.scale < 1.0 and s.printed.curl_rad > 0
    bare = scenario_from_dict({"target": {"x": 0.6}})
    assert (bare.room, bare.clutter, bare.printed, bare.white_balance) == (
        s.room,
        s.clutter,
        s.printed,
        s.white_balance,
    )
    assert scenario_from_dict(tomllib.loads(scenario_to_toml(s))) == s


@pytest.mark.parametrize(
    "data, key",
    [
        ({"room": {"lights": [{"kind": "lamp"}]}}, "room.lights[0].kind"),
        ({"room": {"lights": [{"kind": "ceiling", "kelvin": 100.0}]}}, "room.lights[0].kind"),
        (
            {"room": {"lights": [{"kind": "ceiling", "position_m": [800, 0, 2400]}]}},
            "room.lights[0].position_m",
        ),
        ({"room": {"lights": {"kind": "ceiling"}}}, "room.lights"),
        ({"room": {"gloss": -1.0}}, "room.gloss"),
        ({"room": {"glos": 0.1}}, "room.glos"),
        (
            {"clutter": {"items": [{"kind": "coin", "position_m": [0, 0], "radius_m": 0.01}]}},
            "clutter.items[0].kind",
        ),
        (
            {"clutter": {"items": [{"kind": "ring", "position_m": [0, 0], "radius_m": 10.0}]}},
            "clutter.items[0].kind",
        ),
        ({"clutter": {"wall_gap_m": 0.0}}, "clutter.wall_gap_m"),
        ({"print": {"scale": 97.0}}, "print.scale"),
        ({"print": {"curl_rad": 1.0}}, "print.scale"),
    ],
)
def test_bad_world_keys_name_the_key(data, key):
    with pytest.raises(ParameterError) as e:
        scenario_from_dict(data)
    assert key in str(e.value)


def test_drawn_rooms_stay_in_their_ranges():
    rng = np.random.default_rng(3)
    for _ in range(200):
        room = draw_room(rng, 1.0)
        assert 1 <= len(room.lights) <= 3 and 0.0 <= room.gloss <= 0.6
        for light in room.lights:
            assert 2700.0 <= light.kelvin <= 6500.0
            if light.kind == "ceiling":
                assert 2.2 <= light.position_m[2] <= 2.8
            else:  # daylight from above the horizon, towards the board (-y)
                d = np.asarray(light.direction) / np.linalg.norm(light.direction)
                assert d[1] < 0 and math.radians(15) - 1e-9 <= -math.asin(d[2]) <= math.radians(45) + 1e-9


def test_drawn_clutter_keeps_clear_of_the_target_and_of_each_other():
    rng = np.random.default_rng(4)
    half, clear = 0.08, 0.0325
    for _ in range(200):
        c = draw_clutter(rng, half, clear, 1.0)
        board = [i for i in c.items if i.surface == "board"]
        for a in board:
            p = np.asarray(a.position_m)
            assert np.hypot(*p) >= clear + a.radius_m
            assert np.all(np.abs(p) + a.radius_m <= half)
            for b in board:
                if a is not b:
                    assert np.hypot(*(p - b.position_m)) >= a.radius_m + b.radius_m
        assert 0.1 <= c.wall_gap_m <= 0.6


def test_page_and_grain_are_two_tone_prints():
    page = page_image(5, 148)
    assert page.shape == (round(148 * math.sqrt(2)), 148) and set(np.unique(page)) <= {0, 255}
    ink = (page == 0).mean()
    assert 0.02 < ink < 0.4  # a page of text, not a blank or a black one
    rects = black_rectangles(page)
    covered = np.zeros(page.shape, bool)
    for c, r, w, h in rects:
        covered[r : r + h, c : c + w] = True
    assert np.array_equal(covered, page == 0)  # the mesh prints exactly the ink
    grain = grain_image((1.0, 0.5))
    assert 0.05 < (grain == 0).mean() < 0.5


def test_print_curl_lifts_the_page_off_the_face():
    p = PrintSpec(1.0, 0.02, 0.3)
    X = p.X_HP(0.025).GetAsMatrix4()
    rim = np.array(
        [[0.025 * math.cos(a), 0.025 * math.sin(a), 0.0, 1.0] for a in np.linspace(0, 2 * math.pi, 73)]
    )
    z = (X @ rim.T)[2]
    assert z.max() <= 1e-12  # nothing behind the face (z_H > 0 is inside the board)
    assert z.min() == pytest.approx(-2 * 0.025 * math.sin(0.02), rel=1e-3)  # the rim sampled every 5 deg


def test_the_rooms_fill_lights_the_face_by_its_ambient_and_shadows_below():
    room = Room.classroom()
    (fill,) = room.fill_lights()
    d = np.asarray(fill.direction) / np.linalg.norm(fill.direction)
    face_normal = np.array([0.0, 1.0, 0.0])  # a board square to the path faces +y
    assert fill.intensity * (-d @ face_normal) == pytest.approx(room.ambient)
    # a point 0.1 m in front of the face casts its shadow this far below itself on the face
    t = 0.1 / -d[1]
    assert -(t * d[2]) >= 0.18  # off the target's print (its outer ring: 24.5 mm)
    assert Room().fill_lights() == ()  # the kind world has none
