"""How the arm really follows its servo frames between them: each servo's position loop
(robot.toml servo.stiffness_nm_per_rad, damping_nms_per_rad, saturated at the stall
torque), its setpoint slewing to each new count at the no-load speed, the horn in its
play, and the arm's own inertia and gravity (ArmDynamics, linearised over each frame), stepped every
TICK_S. Angles in rad, rates in rad/s, torques in N m, times in s.

This is what tells a shoulder's count step from an elbow's within a frame: a joint loaded
against its step (the stall torque less the holding torque to accelerate with) starts
slower than one that gravity helps, and the tip strays across the hole while the faster
one runs ahead. Batched: B candidate frames from one state at a time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pegbot.models import RobotParams
from pegbot.planning.dynamics import ArmDynamics

TICK_S = 2e-3  # the model's step (s): the simulated servos' and plant's own
_SATURATION_PASSES = 4  # joints found saturated one at a time, at most this many passes
GRAVITY_STEP_RAD = 1e-4  # the holding torque's gradient by this forward difference


@dataclass(frozen=True)
class ResponseState:
    """Where the arm and its servos stand, each (B, 4): the joints `q` (rad) and their rates
    `v` (rad/s), each servo's `setpoint` (rad, slewing to its count's angle), its `horn`
    (rad, the setpoint within the play) and the horn's rate `horn_rate` (rad/s)."""

    q: np.ndarray
    v: np.ndarray
    setpoint: np.ndarray
    horn: np.ndarray
    horn_rate: np.ndarray

    def row(self, i: int) -> ResponseState:
        """Candidate i's state, as a batch of one."""
        return ResponseState(*(x[i : i + 1].copy() for x in self._fields()))

    def repeat(self, n: int) -> ResponseState:
        """This state (a batch of one) for n candidates."""
        return ResponseState(*(np.repeat(x, n, axis=0) for x in self._fields()))

    def _fields(self) -> tuple[np.ndarray, ...]:
        return self.q, self.v, self.setpoint, self.horn, self.horn_rate


class ServoResponse:
    """The servos' and arm's motion under held counts, predicted tick by tick."""

    def __init__(self, params: RobotParams, dynamics: ArmDynamics):
        s = params.servo
        self.kp, self.kd = s.stiffness_nm_per_rad, s.damping_nms_per_rad
        self.stall_nm = s.stall_torque()
        self.slew_rad = s.no_load_speed() * TICK_S
        self.half_play = 0.5 * s.play_rad
        self.hold_nm = s.backlash_hold_nm
        self.dynamics = dynamics

    def at_rest(self, q: np.ndarray, setpoint: np.ndarray) -> ResponseState:
        """The arm at rest at joints `q` (4,) rad, the servos' setpoints at `setpoint` (4,) rad:
        each horn where its spring holds the arm there (q plus the holding torque's sag)."""
        q = np.asarray(q, dtype=float)[None, :]
        tau = self.dynamics.inverse_dynamics_along(q, np.zeros_like(q), np.zeros_like(q))
        z = np.zeros_like(q)
        return ResponseState(
            q.copy(), z, np.asarray(setpoint, dtype=float)[None, :].copy(), q + tau / self.kp, z
        )

    def linearised(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At joints q (4,) rad: the inertia M(q) (4, 4) kg m^2, the holding torque (4,) N m
        and its gradient (4, 4) N m/rad (`ArmDynamics.linearised`)."""
        return self.dynamics.linearised(q, GRAVITY_STEP_RAD)

    def advance(self, state: ResponseState, goal: np.ndarray, ticks: int) -> tuple[np.ndarray, ResponseState]:
        """The joints (ticks, B, 4) rad at each of `ticks` ticks after the servos are given
        `goal` (B, 4) rad (their counts' angles) from `state`, and the state after the last.

        Each tick: the joints step with the position loops' torques implicit (a saturated
        joint at the stall torque, the saturated joints found one set at a time in at most
        _SATURATION_PASSES solves), the inertia and the gravity (linear in the joints) of
        the state's first row, then each setpoint slews and each horn follows it in its
        play: pressed back against the load where gravity loads the joint beyond
        servo.backlash_hold_nm, else dragged. The step's matrix for each set of saturated
        joints is inverted once a frame; the ticks run compiled (`servo_kernel`)."""
        from pegbot.planning.servo_kernel import step_frame

        q = np.ascontiguousarray(state.q, dtype=float)
        goal = np.ascontiguousarray(np.broadcast_to(np.asarray(goal, dtype=float), q.shape))
        q0 = q[0].copy()
        M, hold, gradient = self.linearised(q0)
        M = M / TICK_S
        saturated = (np.arange(16)[:, None] >> np.arange(4)) & 1  # row i: the joints of bit set i
        implicit = (self.kp * TICK_S + self.kd) * (1 - saturated)
        inverse = np.linalg.inv(M[None] + implicit[:, :, None] * np.eye(4)[None])
        path, *end = step_frame(
            q, *(np.ascontiguousarray(x, dtype=float) for x in state._fields()[1:]), goal, int(ticks),
            M, hold, gradient, q0, inverse, np.abs(hold) > self.hold_nm,
            float(self.kp), float(self.kd), float(self.stall_nm), float(self.slew_rad),
            float(self.half_play), TICK_S, _SATURATION_PASSES,
        )  # fmt: skip
        return path, ResponseState(*end)
