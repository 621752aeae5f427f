"""The servos' tick-by-tick response compiled (numba): the position loops saturating at the
stall torque, the setpoints slewing, the horns in their play, for every candidate of a
frame in one call. What `ServoResponse.advance` runs; the arithmetic is its docstring's.
Angles in rad, rates in rad/s, torques in N m, times in s.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def step_frame(  # the frame's figures, passed flat to the compiled loop
    q,
    v,
    setpoint,
    horn,
    horn_rate,
    goal,
    ticks,
    M,
    hold,
    gradient,
    q0,
    inverse,
    pressed,
    kp,
    kd,
    stall,
    slew,
    half_play,
    tick,
    passes,
):
    """Step B candidates (each argument's rows, (B, 4)) `ticks` ticks: returns the joints
    (ticks, B, 4) rad after each tick, and the joints, rates, setpoints, horns and horn rates
    (B, 4) after the last. `M` (4, 4) is the inertia over a tick (kg m^2 / s), `hold` (4,)
    and `gradient` (4, 4) the holding torque at `q0` and its slope, `inverse` (16, 4, 4)
    the step's matrix inverted for each set of saturated joints (bit j: joint j), `pressed`
    (4,) the horns the load presses against their play; at most `passes` solves a tick."""
    B = q.shape[0]
    path = np.empty((ticks, B, 4))
    q_end, v_end = q.copy(), v.copy()
    sp_end, horn_end, hr_end = setpoint.copy(), horn.copy(), horn_rate.copy()
    base = np.empty(4)
    spring = np.empty(4)
    rhs = np.empty(4)
    v_new = np.empty(4)
    sign = np.empty(4)
    for b in range(B):
        qb, vb = q_end[b], v_end[b]
        sp, hb, hrb = sp_end[b], horn_end[b], hr_end[b]
        for k in range(ticks):
            for i in range(4):
                acc = -hold[i]
                for j in range(4):
                    acc += M[i, j] * vb[j] - gradient[i, j] * (qb[j] - q0[j])
                base[i] = acc
                spring[i] = kp * (hb[i] - qb[i]) + kd * hrb[i]
                sign[i] = 0.0
            for _ in range(passes):
                pattern = 0
                for i in range(4):
                    if sign[i] != 0.0:
                        pattern += 1 << i
                        rhs[i] = base[i] + sign[i] * stall
                    else:
                        rhs[i] = base[i] + spring[i]
                for i in range(4):
                    acc = 0.0
                    for j in range(4):
                        acc += inverse[pattern, i, j] * rhs[j]
                    v_new[i] = acc
                over = False
                for i in range(4):
                    if sign[i] == 0.0:
                        tau = kp * (hb[i] - qb[i] - tick * v_new[i]) + kd * (hrb[i] - v_new[i])
                        if abs(tau) > stall:
                            sign[i] = 1.0 if tau > 0.0 else -1.0
                            over = True
                if not over:
                    break
            for i in range(4):
                vb[i] = v_new[i]
                qb[i] += tick * v_new[i]
                path[k, b, i] = qb[i]
                sp[i] += min(max(goal[b, i] - sp[i], -slew), slew)
                if half_play > 0.0:
                    if pressed[i]:
                        new = sp[i] - half_play if hold[i] > 0.0 else sp[i] + half_play
                    else:
                        new = min(max(hb[i], sp[i] - half_play), sp[i] + half_play)
                else:
                    new = sp[i]
                hrb[i] = (new - hb[i]) / tick
                hb[i] = new
    return path, q_end, v_end, sp_end, horn_end, hr_end
