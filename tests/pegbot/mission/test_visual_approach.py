"""The visual approach in the simulated mission."""

import numpy as np
import pytest

from pegbot.evaluation import EvalSpec, draw_scenario
from pegbot.mission import Mission, MissionConfig
from pegbot.models.scenario import Scenario, TargetPlacement
from pegbot.planning.planner import VerifiedPlanner
from pegbot.robot_io.sim.judge import SimJudge
from pegbot.robot_io.sim.simulated import SimulatedStation
from pegbot.runlog import RunLog
from pegbot.runs.sim_run import run_sim_mission

JOINT_OFFSET_MAX_RAD = 0.035  # 2 deg
CAMERA_OFFSET_MAX_M = 0.003


def kind_spec(episodes, seed):
    """The sweep whose seeded episodes these tests chose, in the kind world: they test the
    approach's law, not the room (the default classroom is the eval's)."""
    return EvalSpec(episodes, seed, Scenario(), JOINT_OFFSET_MAX_RAD, CAMERA_OFFSET_MAX_M, world="kind")


@pytest.fixture(scope="module")
def planner(params):
    return VerifiedPlanner(params)


class BlindAfterApproach(SimulatedStation):
    """The camera goes blank once the arm is at the standoff (the target 'leaves the view')."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.blind = False
        self.commands = []

    def read_frame(self):
        frame = super().read_frame()
        if self.blind:
            frame.color = np.full_like(frame.color, 170)
        return frame

    def command_counts(self, counts):
        super().command_counts(counts)
        self.commands.append(self.servo_echo_of(self.command_echo().raw))

    def servo_echo_of(self, counts):
        """The angles (rad) the counts stand for, as the host reckons them."""
        return self.world.servos.codec.decode(counts)


class BlindWhenTheApproachStarts(RunLog):
    """The run log, which blinds the station's camera as the visual approach's phase starts."""

    def __init__(self, station):
        super().__init__()
        self.station = station

    def write(self, event: str, **fields) -> dict:
        if event == "phase_start" and fields.get("phase") == "visual":
            self.station.blind = True
        return super().write(event, **fields)


@pytest.mark.slow
def test_target_lost_mid_approach_backs_off_and_reports(params, planner):
    scenario = Scenario(target=TargetPlacement(x=0.4, lateral=0.25, height=0.16))
    station = BlindAfterApproach(params, scenario)
    mission = Mission(station, params, BlindWhenTheApproachStarts(station), MissionConfig(), planner)
    result = mission.run()
    assert not result.success and result.reason == "target lost during the final approach"
    tip = SimJudge(station).tool_tip_in_H()
    assert tip[2] < -0.02  # backed off: the tip is well out of the hole
    np.testing.assert_allclose(station.commands[-1], params.home_q, atol=0.02)
    names = [p["name"] for p in result.phases]
    assert "visual" in names and names.count("insert") == 0


class BlindForTheFirstApproach(RunLog):
    """The run log, which blinds the station's camera as the first visual approach starts
    and gives it back as the mission withdraws to look again."""

    def __init__(self, station):
        super().__init__()
        self.station = station
        self.looked_again = False

    def write(self, event: str, **fields) -> dict:
        if event == "phase_start" and fields.get("phase") == "reacquire":
            self.station.blind, self.looked_again = False, True
        elif event == "phase_start" and fields.get("phase") == "visual" and not self.looked_again:
            self.station.blind = True
        return super().write(event, **fields)


@pytest.mark.slow
def test_a_target_lost_closing_in_is_found_again_from_the_standoff(params, planner):
    scenario = Scenario(target=TargetPlacement(x=0.4, lateral=0.25, height=0.16))
    station = BlindAfterApproach(params, scenario)
    mission = Mission(station, params, BlindForTheFirstApproach(station), MissionConfig(), planner)
    result = mission.run()
    names = [p["name"] for p in result.phases]
    assert result.success, result.reason
    assert names.count("visual") == 2 and names.index("reacquire") > names.index("visual")
    assert names.count("insert") == 1


@pytest.mark.slow
def test_the_visual_approach_commands_stay_within_the_joint_limits(params, planner):
    scenario = draw_scenario(kind_spec(1, 11), 0)
    station = BlindAfterApproach(params, scenario)
    result = Mission(station, params, RunLog(), MissionConfig(approach="visual"), planner).run()
    q = np.array(station.commands)
    assert np.all(q >= params.limits.lower - 1e-9) and np.all(q <= params.limits.upper + 1e-9)
    assert result.reason != "target lost during the final approach"


@pytest.mark.slow
def test_the_visual_approach_succeeds_where_look_then_move_fails(params, planner):
    """Seeded scenarios with 2 deg joint offsets and 3 mm camera offsets (episodes of
    `pegbot eval --seed 0 --joint-offset-max 0.035 --camera-offset-max 0.003`)."""
    spec = kind_spec(16, 0)
    open_fail, servo_ok = 0, 0
    for i in SEEDED_EPISODES:
        scenario = draw_scenario(spec, i)
        ol = run_sim_mission(params, scenario, planner=planner, config=MissionConfig(approach="open-loop"))
        vs = run_sim_mission(params, scenario, planner=planner, config=MissionConfig(approach="visual"))
        open_fail += not ol.success
        servo_ok += vs.success and not ol.success
    assert open_fail == len(SEEDED_EPISODES)
    assert servo_ok == len(SEEDED_EPISODES)


SEEDED_EPISODES = (4, 7)


SIDEWAYS_AT_DEPTH_TOL_M = 4e-4  # the nudges' tolerance (0.3 mm) and the servos' settling


@pytest.mark.slow
@pytest.mark.parametrize("episode", [0, 4])
def test_the_car_takes_the_sideways_miss_the_yaws_counts_leave(params, planner, episode):
    """Episodes of `pegbot eval --seed 0 --joint-offset-max 0.035 --camera-offset-max 0.003`
    where the yaw's count left the hole's axis beside the tool: the car is nudged until the
    miss is within tolerance, and the judge finds the peg that near the axis, sideways, at
    full depth."""
    scenario = draw_scenario(kind_spec(16, 0), episode)
    station = SimulatedStation(params, scenario)
    judge = SimJudge(station)
    tips, log, config = [], RunLog(), MissionConfig()
    result = Mission(
        station, params, log, config, planner, on_insert_depth=lambda vp: tips.append(judge.tool_tip_in_H())
    ).run()
    assert result.success, result.reason
    servo = [r for r in log.records if r["event"] == "phase_end" and r["phase"] == "visual"][-1]
    assert len(servo["nudges"]) >= 1
    assert all(abs(n["seen_m"]) > 0 for n in servo["nudges"])  # each nudge moved the car
    assert abs(servo["sideways_miss_m"]) <= config.visual.nudge_tol_m
    assert abs(tips[0][0]) <= SIDEWAYS_AT_DEPTH_TOL_M  # x_H: across the axis, horizontally
