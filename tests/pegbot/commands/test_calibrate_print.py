"""`pegbot calibrate print`: how large the ChArUco board came out of the printer, from one
depth view or a ruler's figure, written as the board file `calibrate arm --board` reads."""

import json

import pytest

from pegbot.models.charuco import load_charuco
from tests.conftest import run_pegbot

SCALE_TOL = 0.003  # the depth view's scale against the print's (a 3% "fit to page" is 10 times it)


@pytest.mark.slow
def test_one_depth_view_measures_the_boards_print(tmp_path):
    printed = 0.97  # a printer's "fit to page"
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(f"[print]\ncharuco_scale = {printed}\n")
    out = tmp_path / "board.toml"
    r = run_pegbot("calibrate", "print", "--sim", "--scenario", scenario, "--out", out, "--json", timeout=600)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["measured_by"] == "depth" and data["corners"] >= 12
    assert abs(data["scale"] - printed) < SCALE_TOL
    nominal, measured = load_charuco(), load_charuco(out)
    assert measured.square_m == pytest.approx(nominal.square_m * data["scale"], rel=1e-12)
    assert measured.marker_m == pytest.approx(nominal.marker_m * data["scale"], rel=1e-12)
    assert (measured.squares_x, measured.dictionary) == (nominal.squares_x, nominal.dictionary)


def test_a_rulers_figure_is_the_print_and_a_wrong_one_is_refused(tmp_path):
    out = tmp_path / "board.toml"
    r = run_pegbot("calibrate", "print", "--square-mm", 19.4, "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["scale"] == pytest.approx(0.97)
    assert load_charuco(out).square_m == pytest.approx(0.0194)
    for args, says in (
        (("--square-mm", 5), "outside 0.8-1.2"),
        (("--square-mm", 19.4, "--sim"), "ruler's figure"),
    ):
        r = run_pegbot("calibrate", "print", *args, "--out", tmp_path / "x.toml")
        assert r.returncode == 2 and says in r.stderr and r.stderr.count("\n") == 1, r.stderr
        assert not (tmp_path / "x.toml").exists()


def test_the_charuco_print_scale_is_a_scenario_key_that_round_trips(tmp_path):
    from dataclasses import replace

    from pegbot.models.printing import PrintSpec
    from pegbot.models.scenario import Scenario, load_scenario, scenario_to_toml

    s = replace(Scenario(), printed=replace(PrintSpec.fit_to_page(), charuco_scale=0.95))
    (tmp_path / "s.toml").write_text(scenario_to_toml(s))
    assert replace(load_scenario(tmp_path / "s.toml"), file=None) == s
    with pytest.raises(ValueError):
        PrintSpec(charuco_scale=0.5)


@pytest.mark.slow
def test_one_depth_view_measures_the_rings_print(tmp_path):
    """The target abreast of the arm, printed at 96%: the rings' edges carried onto the
    board's plane give the scale; the file keeps the drilled hole as drawn."""
    from pegbot.models.board import load_board

    scenario = tmp_path / "scenario.toml"
    scenario.write_text("[print]\nscale = 0.96\n")
    out = tmp_path / "rings.toml"
    r = run_pegbot(
        "calibrate", "print", "--target", "--sim", "--scenario", scenario, "--out", out, "--json", timeout=600
    )
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert abs(data["scale"] - 0.96) < SCALE_TOL and data["edges"] == 6
    nominal, measured = load_board(), load_board(out)
    assert measured.hole_radius_m == nominal.hole_radius_m
    assert measured.ring_centre_radii_m == pytest.approx(
        [x * data["scale"] for x in nominal.ring_centre_radii_m]
    )
    r = run_pegbot("calibrate", "print", "--target", "--outer-mm", 49.0, "--out", out, "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["scale"] == pytest.approx(1.0)
