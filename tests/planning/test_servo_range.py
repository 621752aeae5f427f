"""The servos' range inside planning: a plan whose frames need a count the servo's pulse
range cannot give is infeasible (constraint "servo_range", the joint, angle and count
named), and a physically absurd servo calibration is refused when it is loaded."""

import dataclasses
import math

import pytest

from pegbot.models import ParameterError
from pegbot.models.params import calibrated_params
from pegbot.models.servo_codec import ServoCodec
from pegbot.planning.exceptions import InfeasiblePlanError
from pegbot.planning.planner import VerifiedPlanner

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


def test_a_horn_offset_narrows_the_joint_to_what_its_servo_reaches(params):
    """The elbow's horn 6 degrees round: its servo no longer reaches the URDF's lower limit.
    The limits in force end where the servo's 500 us does (the two-point line written out),
    the home pose comes inside, and a plan from there needs no count the servo lacks."""
    shifted = elbow_offset(params, HORN_OFFSET_RAD)
    cal = shifted.calibrations[2]
    (p0, p1), (h0, h1) = cal.pulse_us, cal.horn_angle_rad
    horn_at_min = h0 + (cal.pulse_min_us - p0) * (h1 - h0) / (p1 - p0)
    reach_lo = (horn_at_min - cal.joint_zero_horn_rad) / cal.direction
    assert shifted.servo_narrowed == ("elbow",)
    assert shifted.limits.lower[2] == pytest.approx(reach_lo, abs=1e-12)
    assert reach_lo > params.limits.lower[2]
    assert shifted.urdf_limits.lower[2] == params.limits.lower[2]
    assert shifted.home_q[2] == pytest.approx(reach_lo, abs=1e-12)
    vp = VerifiedPlanner(shifted).plan(DEMO_HOLE_B_M, DEMO_AXIS_B)
    codec = ServoCodec.from_params(shifted)
    assert not codec.range_excess(vp.frames.needed_counts).any()
    assert params.servo_narrowed == ()  # the packaged servos reach exactly the URDF's limits


def test_frames_that_need_a_count_the_servo_lacks_are_infeasible_and_say_why(params):
    """The planner's last check, on frames whose counts would be clamped (a codec that does
    not match the limits): constraint servo_range, the joint, the angle and the count."""
    planner = VerifiedPlanner(params)
    vp = planner.plan(DEMO_HOLE_B_M, DEMO_AXIS_B)
    needed = vp.frames.needed_counts.copy()
    needed[3, 2] = planner.quantizer.codec.count_min[2] - 5.0
    frames = dataclasses.replace(vp.frames, needed_counts=needed)
    with pytest.raises(InfeasiblePlanError) as info:
        planner._check_servo_range(vp.plan, frames)
    e = info.value
    assert e.constraint == "servo_range" and e.joint == "elbow" and e.excess == pytest.approx(4.0)
    assert f"count {needed[3, 2]:.1f}" in str(e) and f"{vp.frames.q_planned[3, 2]:.4f} rad" in str(e)


def test_a_servo_that_reaches_none_of_its_joint_is_refused(params):
    with pytest.raises(ParameterError, match="none of the joint's"):
        elbow_offset(params, 3.5)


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
