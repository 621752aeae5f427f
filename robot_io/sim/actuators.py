"""Position servos, track motors and an omniwheel base as Drake systems, for the simulated
station.

ServoBank: joint angle commands (rad) -> clamped to the joint limits -> whole PCA9685
counts through the servo codec, at the servo frame rate (50 Hz) -> the angle those counts
stand for, reached by a setpoint that moves at the servo's speed and ignores changes inside
its dead band; the horn sits within the gears' backlash (a play of `backlash_rad`) of the
setpoint: against the side that gravity presses it to (the holding torque of the arm as it
stands, from the arm's own MultibodyPlant), and, where gravity does not load the joint (the
yaw), wherever the setpoint's last move left it: the same command then lands differently
from either side. The board's oscillator may run fast by `oscillator_scale`: every pulse, and so
every angle the servo reaches, is that of counts / scale. Its output is the desired state
of the plant's PD-controlled joint actuators (torque saturated at the stall torque there).

TrackMotors: a speed command (m/s) -> clamped, dead zone, first-order lag (a shorter one
when the drive is cut: the tracks' friction stops the car) -> the tracks,
which lose `slip` of their travel and turn the car's heading by `heading_drift_rad_per_m`
per metre -> the desired state (x, y, heading) of the car's planar joints.

OmniBase: a twist (vx, vy, wz) in the base's frame -> each omniwheel's rim speed, clamped,
in its servo's speed units, 0 in its dead band, lagged -> the rollers' slip -> the base's
twist -> the desired state of the same planar joints.

ServoBank serves bus servos too: their codec's counts are encoder steps, sent at the bus's
command rate a write's latency after each frame.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from pegbot.models import RobotParams
from pegbot.models.plant import build_arm_plant
from pegbot.models.servo_codec import ServoCodec

SERVO_UPDATE_S = 2e-3


class ServoBank(LeafSystem):
    """Four position servos (hobby servos on a PCA9685, or bus servos: the codec's counts).
    Inputs: servo_counts (4, counts in joint order). Outputs:
    desired_state (8: q, v of the true joints, i.e. with the calibration error added),
    servo_command_echo (4, rad: the angles the commanded counts stand for, as the host
    reckons them). `params` is the host's
    model (its calibration included); `params.as_built` is the robot the counts drive."""

    def __init__(
        self,
        params: RobotParams,
        q0: np.ndarray,
        joint_offsets=(0.0, 0.0, 0.0, 0.0),
        backlash_rad: float = 0.0,
        oscillator_scale: float = 1.0,
    ):
        super().__init__()
        self.params = params
        self.codec = ServoCodec.from_params(params)
        # the host's model turns commands into counts; the servos as built turn counts into
        # horn angles (they differ when `params` carries a calibration)
        self.built_codec = ServoCodec.from_params(params.as_built)
        self.offsets = np.asarray(joint_offsets, dtype=float)
        self._offsets = self.offsets.tolist()
        self.half_play = 0.5 * float(backlash_rad)
        self.oscillator_scale = float(oscillator_scale)
        self._arm_q = self.DeclareVectorInputPort("arm_q", len(params.joint_names))
        if self.half_play > 0:  # the arm's own model, for the load that presses each horn
            arm = build_arm_plant(params)
            self._arm_plant, self._arm_context = arm.plant, arm.plant.CreateDefaultContext()
        self.speed = params.servo.no_load_speed()
        self._max_step = self.speed * SERVO_UPDATE_S  # rad per update
        self._hold_nm = params.servo.backlash_hold_nm
        self.dead_band_rad = self.codec.dead_band_rad(params.servo)
        q0 = np.asarray(q0, dtype=float)
        echo0, true0 = self.quantise(q0), self.true_angles(q0)
        self._cmd = self.DeclareVectorInputPort("servo_counts", BasicVector(self.codec.encode(q0)))
        tau0 = self.holding_torque(true0 + self.offsets) if self.half_play > 0 else np.zeros(4)
        # state: the servos' own [goal (4) | setpoint (4) | horn (4) | holding torque (4)], and
        # the outputs, kept up to date by the updates (read by the plant every step without
        # a call into Python): the plant's desired state [horn + offsets (4) | horn rate (4)]
        # and the echo (4)
        self._own = self.DeclareDiscreteState(np.concatenate([true0, true0, true0, tau0]))
        self._desired_state = self.DeclareDiscreteState(np.concatenate([true0 + self.offsets, np.zeros(4)]))
        self._echoed = self.DeclareDiscreteState(echo0)
        # a frame's counts reach the servos the link's write latency after the frame's tick
        self.DeclarePeriodicDiscreteUpdateEvent(
            1.0 / self.codec.frame_hz, self.codec.write_latency_s, self._frame
        )
        self.DeclarePeriodicDiscreteUpdateEvent(SERVO_UPDATE_S, 0.0, self._move)
        self.DeclareStateOutputPort("desired_state", self._desired_state)
        self.DeclareStateOutputPort("servo_command_echo", self._echoed)

    def quantise(self, q: np.ndarray) -> np.ndarray:
        """The angles (rad) that the nearest PCA9685 counts of `q` (clamped) stand for."""
        return self.codec.quantise(q)

    def holding_torque(self, q_true: np.ndarray) -> np.ndarray:
        """The torque (N m) each servo applies to hold the arm at rest at `q_true` (rad)."""
        self._arm_plant.SetPositions(self._arm_context, q_true)
        return -self._arm_plant.CalcGravityGeneralizedForces(self._arm_context)

    def true_angles(self, q: np.ndarray) -> np.ndarray:
        """The angles (rad) the servos really go to for command `q` (see _true_of_counts)."""
        return self._true_of_counts(self.codec.encode(q))

    def _true_of_counts(self, counts: np.ndarray) -> np.ndarray:
        """The angles (rad) the servos really go to for PCA9685 `counts`: those of their
        pulses, shortened by the board's oscillator scale, through the servos as built."""
        return self.built_codec.decode(counts / self.oscillator_scale)

    def _frame(self, context, state):
        x = state.get_mutable_vector(self._own).get_mutable_value()
        if self.half_play > 0:  # the load changes slowly: read it once a frame, not every step
            x[12:16] = self.holding_torque(self._arm_q.Eval(context))
        cmd = self._cmd.Eval(context)
        if not np.all(np.isfinite(cmd)):
            return  # a garbled command is ignored: the servos hold
        counts = self.codec.clip_counts(cmd)
        state.get_mutable_vector(self._echoed).SetFromVector(self.codec.decode(counts))
        goal = self._true_of_counts(counts)
        move = np.abs(goal - x[0:4]) > 0.5 * self.dead_band_rad
        x[0:4] = np.where(move, goal, x[0:4])

    def _move(self, context, state):
        # 500 times a simulated second, on Python floats: numpy's per-call overhead on four
        # elements cost more than the arithmetic (same IEEE operations, same results)
        x = state.get_mutable_vector(self._own).get_mutable_value()
        goal, setpoint, horn_was, tau = x[0:4].tolist(), x[4:8].tolist(), x[8:12].tolist(), x[12:16].tolist()
        step, play, hold = self._max_step, self.half_play, self._hold_nm
        setpoint = [s + min(max(g - s, -step), step) for g, s in zip(goal, setpoint, strict=True)]
        x[4:8] = setpoint
        horn = setpoint
        if play > 0:
            # a servo pushing its joint forward holds it at the back of the play, and vice versa
            horn = [
                (s - play if t > hold else s + play) if abs(t) > hold else min(max(h, s - play), s + play)
                for s, h, t in zip(setpoint, horn_was, tau, strict=True)
            ]
        desired = state.get_mutable_vector(self._desired_state).get_mutable_value()
        desired[4:8] = [(h - w) / SERVO_UPDATE_S for h, w in zip(horn, horn_was, strict=True)]
        desired[0:4] = [h + o for h, o in zip(horn, self._offsets, strict=True)]
        x[8:12] = horn


class TrackMotors(LeafSystem):
    """Input: base_velocity (1, m/s). Output: desired_state (6: x m, y m, heading rad, and
    their rates) of the car's planar joints."""

    def __init__(
        self, params: RobotParams, x0: float, slip: float = 0.0, heading_drift_rad_per_m: float = 0.0
    ):
        super().__init__()
        self.m = params.motors
        self.keep = 1.0 - float(slip)
        self.drift = float(heading_drift_rad_per_m)
        self._cmd = self.DeclareVectorInputPort("base_velocity", BasicVector([0.0]))
        # state: [x, y, heading, motor speed], and the output it gives (kept by the update):
        # the pose and its rates, the car at rest
        self._own = self.DeclareDiscreteState(np.array([x0, 0.0, 0.0, 0.0]))
        self._desired_state = self.DeclareDiscreteState(np.array([x0, 0.0, 0.0, *self._rates(0.0, 0.0)]))
        self.DeclarePeriodicDiscreteUpdateEvent(SERVO_UPDATE_S, 0.0, self._update)
        self.DeclareStateOutputPort("desired_state", self._desired_state)

    def effective_speed(self, v_cmd: float) -> float:
        """The speed (m/s) the motors settle at for a command: clamped, 0 inside the dead zone."""
        if not math.isfinite(v_cmd):
            return 0.0
        v = min(max(float(v_cmd), -self.m.max_speed_m_s), self.m.max_speed_m_s)
        return 0.0 if abs(v) < self.m.dead_zone_m_s else v

    def _rates(self, speed: float, heading: float) -> list[float]:
        """The pose's rates (m/s, m/s, rad/s) at motor `speed` (m/s) and `heading` (rad)."""
        v = speed * self.keep  # the tracks' travel, slip lost
        return [v * math.cos(heading), v * math.sin(heading), self.drift * abs(v)]

    def _update(self, context, state):
        # 500 times a simulated second, on Python floats (as ServoBank._move)
        x = state.get_mutable_vector(self._own).get_mutable_value()
        px, py, heading, speed = x.tolist()
        target = self.effective_speed(float(self._cmd.Eval(context)[0]))
        tau = self.m.coast_time_constant_s if target == 0.0 else self.m.time_constant_s
        speed += (target - speed) * SERVO_UPDATE_S / tau
        vx, vy, turn = self._rates(speed, heading)
        pose = [px + vx * SERVO_UPDATE_S, py + vy * SERVO_UPDATE_S, heading + turn * SERVO_UPDATE_S]
        x[:] = pose + [speed]
        state.get_mutable_vector(self._desired_state).get_mutable_value()[:] = pose + self._rates(
            speed, pose[2]
        )


class OmniBase(LeafSystem):
    """A holonomic base on omniwheels. Input: base_velocity (3: vx, vy m/s in the base's
    frame, wz rad/s). Each wheel's servo, in velocity mode, is asked the rim speed
    cos(a) vx + sin(a) vy + R wz over the wheel's radius, clamped to its top speed, whole
    units of its speed register, 0 below its dead band; it follows with a first-order lag;
    its rollers lose `slip` of its rim's travel; the base's heading turns by
    `heading_drift_rad_per_m` per metre travelled. Output: desired_state (6: x m, y m,
    heading rad in the world, and their rates) of the base's planar joints."""

    def __init__(
        self, params: RobotParams, x0: float, slip: float = 0.0, heading_drift_rad_per_m: float = 0.0
    ):
        super().__init__()
        o = params.omni
        self.o = o
        a = np.asarray(o.wheel_angles_rad, dtype=float)
        # rim speeds (m/s) of the base's twist, and its inverse
        self.M = np.stack([np.cos(a), np.sin(a), np.full(3, o.base_radius_m)], axis=1)
        self.M_inv = np.linalg.inv(self.M)
        self.keep = 1.0 - float(slip)
        self.drift = float(heading_drift_rad_per_m)
        self._cmd = self.DeclareVectorInputPort("base_velocity", BasicVector([0.0, 0.0, 0.0]))
        # state: [x, y, heading, the wheels' speeds (3, rad/s)] and the output it gives
        self._own = self.DeclareDiscreteState(np.array([x0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        self._desired_state = self.DeclareDiscreteState(np.array([x0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(SERVO_UPDATE_S, 0.0, self._update)
        self.DeclareStateOutputPort("desired_state", self._desired_state)

    def wheel_commands(self, twist) -> np.ndarray:
        """The wheels' speeds (rad/s) their servos settle at for a twist (vx, vy, wz):
        clamped, whole register units, 0 inside the dead band; 0 for a garbled command."""
        twist = np.asarray(twist, dtype=float)
        if not np.all(np.isfinite(twist)):
            return np.zeros(3)
        o = self.o
        w = np.clip(self.M @ twist / o.wheel_radius_m, -o.max_wheel_speed_rad_s, o.max_wheel_speed_rad_s)
        w = np.rint(w / o.wheel_speed_step_rad_s) * o.wheel_speed_step_rad_s
        return np.where(np.abs(w) < o.wheel_dead_band_rad_s, 0.0, w)

    def _rates(self, wheels: np.ndarray, heading: float) -> np.ndarray:
        """The pose's rates in the world (m/s, m/s, rad/s) at the wheels' speeds (rad/s)."""
        vx, vy, wz = self.M_inv @ (wheels * self.o.wheel_radius_m * self.keep)
        c, s = math.cos(heading), math.sin(heading)
        return np.array([c * vx - s * vy, s * vx + c * vy, wz + self.drift * math.hypot(vx, vy)])

    def _update(self, context, state):
        x = state.get_mutable_vector(self._own).get_mutable_value()
        target = self.wheel_commands(self._cmd.Eval(context))
        wheels = x[3:6] + (target - x[3:6]) * (SERVO_UPDATE_S / self.o.wheel_time_constant_s)
        rates = self._rates(wheels, x[2])
        pose = x[0:3] + rates * SERVO_UPDATE_S
        x[0:3], x[3:6] = pose, wheels
        state.get_mutable_vector(self._desired_state).get_mutable_value()[:] = np.concatenate(
            [pose, self._rates(wheels, pose[2])]
        )
