"""The mission's phases, each a small object with its own config behind one interface:
`run(ctx, state)` acts on the station through the MissionContext `ctx`, puts what it found
into the MissionState `state`, and raises MissionFailed when it cannot go on. Times in s
on the station's clock, lengths in m, angles in rad."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pegbot.exceptions import MissionFailed
from pegbot.mission.approach import PEG_FRAMES, ApproachState, VisualApproach
from pegbot.mission.config import (
    AlignConfig,
    MeasureConfig,
    PlanConfig,
    ReacquireConfig,
    SearchConfig,
    VisualApproachConfig,
)
from pegbot.mission.context import MissionContext, MissionState
from pegbot.mission.sighting import Sighting, hole_from_sightings
from pegbot.planning.exceptions import PlanningError
from pegbot.planning.insertion import HoleTarget
from pegbot.planning.visual_servo import learned_insertion_line, seen_hole_B
from pegbot.robot_io.station import Frame


class Phase(Protocol):
    """One phase of the mission."""

    def run(self, ctx: MissionContext, state: MissionState) -> None:
        """Do the phase on `ctx`'s station; its findings go into `state`."""


class Search:
    """Drive along at the search speed, scanning the wrist's tilts, until the target is
    seen with its hole; then aim the camera at it. Fails after `config.timeout_s`."""

    def __init__(self, config: SearchConfig):
        self.config = config

    def run(self, ctx: MissionContext, state: MissionState) -> None:
        st, c = ctx.station, self.config
        ph = ctx.phase("search", speed_m_s=ctx.params.base_control.search_speed_m_s)
        t0, step, tilts = st.time(), 0, c.tilts_rad
        speed = ctx.params.servo.no_load_speed()
        while st.time() - t0 < c.timeout_s:
            # a frame is measured with the angles the arm was told a wait ago, which it has
            # reached by then: never with the tilt just commanded, which it has not
            m = ctx.sight()
            if m is not None:
                ctx.aim(m)
                ctx.end(ph, found=True, p_B=m.p_B, offset_m=m.offset_m)
                state.sighting = m
                return
            # scan: the search pose, then tilted up, so that every hole height is whole in view
            q = ctx.params.home_q.copy()
            step += 1
            q[3] += tilts[step % len(tilts)]
            move_s = abs(tilts[step % len(tilts)] - tilts[(step - 1) % len(tilts)]) / speed
            st.command_servos(q)
            st.command_base(ctx.controller.command(None, st.time()).v)
            st.wait(max(c.control_period_s, move_s + 2 * ctx.frame_s))
        st.halt()
        ctx.end(ph, found=False)
        raise MissionFailed("target not found", searched_s=c.timeout_s)


class Reacquire:
    """A target lost during align or measure looked for again where it was last seen
    (`ReacquireConfig`): "target lost" only once every try has failed."""

    def __init__(self, config: ReacquireConfig):
        self.config = config

    def run(self, ctx: MissionContext, last: Sighting, attempt: int) -> Sighting | None:
        """Try `attempt` (from 1): the car held, aim at `last` and scan the tilts about the
        aim for the config's scan_s; the sighting found, or None."""
        st, c = ctx.station, self.config
        ph = ctx.phase("reacquire", attempt=attempt, last_offset_m=last.offset_m)
        st.command_base(0.0)
        q = ctx.aim(last)
        t0, step = st.time(), 0
        while st.time() - t0 < c.scan_s:
            st.wait(c.control_period_s)
            m = ctx.sight()
            if m is not None:
                st.command_base(0.0)
                ctx.aim(m)
                ctx.end(ph, found=True, p_B=m.p_B, offset_m=m.offset_m, after_s=st.time() - t0)
                return m
            step += 1
            scan = q.copy()
            scan[3] += c.tilts_rad[step % len(c.tilts_rad)]
            st.command_servos(scan)
        st.halt()
        ctx.end(ph, found=False)
        return None


class Align:
    """Bring the car abreast of the hole (the base controller on its offset along the
    path; a holonomic base also sideways, to the arm's `hole_distance_m`), keeping the
    camera aimed, until the car has been still for `config.settle_s`; a target lost on the
    way looked for again (`Reacquire`)."""

    def __init__(self, config: AlignConfig, reacquire: Reacquire | None = None):
        self.config = config
        self.reacquire = reacquire or Reacquire(ReacquireConfig())

    def run(self, ctx: MissionContext, state: MissionState) -> None:
        st, c, m = ctx.station, self.config, state.sighting
        ph = ctx.phase("align", offset_m=m.offset_m, sideways_m=m.sideways_m)
        t0, still_since = st.time(), None
        last, tries = m, 0
        while st.time() - t0 < c.timeout_s:
            off, side = (None, None) if m is None else (m.offset_m, m.sideways_m)
            cmd = ctx.controller.command(off, st.time(), side)
            st.command_base(cmd.v)
            if cmd.mode == "lost":
                st.halt()
                found = None
                while found is None and tries < self.reacquire.config.tries:
                    tries += 1
                    t_lost = st.time()
                    found = self.reacquire.run(ctx, last, tries)
                    t0 += st.time() - t_lost  # the align's own time runs on after the search
                if found is None:
                    ctx.end(ph, aligned=False, reacquire_tries=tries)
                    raise MissionFailed(
                        "target lost",
                        lost_for_s=ctx.params.base_control.lost_timeout_s,
                        reacquire_tries=tries,
                    )
                m = last = found
                ctx.controller.command(m.offset_m, st.time(), m.sideways_m)
                continue
            if cmd.mode == "stopped" and m is not None:
                still_since = st.time() if still_since is None else still_since
                if st.time() - still_since >= c.settle_s:
                    ctx.end(ph, aligned=True, offset_m=m.offset_m, sideways_m=m.sideways_m)
                    return
            else:
                still_since = None
            st.wait(c.control_period_s)
            m = ctx.sight()
            if m is not None:
                ctx.aim(m)
                last = m
        st.halt()
        ctx.end(ph, aligned=False)
        raise MissionFailed("alignment timed out", timeout_s=c.timeout_s)


class Measure:
    """With the car still, the hole over `config.frames` sightings: the median mouth, the
    mean axis; a target lost meanwhile looked for again (`Reacquire`, the car staying)."""

    def __init__(self, config: MeasureConfig, reacquire: Reacquire | None = None):
        self.config = config
        self.reacquire = reacquire or Reacquire(ReacquireConfig())

    def run(self, ctx: MissionContext, state: MissionState) -> None:
        st, c = ctx.station, self.config
        ph = ctx.phase("measure", frames=c.frames)
        st.command_base(0.0)
        ms, tries = self._frames(ctx), 0
        while len(ms) < c.frames and tries < self.reacquire.config.tries:
            tries += 1
            if ph is not None:
                ctx.end(ph, frames=len(ms), lost=True)
                ph = None
            if self.reacquire.run(ctx, ctx.last_good or state.sighting, tries) is not None:
                ph = ctx.phase("measure", frames=c.frames, attempt=tries + 1)
                ms = self._frames(ctx)
        if len(ms) < c.frames:
            if ph is not None:
                ctx.end(ph, frames=len(ms))
            raise MissionFailed("target lost", frames=len(ms), reacquire_tries=tries)
        hole, spread = hole_from_sightings([m.p_B for m in ms], [m.n_B for m in ms], ctx.params.base_control)
        ctx.end(
            ph,
            p_B=hole.p_B,
            n_B=hole.n_B,
            offset_m=hole.offset_m,
            sideways_m=hole.sideways_m,
            spread_m=spread,
        )
        state.hole = hole

    def _frames(self, ctx: MissionContext) -> list[Sighting]:
        """Up to `config.frames` sightings within the config's timeout, the car held."""
        st, c = ctx.station, self.config
        t0, ms = st.time(), []
        while len(ms) < c.frames and st.time() - t0 < c.timeout_s:
            st.wait(ctx.frame_s)
            st.command_base(0.0)
            m = ctx.sight()
            if m is not None:
                ms.append(m)
        return ms


class Plan:
    """The verified, time-optimal insertion plan to the measured hole from where the arm is."""

    def __init__(self, config: PlanConfig):
        self.config = config

    def run(self, ctx: MissionContext, state: MissionState) -> None:
        ph = ctx.phase("plan")
        t0 = time.perf_counter()
        try:
            vp = ctx.planner.plan(
                state.hole.p_B,
                state.hole.n_B,
                ctx.station.servo_echo(),
                axis_miss_tol_m=self.config.axis_miss_tol_m,
            )
        except PlanningError as e:
            ctx.end(ph, feasible=False, error=str(e))
            details = e.to_json() if hasattr(e, "to_json") else {}
            raise MissionFailed(
                f"plan infeasible: {e}",
                constraint=details.get("constraint"),
                excess=details.get("excess"),
                plan_phase=details.get("phase"),
            ) from None
        wall = time.perf_counter() - t0
        ctx.end(ph, feasible=True, duration_s=vp.plan.duration, plan_wall_s=wall, branch=vp.plan.branch)
        state.plan = vp


class OpenLoopInsert:
    """Play the whole plan, frame by frame: insert, dwell, retract."""

    def run(self, ctx: MissionContext, state: MissionState) -> None:
        plan = state.plan.plan
        dwell = next(p for p in plan.phases if p.name == "dwell")
        ctx.phase("insert", plan_duration_s=plan.duration, approach="open-loop")
        ctx.end(ctx.play(state.plan, split_at=dwell.t_end))


@dataclass(frozen=True)
class _Lost:
    """A visual approach that lost the target: where the arm was (rad) and the frames lost."""

    q: np.ndarray
    frames: int


class VisualInsert:
    """Play the plan to its standoff, close the loop on the camera there (`VisualApproach`)
    until the tool's axis points at the hole, then insert along the line the approach
    learned (or the axis it saw last) and retract."""

    def __init__(self, config: VisualApproachConfig, reacquire: ReacquireConfig | None = None):
        self.config = config
        self.reacquire = reacquire or ReacquireConfig()

    def run(self, ctx: MissionContext, state: MissionState) -> None:
        vp = state.plan
        plan = vp.plan
        t_standoff = plan.phases[0].t_end
        ph = ctx.phase("approach", plan_duration_s=t_standoff)
        ctx.play(vp, t_to=t_standoff)  # open-loop, to the standoff
        ctx.end(ph)
        approach, tries = self.approach(ctx, vp), 0
        while isinstance(approach, _Lost):
            if tries == self.reacquire.tries:
                ctx.back_off(approach.q)
                raise MissionFailed(
                    "target lost during the final approach",
                    frames_lost=approach.frames,
                    reacquire_tries=tries,
                )
            tries += 1
            approach = self._again(ctx, vp, approach, tries, t_standoff)
        line = self._line(ctx, approach, plan)
        check = line.execution
        ctx.phase(
            "insert",
            plan_duration_s=line.plan.duration,
            approach="visual",
            peg_stray_m=check.peg_stray_m,
            path_stray_m=check.path_stray_m,
            margin_m=check.margin_m,
        )
        dwell = next(p for p in line.plan.phases if p.name == "dwell")
        ctx.end(ctx.play(line, split_at=dwell.t_end))

    def _peg_frames(self, ctx: MissionContext) -> list[Frame]:
        frames = []
        for _ in range(PEG_FRAMES):
            ctx.station.wait(ctx.frame_s)
            frame = ctx.station.read_frame()
            frames.append(Frame(frame.color, frame.t, frame.depth_m))  # its depth read at its instant
        return frames

    def _again(self, ctx: MissionContext, vp, lost: _Lost, attempt: int, t_standoff: float):
        """Try `attempt` (from 1) after the target was lost closing in: withdraw along the
        tool's axis (the line the approach came in on), back to the plan's standoff, and
        approach again from there (a shadow or a glint that hid the rings falls elsewhere
        from there). The approach's end state, or _Lost again."""
        st = ctx.station
        ph = ctx.phase("reacquire", attempt=attempt, during="visual", frames_lost=lost.frames)
        ctx.withdraw(lost.q)
        at_standoff = np.flatnonzero(vp.frames.t <= t_standoff + 1e-9)[-1]  # the verified frame
        st.command_counts(vp.frames.counts[at_standoff])
        st.wait(self.reacquire.scan_s / 4)
        ctx.end(ph, withdrawn_m=ctx.config.back_off_m)
        return self.approach(ctx, vp)

    def approach(self, ctx: MissionContext, vp) -> ApproachState | _Lost:
        """From the pre-insert pose, close the loop on the camera until the tool's axis
        points at the hole: first hold the standoff, then close in along the hole's axis,
        still servoing, to a few millimetres from the mouth (only that last stretch is
        open-loop). Returns the approach's end state (what the servos hold, the samples),
        or _Lost when the target was lost on the way (the phase ended, the arm where it was)."""
        st, c = ctx.station, self.config
        ph = ctx.phase("visual", mode=c.mode)
        law = VisualApproach(
            ctx.params,
            ctx.kin,
            ctx.planner.quantizer,
            c,
            ctx.detector,
            self._peg_frames(ctx),
            vp.plan.depth_m,
            ctx.seen_board(),
        )
        if ctx.observer is not None:
            index = len(ctx.phases) - 1
            law.on_sight = lambda frame, det, hole: ctx.observer.visual_sighting(frame, det, hole, index)
        s = law.start(st.command_echo(), vp.plan.standoff_m, ctx.frame_s)
        t0 = st.time()
        while st.time() - t0 < c.timeout_s:
            out = law.on_frame(st.read_frame(), st.time() - t0)
            if out.lost:
                ctx.end(ph, converged=False, lost=True)
                return _Lost(s.q, s.lost)
            if out.done:
                self._settle(ctx, ph, law, s, t0)
                return s
            if out.counts is not None:
                st.command_counts(out.counts)
                st.command_base(0.0 if out.nudge is None else out.nudge.speed_m_s)
            st.wait(s.dt)
            if out.nudge is not None:
                st.command_base(0.0)
        step = s.step
        ctx.end(
            ph,
            converged=False,
            position_error_m=None if step is None else step.position_error_m,
            angle_error_rad=None if step is None else step.angle_error_rad,
        )
        ctx.back_off(s.q)
        raise MissionFailed("visual servo did not converge", timeout_s=c.timeout_s)

    @staticmethod
    def _settle(ctx: MissionContext, ph: dict, law: VisualApproach, s: ApproachState, t0: float) -> None:
        """The approach converged: hold its best command when at the servos' resolution."""
        if s.at_resolution:
            ctx.station.command_counts(s.best.counts)
            ctx.station.wait(0.1)
            s.q_held = s.best.held
            s.servos = s.servos.after(s.best.counts)
        step = s.step
        ctx.end(
            ph,
            converged=True,
            at_resolution=s.at_resolution,
            position_error_m=step.position_error_m,
            angle_error_rad=step.angle_error_rad,
            image_error_px=step.image_error_px,
            camera_offset_m=law.camera_offset_m,
            closing_from_s=s.t_closing,
            visual_s=ctx.station.time() - t0,
            sideways_miss_m=s.miss_m,
            nudges=s.nudges,
            travel_gain=s.travel_gain,
        )

    def _line(self, ctx: MissionContext, approach: ApproachState, plan):
        """The insertion from where the approach left the arm: along the learned line, else
        along the axis the camera saw last; the peg checked against that hole."""
        q, samples = approach.q_held, approach.samples
        miss = approach.miss_m if math.isfinite(approach.miss_m) else 0.0
        kin = ctx.kin
        learned = learned_insertion_line(kin, samples, q, plan.depth_m, car_m=approach.car_m, miss_m=miss)
        ctx.log.write(
            "insertion_line",
            learned=learned is not None,
            samples=len(samples),
            rms_m=None if learned is None else learned.rms_m,
            length_m=None if learned is None else learned.length_m,
            turn_rad=None
            if learned is None
            else float(np.arccos(np.clip(learned.direction_B @ kin.tool_direction(q), -1, 1))),
        )
        try:
            if learned is None:
                step = approach.step
                return ctx.planner.plan_line_from(
                    q,
                    self.config.final_standoff_m + plan.depth_m,
                    plan.depth_m,
                    ctx.params.home_q,
                    servos=approach.servos,
                    hole=HoleTarget(*seen_hole_B(kin, q, step.p_E, step.n_E)),
                )
            return ctx.planner.plan_line_from(
                q,
                learned.length_m,
                plan.depth_m,
                ctx.params.home_q,
                direction_B=learned.direction_B,
                servos=approach.servos,
                hole=HoleTarget(learned.mouth_B, learned.axis_B),
            )
        except PlanningError as e:
            ctx.back_off(q)
            raise MissionFailed(f"plan infeasible: {e}") from None


__all__ = [
    "Align",
    "Measure",
    "Reacquire",
    "OpenLoopInsert",
    "Phase",
    "Plan",
    "Search",
    "Sighting",
    "VisualInsert",
]
