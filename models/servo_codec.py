"""The servo codec: joint angles (rad) <-> the whole counts the servos are sent, the one
path from a plan to the wire. The planner, the simulated station, the driver and the
firmware protocol all go through it, so what the servos receive is what was planned and
verified. `ServoCodec.from_params` gives the robot's: PCA9685 counts through each hobby
servo's two-point calibration and the board's clock (`PwmServoCodec`), or encoder steps
through each bus servo's zero step and direction (`BusServoCodec`). Pulse widths (us) and
steps appear only inside this module and the calibration it reads.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from pegbot.models.params import (
    BusServoCalibration,
    BusSpec,
    PCA9685Spec,
    RobotParams,
    ServoCalibration,
    horn_of_pulse,
    pulse_of_horn,
)


class ServoCodec:
    """Angles (..., n) rad in joint order <-> counts (..., n) in joint order, or per channel.
    A codec has `calibrations`, `channels` (each joint's channel or bus ID), `count_min` and
    `count_max` (the whole counts each servo may be sent), `frame_hz` (how often frames go
    out), `count_sign` (the sign of counts per rad of each joint) and `unit` (what a count
    is); subclasses give `exact_counts`, `decode`, `describe` and `range_words`."""

    unit = "count"

    def __init__(self, calibrations, lower, upper):
        self.calibrations = tuple(calibrations)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.channels = np.array([c.channel for c in self.calibrations])

    @classmethod
    def from_params(cls, params: RobotParams) -> ServoCodec:
        """The codec of the robot's servos: bus steps where robot.toml has [bus], else PCA9685
        counts."""
        if params.bus is not None:
            return BusServoCodec(params.calibrations, params.bus, params.limits.lower, params.limits.upper)
        return PwmServoCodec(params.calibrations, params.pca9685, params.limits.lower, params.limits.upper)

    def clamp(self, q: np.ndarray) -> np.ndarray:
        """`q` (..., n) rad clipped to the joint limits."""
        return np.clip(np.asarray(q, dtype=float), self.lower, self.upper)

    def range_excess(self, counts: np.ndarray) -> np.ndarray:
        """How far (counts, (..., n)) fractional `counts` lie beyond each servo's whole-count
        range by more than one count (what a rounding to the range's end still serves); 0
        where the servo reaches them."""
        c = np.asarray(counts, dtype=float)
        return np.maximum(np.maximum(self.count_min - 1 - c, c - self.count_max - 1), 0.0)

    def clip_counts(self, counts: np.ndarray) -> np.ndarray:
        """Counts (..., n) clipped to each servo's range (int)."""
        return np.clip(np.asarray(counts), self.count_min, self.count_max).astype(int)

    def encode(self, q: np.ndarray) -> np.ndarray:
        """Nearest whole counts (..., n) for angles `q` (rad), clamped."""
        return self.clip_counts(np.rint(self.exact_counts(q)))

    def quantise(self, q: np.ndarray) -> np.ndarray:
        """The angles (rad) that the nearest counts of `q` stand for."""
        return self.decode(self.encode(q))

    def to_channels(self, counts: np.ndarray) -> tuple[int, ...]:
        """Counts in joint order (n,) -> counts by channel, lowest channel (or ID) first."""
        order = np.argsort(self.channels)
        return tuple(int(counts[j]) for j in order)

    def from_channels(self, channel_counts) -> np.ndarray:
        """Counts by channel as `to_channels` gives them -> counts in joint order (n,)."""
        order = np.argsort(self.channels)
        out = np.empty(len(order), dtype=int)
        out[order] = [int(c) for c in channel_counts[: len(order)]]
        return out


class PwmServoCodec(ServoCodec):
    """Hobby servos on a PCA9685: counts of its 12-bit period, through each servo's
    two-point pulse-to-horn calibration; channels are the board's outputs 0..15."""

    unit = "PCA9685 count"

    def __init__(self, calibrations: tuple[ServoCalibration, ...], pca: PCA9685Spec, lower, upper):
        super().__init__(calibrations, lower, upper)
        self.pca = pca
        self.frame_hz = pca.frame_hz
        self.count_sign = np.sign([c.us_per_rad for c in self.calibrations])
        tick_us = pca.tick_s * 1e6
        # whole counts whose pulses stay inside each servo's calibrated pulse range
        self.count_min = np.array([int(np.ceil(c.pulse_min_us / tick_us - 1e-9)) for c in self.calibrations])
        self.count_max = np.array([int(np.floor(c.pulse_max_us / tick_us + 1e-9)) for c in self.calibrations])
        # each servo's two-point line as arrays over the joints: ServoCalibration's
        # arithmetic, term by term, on all four at once
        cal = self.calibrations
        self._zero_horn = np.array([c.joint_zero_horn_rad for c in cal])
        self._direction = np.array([float(c.direction) for c in cal])
        self._p0 = np.array([c.pulse_us[0] for c in cal])
        self._h0 = np.array([c.horn_angle_rad[0] for c in cal])
        self._dp = np.array([c.pulse_us[1] - c.pulse_us[0] for c in cal])
        self._dh = np.array([c.horn_angle_rad[1] - c.horn_angle_rad[0] for c in cal])
        self._pulse_min = np.array([c.pulse_min_us for c in cal])
        self._pulse_max = np.array([c.pulse_max_us for c in cal])

    def exact_counts(self, q: np.ndarray, clip_pulse: bool = True) -> np.ndarray:
        """Fractional counts (..., 4) for angles `q` (rad), clamped to the joint limits and
        (unless `clip_pulse` is False) to each servo's pulse range."""
        horn = self._zero_horn + self._direction * self.clamp(q)
        us = pulse_of_horn(horn, self._p0, self._h0, self._dp, self._dh)
        if clip_pulse:
            us = np.clip(us, self._pulse_min, self._pulse_max)
        return us * 1e-6 / self.pca.tick_s

    def decode(self, counts: np.ndarray) -> np.ndarray:
        """Joint angles (..., 4) rad that counts (..., 4) in joint order stand for."""
        us = np.asarray(counts, dtype=float) * self.pca.tick_s * 1e6
        horn = horn_of_pulse(us, self._p0, self._h0, self._dp, self._dh)
        return (horn - self._zero_horn) / self._direction

    def describe(self) -> dict:
        """What the counts mean, as JSON data: the PCA9685's tick (s) and each calibration.
        Two codecs with equal descriptions turn the same counts into the same angles."""
        return {"tick_s": self.pca.tick_s, "calibrations": [asdict(c) for c in self.calibrations]}

    write_latency_s = 0.0  # the PCA9685 takes a frame within the I2C write, well under a tick

    def dead_band_rad(self, servo) -> np.ndarray:
        """Each servo's dead band (rad): robot.toml's servo.dead_band_us over its gain."""
        return np.array([servo.dead_band_us / abs(c.us_per_rad) for c in self.calibrations])

    def range_words(self, j: int) -> str:
        """Joint j's servo range in its own terms, for an error message."""
        c = self.calibrations[j]
        counts = f"{self.count_min[j]}-{self.count_max[j]}"
        return f"PCA9685 counts {counts} ({c.pulse_min_us:g}-{c.pulse_max_us:g} us)"

    def to_channels(self, counts: np.ndarray) -> tuple[int, ...]:
        """Counts in joint order (n,) -> counts of PCA9685 channels 0..n-1, as the S line carries them."""
        out = [0] * len(self.calibrations)
        for j, ch in enumerate(self.channels):
            out[int(ch)] = int(counts[j])
        return tuple(out)

    def from_channels(self, channel_counts) -> np.ndarray:
        """Counts of PCA9685 channels (indexable by channel) -> counts in joint order (n,)."""
        return np.array([int(channel_counts[int(ch)]) for ch in self.channels])


class BusServoCodec(ServoCodec):
    """Bus servos with encoders (Feetech STS3215): goal positions in encoder steps, each
    servo's steps the joint's angle over the step (rad) from its calibrated zero step, in
    its direction; channels are the servos' bus IDs; frames go out at the bus's command
    rate."""

    unit = "encoder step"

    def __init__(self, calibrations: tuple[BusServoCalibration, ...], bus: BusSpec, lower, upper):
        super().__init__(calibrations, lower, upper)
        self.bus = bus
        self.frame_hz = bus.command_rate_hz
        self._zero = np.array([c.zero_step for c in self.calibrations])
        self._per_rad = np.array([c.steps_per_rad for c in self.calibrations])
        self.count_sign = np.sign(self._per_rad)
        self.count_min = np.array([c.step_min for c in self.calibrations])
        self.count_max = np.array([c.step_max for c in self.calibrations])
        self.write_latency_s = bus.write_latency_s

    def dead_band_rad(self, servo=None) -> np.ndarray:
        """Each servo's dead band (rad): the bus's dead_band_steps."""
        return self.bus.dead_band_steps / np.abs(self._per_rad)

    def exact_counts(self, q: np.ndarray, clip_pulse: bool = True) -> np.ndarray:
        """Fractional steps (..., n) for angles `q` (rad), clamped to the joint limits and
        (unless `clip_pulse` is False) to each servo's calibrated step range."""
        steps = self._zero + self._per_rad * self.clamp(q)
        return np.clip(steps, self.count_min, self.count_max) if clip_pulse else steps

    def decode(self, counts: np.ndarray) -> np.ndarray:
        """Joint angles (..., n) rad that steps (..., n) in joint order stand for."""
        return (np.asarray(counts, dtype=float) - self._zero) / self._per_rad

    def describe(self) -> dict:
        """What the steps mean, as JSON data: steps per turn and each calibration."""
        return {
            "steps_per_turn": self.bus.steps_per_turn,
            "calibrations": [asdict(c) for c in self.calibrations],
        }

    def range_words(self, j: int) -> str:
        """Joint j's servo range in its own terms, for an error message."""
        return f"{self.bus.model} steps {self.count_min[j]}-{self.count_max[j]} (ID {self.channels[j]})"
