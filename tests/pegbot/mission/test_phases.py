"""Each phase of the mission on the fake station (tests/fakes.py: no simulator, the board
drawn where the scenario puts it): what it finds against the world's truth, how it fails,
and what it sends."""

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from pegbot.exceptions import MissionFailed
from pegbot.mission import AlignConfig, MeasureConfig, MissionConfig, PlanConfig, SearchConfig
from pegbot.mission.config import VisualApproachConfig
from pegbot.mission.context import MissionContext, MissionState
from pegbot.mission.phases import Align, Measure, OpenLoopInsert, Plan, Search, VisualInsert
from pegbot.models.scenario import Scenario, TargetPlacement
from pegbot.planning.base_control import along_path_offset
from pegbot.planning.exceptions import InfeasiblePlanError
from pegbot.planning.kinematics import ArmKinematics
from pegbot.planning.servo_frames import ServoQuantizer
from pegbot.runlog import RunLog
from tests.fakes import FakeStation

HOLE_TOL_M = 0.003  # a sighting's mouth against the truth (synthetic depth, the detector's fit)
MEASURED_TOL_M = 0.002  # the measured hole (median of its sightings) against the truth
AXIS_TOL = 0.05  # the measured axis against the truth (unit vectors)


class NoPlanner:
    """A planner the test fills in: `plan` returns `answer`, or raises it; no Drake."""

    def __init__(self, params, answer=None):
        self.quantizer = ServoQuantizer(params)
        self.answer = answer
        self.asked = []

    def plan(self, p_B, n_B, q, axis_miss_tol_m):
        self.asked.append((p_B, n_B, q, axis_miss_tol_m))
        if isinstance(self.answer, Exception):
            raise self.answer
        return self.answer


def context(station, params, config=None, planner=None, **hooks) -> MissionContext:
    return MissionContext(
        station,
        params,
        RunLog(),
        config or MissionConfig(),
        planner or NoPlanner(params),
        ArmKinematics.from_params(params),
        **hooks,
    )


def truth_B(station: FakeStation) -> tuple[np.ndarray, np.ndarray]:
    """The hole's mouth (m) and axis in B where the car stands now."""
    X_BW = np.linalg.inv(station.X_WB())
    X_WH = station.scenario.X_WH()
    return X_BW[:3, :3] @ X_WH[:3, 3] + X_BW[:3, 3], X_BW[:3, :3] @ X_WH[:3, 2]


def logged(ctx, event, phase):
    return [r for r in ctx.log.records if r["event"] == event and r.get("phase") == phase]


@pytest.fixture
def found(params):
    """A search that found the board: (station, context, state)."""
    station = FakeStation(params)
    ctx = context(station, params)
    state = MissionState()
    Search(SearchConfig()).run(ctx, state)
    return station, ctx, state


def test_the_search_drives_on_until_it_sees_the_hole(found):
    station, ctx, state = found
    p_B, _ = truth_B(station)
    assert station.car_x > station.scenario.car_start_x  # it drove along the path
    assert np.linalg.norm(state.sighting.p_B - p_B) < HOLE_TOL_M
    assert logged(ctx, "phase_end", "search")[0]["found"] is True
    assert station.sent[-1][0] == "counts"  # its last act: the camera aimed at the hole


def test_the_search_gives_up_after_its_timeout_with_the_car_stopped(params):
    station = FakeStation(params, Scenario(target=TargetPlacement(present=False)))
    ctx = context(station, params)
    with pytest.raises(MissionFailed, match="target not found") as e:
        Search(SearchConfig(timeout_s=1.0)).run(ctx, MissionState())
    assert e.value.fields == {"searched_s": 1.0}
    assert station.time() >= 1.0 and ("halt",) in station.sent and station.v == 0.0
    assert logged(ctx, "phase_end", "search")[0]["found"] is False


def test_the_alignment_stops_the_car_abreast_of_the_hole(params, found):
    station, ctx, state = found
    Align(AlignConfig()).run(ctx, state)
    p_B, n_B = truth_B(station)
    assert abs(along_path_offset(p_B, n_B)) < 2 * params.base_control.dead_band_m + HOLE_TOL_M
    assert station.v == 0.0 or abs(station.v) < params.motors.dead_zone_m_s
    assert logged(ctx, "phase_end", "align")[0]["aligned"] is True


def test_the_alignment_reports_a_target_lost_from_view(params, found):
    station, ctx, state = found
    station.blind = True
    with pytest.raises(MissionFailed, match="target lost") as e:
        Align(AlignConfig()).run(ctx, state)
    assert e.value.fields["lost_for_s"] == params.base_control.lost_timeout_s
    assert e.value.fields["reacquire_tries"] == MissionConfig().reacquire.tries
    assert [r["found"] for r in logged(ctx, "phase_end", "reacquire")] == [
        False
    ] * MissionConfig().reacquire.tries
    assert station.sent[-1] == ("halt",)


def test_a_target_lost_during_the_alignment_is_found_again_where_it_was(params, found):
    """The camera goes blind for longer than the controller waits; the reacquire, aimed at
    the last sighting, sees it again and the alignment ends abreast of the hole."""
    station, ctx, state = found
    station.blind = True
    wait, until = station.wait, station.t + params.base_control.lost_timeout_s + 0.5

    def waiting(dt):
        wait(dt)
        station.blind = station.t < until

    station.wait = waiting
    Align(AlignConfig()).run(ctx, state)
    tries = logged(ctx, "phase_end", "reacquire")
    assert tries and tries[-1]["found"] is True
    assert logged(ctx, "phase_end", "align")[-1]["aligned"] is True
    p_B, n_B = truth_B(station)
    assert abs(along_path_offset(p_B, n_B)) < 2 * params.base_control.dead_band_m + HOLE_TOL_M


def test_the_measured_hole_is_the_true_one(found):
    station, ctx, state = found
    Align(AlignConfig()).run(ctx, state)
    Measure(MeasureConfig()).run(ctx, state)
    p_B, n_B = truth_B(station)
    assert np.linalg.norm(state.hole.p_B - p_B) < MEASURED_TOL_M
    assert np.linalg.norm(state.hole.n_B - n_B) < AXIS_TOL
    assert logged(ctx, "phase_end", "measure")[0]["spread_m"] < MEASURED_TOL_M


def test_measuring_a_hole_out_of_view_fails_with_the_frames_seen(found):
    station, ctx, state = found
    station.blind = True
    with pytest.raises(MissionFailed, match="target lost") as e:
        Measure(MeasureConfig(timeout_s=0.5, frames=3)).run(ctx, state)
    # looked for again where it was last seen, each try logged, before giving up
    assert e.value.fields == {"frames": 0, "reacquire_tries": 3}
    tries = [p for p in ctx.phases if p["name"] == "reacquire"]
    assert len(tries) == 3 and all(p["t_end"] is not None for p in tries)
    assert station.v == 0.0


def test_the_plan_phase_asks_for_the_measured_hole_from_where_the_arm_is(params):
    station = FakeStation(params)
    planned = SimpleNamespace(plan=SimpleNamespace(duration=1.5, branch="front"))
    planner = NoPlanner(params, planned)
    ctx = context(station, params, planner=planner)
    hole = SimpleNamespace(p_B=np.array([0.0, -0.25, 0.06]), n_B=np.array([0.0, -1.0, 0.0]))
    state = MissionState(hole=hole)
    Plan(PlanConfig(axis_miss_tol_m=0.004)).run(ctx, state)
    assert state.plan is planned
    p_B, n_B, q, tol = planner.asked[0]
    assert p_B is hole.p_B and n_B is hole.n_B and tol == 0.004
    np.testing.assert_array_equal(q, station.servo_echo())
    assert logged(ctx, "phase_end", "plan")[0]["duration_s"] == 1.5


def test_an_infeasible_plan_fails_the_mission_with_its_constraint(params):
    station = FakeStation(params)
    error = InfeasiblePlanError(
        "the shoulder needs more torque", constraint="torque", phase="insert", excess=0.12
    )
    ctx = context(station, params, planner=NoPlanner(params, error))
    hole = SimpleNamespace(p_B=np.zeros(3), n_B=np.array([0.0, -1.0, 0.0]))
    with pytest.raises(MissionFailed, match="plan infeasible") as e:
        Plan(PlanConfig()).run(ctx, MissionState(hole=hole))
    assert e.value.fields["constraint"] == error.to_json()["constraint"]
    assert logged(ctx, "phase_end", "plan")[0]["feasible"] is False


@dataclass
class _Phase:
    name: str
    t_start: float
    t_end: float

    @property
    def traj(self):
        return SimpleNamespace(duration=self.t_end - self.t_start)


def toy_plan(params, n: int = 40, dt: float = 0.02):
    """A plan of `n` frames `dt` apart (s) about home: approach, insert, dwell, retract."""
    codec = ServoQuantizer(params).codec
    t = np.arange(n) * dt
    q = params.home_q + np.outer(np.sin(np.linspace(0, np.pi, n)), [0.0, 0.05, -0.05, 0.0])
    T = t[-1]
    phases = [
        _Phase("insert", 0.0, 0.4 * T),
        _Phase("dwell", 0.4 * T, 0.6 * T),
        _Phase("retract", 0.6 * T, T),
    ]
    plan = SimpleNamespace(duration=T, phases=phases)
    return SimpleNamespace(plan=plan, frames=SimpleNamespace(t=t, counts=codec.encode(q)))


def test_the_open_loop_insertion_sends_exactly_the_plans_frames(params):
    station = FakeStation(params)
    depths = []
    ctx = context(station, params, on_insert_depth=depths.append)
    vp = toy_plan(params)
    station.sent.clear()
    OpenLoopInsert().run(ctx, MissionState(plan=vp))
    sent = np.array([c for kind, *c in station.sent if kind == "counts"]).reshape(-1, 4)
    np.testing.assert_array_equal(sent, vp.frames.counts)
    assert all(rest == [0.0] for kind, *rest in station.sent if kind == "base")  # the car holds still
    assert [p["name"] for p in ctx.phases] == ["insert", "retract"]
    dwell = vp.plan.phases[1]
    assert ctx.phases[1]["t_start"] == pytest.approx(vp.frames.t[vp.frames.t >= dwell.t_end][0], abs=1e-9)
    assert depths == [vp]  # the deepest point, once


def test_the_visual_approach_backs_off_when_it_loses_the_target(params):
    """Blind for good: each try withdraws along the tool's axis to the plan's standoff and
    approaches again; once the tries are spent, the arm backs off home and the mission says so."""
    station = FakeStation(params)
    ctx = context(station, params)
    vp = toy_plan(params)
    vp.plan.phases.insert(0, _Phase("approach", 0.0, 0.1))
    vp.plan.standoff_m, vp.plan.depth_m = 0.04, 0.02
    station.blind = True
    tries = MissionConfig().reacquire.tries
    with pytest.raises(MissionFailed, match="target lost during the final approach") as e:
        VisualInsert(VisualApproachConfig(lost_frames=3)).run(ctx, MissionState(plan=vp))
    assert e.value.fields == {"frames_lost": 3, "reacquire_tries": tries}
    np.testing.assert_allclose(station.servo_echo(), ServoQuantizer(params).codec.quantise(params.home_q))
    assert [p["name"] for p in ctx.phases] == ["approach", "visual"] + ["reacquire", "visual"] * tries
    ends = logged(ctx, "phase_end", "visual")
    assert all(end["converged"] is False and end["lost"] is True for end in ends) and len(ends) == tries + 1
    starts = logged(ctx, "phase_start", "reacquire")
    assert [r["attempt"] for r in starts] == list(range(1, tries + 1))
    assert all(r["during"] == "visual" for r in starts)
    standoff = vp.frames.counts[np.flatnonzero(vp.frames.t <= 0.1 + 1e-9)[-1]]
    sent = [tuple(c[0]) for kind, *c in station.sent if kind == "counts"]
    assert sent.count(tuple(standoff)) >= 1 + tries  # the standoff once played, then after each loss


class _Arm:
    """A station that only takes servo commands (rad) and tells the time (s)."""

    def __init__(self):
        self.commanded = []

    def command_servos(self, q):
        self.commanded.append(np.array(q, dtype=float))

    def time(self):
        return 0.0


def test_an_aim_the_robots_own_bodies_would_block_is_moved_clear(params, tmp_path):
    """A hole placed where the camera would see it through the forearm (its wrist tilted up
    from the search pose): the aim commands a wrist pitch whose view is clear and holds
    the rings, and logs what it moved clear of."""
    import json

    from pegbot.mission.context import MissionContext
    from pegbot.mission.sighting import Sighting
    from pegbot.planning.search_pose import RING_RADIUS_M
    from pegbot.runlog import RunLog

    ctx = MissionContext.build(_Arm(), params, log=RunLog(tmp_path / "log.jsonl"))
    checker = ctx.planner.verifier.collisions
    q = params.home_q + [0.0, 0.0, 0.0, 0.3]
    X_BC = ctx.kin.fk(q) @ params.camera.X_EC
    p_B = X_BC[:3, :3] @ [0.0, 0.0, 0.25] + X_BC[:3, 3]
    assert checker.view_blockers(q, params.camera.X_EC, p_B, RING_RADIUS_M)
    m = Sighting(p_B, np.array([0.0, -1.0, 0.0]), 0.0, None, None)
    aimed = ctx.aim(m)
    assert np.array_equal(ctx.station.commanded[-1], aimed)
    assert not checker.view_blockers(aimed, params.camera.X_EC, p_B, RING_RADIUS_M)
    assert ctx._rings_in_view(aimed, p_B)
    ctx.log.close()
    events = [json.loads(x) for x in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [e["event"] for e in events if e["event"].startswith("aim_")] == ["aim_cleared"]
