"""The visual-servo approach in the simulated mission."""

from collections import Counter

import numpy as np
import pytest

from pegbot.evaluation import EvalSpec, draw_scenario, evaluate, failure_kind, wilson_interval
from pegbot.mission import Mission, MissionConfig
from pegbot.mission.runlog import RunLog
from pegbot.mission.sim_run import run_sim_mission
from pegbot.models.scenario import Scenario, TargetPlacement
from pegbot.planning.verified import VerifiedPlanner
from pegbot.robot_io.sim.judge import SimJudge
from pegbot.robot_io.sim.station import SimulatedStation

JOINT_OFFSET_MAX_RAD = 0.035  # 2 deg
CAMERA_OFFSET_MAX_M = 0.003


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
        self.commands.append(self.servo_echo_of(self.commanded_counts()))

    def servo_echo_of(self, counts):
        """The angles (rad) the counts stand for, as the host reckons them."""
        return self.sim_station.servos.codec.decode(counts)


class BlindWhenTheApproachStarts(RunLog):
    """The run log, which blinds the station's camera as the visual approach's phase starts."""

    def __init__(self, station):
        super().__init__()
        self.station = station

    def write(self, event: str, **fields) -> dict:
        if event == "phase_start" and fields.get("phase") == "servo":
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
    assert "servo" in names and names.count("insert") == 0


@pytest.mark.slow
def test_servo_commands_stay_within_the_joint_limits(params, planner):
    scenario = draw_scenario(EvalSpec(1, 11, Scenario(), JOINT_OFFSET_MAX_RAD, CAMERA_OFFSET_MAX_M), 0)
    station = BlindAfterApproach(params, scenario)
    result = Mission(station, params, RunLog(), MissionConfig(approach="servo"), planner).run()
    q = np.array(station.commands)
    assert np.all(q >= params.limits.lower - 1e-9) and np.all(q <= params.limits.upper + 1e-9)
    assert result.reason != "target lost during the final approach"


@pytest.mark.slow
def test_servo_succeeds_where_look_then_move_fails(params, planner):
    """Seeded scenarios with 2 deg joint offsets and 3 mm camera offsets (episodes of
    `pegbot eval --seed 0 --joint-offset-max 0.035 --camera-offset-max 0.003`)."""
    spec = EvalSpec(16, 0, Scenario(), JOINT_OFFSET_MAX_RAD, CAMERA_OFFSET_MAX_M)
    open_fail, servo_ok = 0, 0
    for i in SEEDED_EPISODES:
        scenario = draw_scenario(spec, i)
        ol = run_sim_mission(params, scenario, planner=planner, config=MissionConfig(approach="open-loop"))
        vs = run_sim_mission(params, scenario, planner=planner, config=MissionConfig(approach="servo"))
        open_fail += not ol.success
        servo_ok += vs.success and not ol.success
    assert open_fail == len(SEEDED_EPISODES)
    assert servo_ok == len(SEEDED_EPISODES)


SEEDED_EPISODES = (4, 7)


def test_wilson_interval():
    lo, hi = wilson_interval(95, 100)
    assert lo == pytest.approx(0.888, abs=1e-3) and hi == pytest.approx(0.978, abs=1e-3)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0


def test_episodes_are_reproducible():
    spec = EvalSpec(3, 42, Scenario(), 0.03, 0.002)
    assert draw_scenario(spec, 1) == draw_scenario(spec, 1)
    assert draw_scenario(spec, 1) != draw_scenario(spec, 2)
    s = draw_scenario(spec, 0)
    assert max(abs(x) for x in s.joint_offsets) <= 0.03 and max(abs(x) for x in s.camera_offset) <= 0.002
    assert 0.22 <= s.target.lateral <= 0.28


@pytest.mark.slow
def test_eval_on_a_local_ray_cluster(tmp_path):
    pytest.importorskip("ray")
    summary = evaluate(EvalSpec(2, 3, Scenario()), workers=2, ray_address=None, progress=False)
    assert summary["episodes"] == 2
    assert set(summary) >= {"successes", "success_rate", "ci95", "failures", "errors_m", "wall_time_s"}


def test_failures_are_counted_by_kind():
    assert failure_kind("lateral error 2.01 mm beyond the 2.0 mm clearance") == failure_kind(
        "lateral error 2.77 mm beyond the 2.0 mm clearance"
    )
    assert failure_kind("collision: board / link4 at t = 8.27 s") == "collision: board / link4 at t = N s"
    assert (
        failure_kind("peg stopped at -0.1 mm of the planned 25 mm")
        == "peg stopped at N mm of the planned N mm"
    )
    assert failure_kind(None) == "unknown"


@pytest.mark.slow
def test_eval_on_the_process_pool():
    summary = evaluate(EvalSpec(2, 3, Scenario()), workers=2, progress=False)
    assert summary["episodes"] == 2 and [e["episode"] for e in summary["episodes_detail"]] == [0, 1]
    assert summary["servo_time_s"] is None or summary["servo_time_s"]["max"] > 0
    assert summary["peak_rss_mb"] > 100.0  # a worker holds Drake, VTK and a station at least


@pytest.mark.slow
def test_no_worker_process_runs_more_than_its_batch():
    """pydrake 1.51 keeps every station a process built: a process ends after its batch."""
    from pegbot.evaluation.pool import run_pool

    results = run_pool(EvalSpec(3, 5, Scenario()), workers=1, progress=False, per_process=2)
    assert [r["episode"] for r in results] == [0, 1, 2]
    by_pid = Counter(r["pid"] for r in results)
    assert sorted(by_pid.values()) == [1, 2], by_pid


def test_batches_cover_every_episode_once_and_feed_every_worker():
    from pegbot.evaluation.pool import batches as make_batches

    for episodes, workers, per in ((200, 2, 8), (2, 2, 8), (7, 3, 2), (1, 4, 8), (200, 2, 50), (201, 2, 50)):
        batches = make_batches(episodes, workers, per)
        assert sorted(i for b in batches for i in b) == list(range(episodes))
        assert max(len(b) for b in batches) <= per
        assert len(batches) >= min(workers, episodes)
    # whole rounds of batches: no worker is left alone with a last batch
    assert [len(b) for b in make_batches(200, 2, 50)] == [50] * 4
    assert len(make_batches(201, 2, 50)) % 2 == 0


def test_an_episode_that_raises_is_a_failure_not_the_end_of_the_sweep(monkeypatch):
    import pegbot.mission.sim_run
    from pegbot.evaluation import run_episode

    def broken(*a, **k):
        raise RuntimeError("the simulator fell over")

    monkeypatch.setattr(pegbot.mission.sim_run, "run_sim_mission", broken)
    r = run_episode(EvalSpec(1, 3, Scenario()), 0)
    assert r["success"] is False and r["reason"] == "error: RuntimeError: the simulator fell over"
    assert "Traceback" in r["traceback"]
    assert failure_kind(r["reason"]) == r["reason"]
