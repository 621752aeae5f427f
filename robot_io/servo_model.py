"""Hobby servos and track motors as Drake systems, for the simulated station.

ServoBank: joint angle commands (rad) -> clamped to the joint limits -> whole PCA9685
counts through the servo codec, at the servo frame rate (50 Hz) -> the angle those counts
stand for, reached by a setpoint that moves at the servo's
speed and ignores changes inside its dead band. Its output is the desired state of the
plant's PD-controlled joint actuators (torque saturated at the stall torque there).

TrackMotors: a speed command (m/s) -> clamped, dead zone, first-order lag -> the desired
state of the car's prismatic joint.
"""

from __future__ import annotations

import numpy as np
from pegbot.models import RobotParams
from pegbot.models.servo_codec import ServoCodec
from pydrake.systems.framework import BasicVector, LeafSystem

SERVO_UPDATE_S = 2e-3


class ServoBank(LeafSystem):
    """Four servos. Inputs: servo_command (4, rad). Outputs: desired_state (8: q, v of the
    true joints, i.e. with the calibration error added), servo_command_echo (4, rad)."""

    def __init__(self, params: RobotParams, q0: np.ndarray, joint_offsets=(0.0, 0.0, 0.0, 0.0)):
        super().__init__()
        self.params = params
        self.codec = ServoCodec.from_params(params)
        self.offsets = np.asarray(joint_offsets, dtype=float)
        self.speed = params.servo.no_load_speed()
        self.dead_band_rad = np.array(
            [params.servo.dead_band_us / abs(c.us_per_rad) for c in params.calibrations]
        )
        q0 = np.asarray(q0, dtype=float)
        echo0 = self.quantise(q0)
        self._cmd = self.DeclareVectorInputPort("servo_command", BasicVector(q0))
        # state: [echo (4) | goal (4) | setpoint (4) | setpoint rate (4)]
        self._state = self.DeclareDiscreteState(np.concatenate([echo0, echo0, echo0, np.zeros(4)]))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / params.pca9685.frame_hz, 0.0, self._frame)
        self.DeclarePeriodicDiscreteUpdateEvent(SERVO_UPDATE_S, 0.0, self._move)
        self.DeclareVectorOutputPort("desired_state", 8, self._desired, {self.xd_ticket()})
        self.DeclareVectorOutputPort("servo_command_echo", 4, self._echo, {self.xd_ticket()})

    def quantise(self, q: np.ndarray) -> np.ndarray:
        """The angles (rad) that the nearest PCA9685 counts of `q` (clamped) stand for."""
        return self.codec.quantise(q)

    def _frame(self, context, state):
        x = state.get_mutable_vector().get_mutable_value()
        cmd = self._cmd.Eval(context)
        if not np.all(np.isfinite(cmd)):
            return  # a garbled command is ignored: the servos hold
        echo = self.quantise(cmd)
        x[0:4] = echo
        move = np.abs(echo - x[4:8]) > 0.5 * self.dead_band_rad
        x[4:8] = np.where(move, echo, x[4:8])

    def _move(self, context, state):
        x = state.get_mutable_vector().get_mutable_value()
        goal, sp = x[4:8], x[8:12]
        step = np.clip(goal - sp, -self.speed * SERVO_UPDATE_S, self.speed * SERVO_UPDATE_S)
        x[8:12] = sp + step
        x[12:16] = step / SERVO_UPDATE_S

    def _desired(self, context, output):
        x = context.get_discrete_state_vector().get_value()
        output.SetFromVector(np.concatenate([x[8:12] + self.offsets, x[12:16]]))

    def _echo(self, context, output):
        output.SetFromVector(context.get_discrete_state_vector().get_value()[0:4])


class TrackMotors(LeafSystem):
    """Input: base_velocity (1, m/s). Output: desired_state (2: x m, v m/s) of the car."""

    def __init__(self, params: RobotParams, x0: float):
        super().__init__()
        self.m = params.motors
        self._cmd = self.DeclareVectorInputPort("base_velocity", BasicVector([0.0]))
        self.DeclareDiscreteState(np.array([x0, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(SERVO_UPDATE_S, 0.0, self._update)
        self.DeclareVectorOutputPort("desired_state", 2, self._out, {self.xd_ticket()})

    def effective_speed(self, v_cmd: float) -> float:
        """The speed (m/s) the motors settle at for a command: clamped, 0 inside the dead zone."""
        if not np.isfinite(v_cmd):
            return 0.0
        v = float(np.clip(v_cmd, -self.m.max_speed_m_s, self.m.max_speed_m_s))
        return 0.0 if abs(v) < self.m.dead_zone_m_s else v

    def _update(self, context, state):
        x = state.get_mutable_vector().get_mutable_value()
        target = self.effective_speed(float(self._cmd.Eval(context)[0]))
        x[1] += (target - x[1]) * SERVO_UPDATE_S / self.m.time_constant_s
        x[0] += x[1] * SERVO_UPDATE_S

    def _out(self, context, output):
        output.SetFromVector(context.get_discrete_state_vector().get_value())
