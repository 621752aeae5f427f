"""The task's range in robot.toml ([task]) and the sideways goal of a holonomic base."""

import pytest

from pegbot.models import load_robot_params
from pegbot.models.exceptions import ParameterError
from pegbot.models.robot_folders import load_robot, robot_file
from pegbot.models.scenario import load_scenario
from pegbot.models.task import TASK_HEIGHT_M, TASK_LATERAL_M, TASK_YAW_RAD, TaskSpec


def test_the_packaged_robot_keeps_its_range_and_board(params):
    assert params.task == TaskSpec()
    assert (params.task.lateral_m, params.task.height_m, params.task.yaw_rad) == (
        TASK_LATERAL_M,
        TASK_HEIGHT_M,
        TASK_YAW_RAD,
    )
    s = load_scenario(None, params.task)
    assert (s.target.lateral, s.target.height) == (0.25, 0.15) and s == load_scenario()
    assert params.base_control.hole_distance_m == 0.0


def test_lekiwi_has_its_own_range_and_board():
    p = load_robot("lekiwi")
    assert p.task.lateral_m == (0.32, 0.40) and p.task.height_m == (0.20, 0.26)
    s = load_scenario(None, p.task)
    assert (s.target.lateral, s.target.height) == (p.task.default_lateral_m, p.task.default_height_m)
    assert len(p.task.corners()) == 8 and p.base_control.hole_distance_m == 0.34


def test_a_scenario_file_says_where_its_board_is(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[target]\nheight = 0.22\n")
    s = load_scenario(f, load_robot("lekiwi").task)
    assert (s.target.lateral, s.target.height) == (0.35, 0.22)


@pytest.mark.parametrize(
    "table, key",
    [
        ("[task]\nlateral_m = [0.4, 0.3]\n", "task.lateral_m"),
        ("[task]\nheight_m = [200.0, 260.0]\n", "task.height_m"),
        ("[task]\nyaw_rad = [-2.0, 0.1]\n", "task.yaw_rad"),
        ("[task]\ndefault_lateral_m = 0.9\n", "task.default_lateral_m"),
        ("[task]\nreach = 0.3\n", "task.reach"),
    ],
)
def test_a_bad_task_names_its_key(tmp_path, table, key):
    """LeKiwi's robot.toml with its [task] table replaced by `table`."""
    head, rest = robot_file("lekiwi").read_text().split("[task]\n", 1)
    text = head + table + "\n[base_control]" + rest.split("[base_control]", 1)[1]
    f = tmp_path / "robot.toml"
    f.write_text(text.replace('urdf = "', f'urdf = "{robot_file("lekiwi").parent}/'))
    with pytest.raises(ParameterError) as e:
        load_robot_params(f)
    assert e.value.key == key


def test_tracks_cannot_move_sideways(tmp_path, params):
    text = params.file.read_text().replace("[base_control]\n", "[base_control]\nhole_distance_m = 0.3\n", 1)
    f = tmp_path / "robot.toml"
    f.write_text(text.replace('urdf = "', f'urdf = "{params.file.parent}/'))
    with pytest.raises(ParameterError) as e:
        load_robot_params(f)
    assert e.value.key == "base_control.hole_distance_m" and "sideways" in e.value.reason
