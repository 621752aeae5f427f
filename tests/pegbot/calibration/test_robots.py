"""`calibrate_arm` on seeded realistic robots (offsets up to a spline tooth's half, the
camera bracket up to 5 mm and 3 deg off), against each scenario's truth: the issue's goals."""

import numpy as np
import pytest

from pegbot.calibration.procedure import calibrate_arm, sim_calibration_scenario
from pegbot.evaluation import EvalSpec, draw_scenario
from pegbot.models.charuco import load_charuco
from pegbot.robot_io.sim.simulated import SimulatedStation

YAW_TOL_RAD = np.radians(0.5)
PITCH_TOL_RAD = np.radians(0.3)
CAMERA_TOL_M = 1e-3
CAMERA_TOL_RAD = np.radians(0.3)
PLAY_TOL_RAD = 2e-4  # 0.2 mrad; six sweep robots were measured within 0.03 mrad of their play
SPEC = EvalSpec(
    episodes=1000,
    seed=7,
    joint_offset_max_rad=np.radians(7.2),
    camera_offset_max_m=0.005,
    camera_rotation_max_rad=np.radians(3.0),
    world="scenario",  # the robots' flaws drawn, calibrated in the default classroom
)
# the README's 200-robot sweep (`pegbot eval --seed 0` with these offsets); its episodes 1
# and 129 were the worst before the peg's outlying sightings were left out and the print
# was rendered supersampled (0.45 and 0.39 deg on a pitch joint)
SWEEP = EvalSpec(
    episodes=200,
    seed=0,
    joint_offset_max_rad=0.1257,
    camera_offset_max_m=0.005,
    camera_rotation_max_rad=0.0524,
    world="scenario",
)


@pytest.mark.slow
@pytest.mark.parametrize(("spec", "episode"), [(SPEC, 0), (SPEC, 1), (SPEC, 2), (SWEEP, 1), (SWEEP, 129)])
def test_seeded_robots_are_recovered_within_the_goals(params, spec, episode):
    scenario = draw_scenario(spec, episode)  # the robot's flaws drawn too (play, oscillator, ...)
    board = load_charuco()
    station = SimulatedStation(params, sim_calibration_scenario(scenario), charuco=board)
    run = calibrate_arm(station, params, board)
    r = run.result
    assert r.views <= 20 and r.held == {}
    err = np.abs(r.joint_offsets_rad - scenario.joint_offsets)
    assert err[0] < YAW_TOL_RAD and np.all(err[1:] < PITCH_TOL_RAD), np.degrees(err)
    assert np.all(np.abs(r.camera_offset_m - scenario.camera_offset) < CAMERA_TOL_M)
    assert np.all(np.abs(r.camera_rotation_rad - scenario.camera_rotation) < CAMERA_TOL_RAD)
    assert abs(r.oscillator_scale - scenario.flaws.oscillator_scale) < 3 * r.std["oscillator_scale"] + 1e-4
    assert abs(2 * r.half_play_rad - scenario.flaws.servo_backlash_rad) < PLAY_TOL_RAD
    assert run.overlay["servo"]["play_rad"] == max(0.0, 2 * r.half_play_rad)  # the host's model follows


@pytest.mark.slow
def test_a_second_dip_of_the_pegs_mismatch_is_solved_from_and_the_better_fit_kept(params, monkeypatch):
    """The sweep's episode 28 (its wrist 4.24 deg off): the peg's fit jumps between two
    mounts near 7 deg, which leaves a second dip in its mismatch beside the true one, and
    a calibration that took that dip left the wrist 2.95 deg off. Both are solved from;
    given the wrong one first, the solve that fits the views better is still the true one."""
    import pegbot.calibration.procedure as procedure

    found, candidates = [], procedure.wrist_candidates

    def wrong_first(*args):
        out = candidates(*args)
        found.append(len(out))
        return out[::-1]

    monkeypatch.setattr(procedure, "wrist_candidates", wrong_first)
    scenario = draw_scenario(SWEEP, 28)
    board = load_charuco()
    station = SimulatedStation(params, sim_calibration_scenario(scenario), charuco=board)
    r = calibrate_arm(station, params, board).result
    assert found == [2]
    err = np.abs(r.joint_offsets_rad - scenario.joint_offsets)
    assert err[0] < YAW_TOL_RAD and np.all(err[1:] < PITCH_TOL_RAD), np.degrees(err)
    assert np.all(np.abs(r.camera_rotation_rad - scenario.camera_rotation) < CAMERA_TOL_RAD)
