"""`pegbot drive`: each track alone, then both, at a low duty for a moment, so that a
builder sees that the left track is the left one and that ahead is ahead before `run`
moves the car at its search speed. Times in s; duties as the L298N takes them (PWM)."""

from __future__ import annotations

from dataclasses import dataclass

# re-sent this often while a track turns: well inside the firmware's 0.3 s watchdog
RESEND_S = 0.05


@dataclass(frozen=True)
class TrackStep:
    """One step of the check: what should turn, and the duties (PWM) sent."""

    what: str
    left: int
    right: int


def track_steps(duty: int) -> list[TrackStep]:
    """Left ahead, right ahead, both ahead, both back: at `duty` (PWM)."""
    return [
        TrackStep("the LEFT track, AHEAD", duty, 0),
        TrackStep("the RIGHT track, AHEAD", 0, duty),
        TrackStep("BOTH tracks, AHEAD", duty, duty),
        TrackStep("BOTH tracks, BACK", -duty, -duty),
    ]


def run_step(uno, step: TrackStep, seconds: float) -> None:
    """Drive `step`'s duties for `seconds` (s), re-sent every RESEND_S, then stop; the motors
    stop whatever happens on the way."""
    clock = uno.link.clock
    end = clock.now() + seconds
    try:
        while clock.now() < end:
            uno.set_track_duties(step.left, step.right)
            clock.sleep(min(RESEND_S, max(0.0, end - clock.now())))
    finally:
        uno.stop()
