"""The servos' range inside planning: a plan whose frames need a count the servo's pulse
range cannot give is infeasible (constraint "servo_range", the joint, angle and count
named), and a physically absurd servo calibration is refused when it is loaded."""

import math

import pytest

from pegbot.models import ParameterError
from pegbot.models.params import calibrated_params
from pegbot.models.servo_codec import ServoCodec
from pegbot.planning.exceptions import InfeasiblePlanError
from pegbot.planning.planner import VerifiedPlanner
from tests.conftest import run_pegbot

DEMO_HOLE_B_M = (0.0, -0.25, 0.05)
DEMO_AXIS_B = (0.0, -1.0, 0.0)
HORN_OFFSET_RAD = math.radians(6.0)  # the elbow's horn a few degrees round on its spline


def elbow_offset(params, offset_rad):
    zero = params.calibrations[2].joint_zero_horn_rad
    return calibrated_params(params, {"servos": {"elbow": {"joint_zero_horn_rad": zero - offset_rad}}})


def test_the_packaged_robot_plans_inside_every_servos_range(params):
    vp = VerifiedPlanner(params).plan(DEMO_HOLE_B_M, DEMO_AXIS_B)
    codec = ServoCodec.from_params(params)
    assert not codec.range_excess(vp.frames.needed_counts).any()
    assert (vp.frames.counts >= codec.count_min).all() and (vp.frames.counts <= codec.count_max).all()


def test_a_plan_the_servo_cannot_follow_is_infeasible_and_says_why(params):
    shifted = elbow_offset(params, HORN_OFFSET_RAD)
    with pytest.raises(InfeasiblePlanError) as info:
        VerifiedPlanner(shifted).plan(DEMO_HOLE_B_M, DEMO_AXIS_B)
    e = info.value
    assert e.constraint == "servo_range" and e.joint == "elbow" and e.excess > 0
    # independently: the home pose's elbow needs a pulse below the servo's 500 us
    cal = shifted.calibrations[2]
    horn = cal.joint_zero_horn_rad + cal.direction * shifted.home_q[2]
    p0, p1 = cal.pulse_us
    h0, h1 = cal.horn_angle_rad
    pulse = p0 + (horn - h0) * (p1 - p0) / (h1 - h0)
    assert pulse < cal.pulse_min_us - shifted.pca9685.tick_s * 1e6
    assert "-2.9000 rad" in str(e) and "count" in str(e)


def test_plan_on_the_command_line_names_the_servo_range(tmp_path):
    cal = tmp_path / "calibration.toml"
    cal.write_text(f"[servos.elbow]\njoint_zero_horn_rad = {2.9670597283903604 - HORN_OFFSET_RAD}\n")
    r = run_pegbot("plan", "--hole", *map(str, DEMO_HOLE_B_M), "--calibration", cal, "--json")
    assert r.returncode == 3
    import json

    data = json.loads(r.stdout)
    assert data["constraint"] == "servo_range" and data["joint"] == "elbow"


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"joint_zero_horn_rad": 1000.0}, "joint_zero_horn_rad"),
        ({"pulse_us": [-500.0, 99999.0]}, "pulse_us"),
        ({"pulse_min_us": 5.0}, "pulse_min_us"),
        ({"horn_angle_rad": [0.0, 180.0]}, "horn_angle_rad"),
        ({"pulse_us": [1400.0, 1500.0]}, "pulse_us"),  # 32 us/rad: no servo's gain
    ],
)
def test_an_absurd_servo_calibration_is_refused_naming_the_key(params, table, key):
    with pytest.raises(ParameterError, match=f"servos.shoulder.{key}"):
        calibrated_params(params, {"servos": {"shoulder": table}})


def test_each_servos_reach_is_where_its_pulse_range_ends(params):
    """reach_rad against the two-point line written out: the pulses at its ends are the
    range's, and the packaged servos reach exactly the URDF's limits."""
    for j, cal in enumerate(params.calibrations):
        lo, hi = cal.reach_rad()
        (p0, p1), (h0, h1) = cal.pulse_us, cal.horn_angle_rad
        ends = sorted(
            p0 + (cal.joint_zero_horn_rad + cal.direction * q - h0) * (p1 - p0) / (h1 - h0) for q in (lo, hi)
        )
        assert ends == pytest.approx([cal.pulse_min_us, cal.pulse_max_us], abs=1e-9)
        assert (lo, hi) == pytest.approx((params.limits.lower[j], params.limits.upper[j]), abs=1e-9)
