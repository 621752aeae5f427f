"""The one servo codec: joint angles (rad) <-> whole PCA9685 counts, through each servo's
two-point calibration and the PCA9685's clock. The planner, the simulated station, the
driver and the firmware protocol all go through it, so what the board receives is what
was planned and verified. Counts are the only thing on the wire; pulse widths (us) appear
only inside this module and the calibration it reads.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from pegbot.models.params import PCA9685Spec, RobotParams, ServoCalibration, horn_of_pulse, pulse_of_horn


class ServoCodec:
    """Angles (..., 4) rad in joint order <-> counts (..., 4) in joint order, or per channel."""

    def __init__(self, calibrations: tuple[ServoCalibration, ...], pca: PCA9685Spec, lower, upper):
        self.calibrations = tuple(calibrations)
        self.pca = pca
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.channels = np.array([c.channel for c in self.calibrations])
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

    @classmethod
    def from_params(cls, params: RobotParams) -> ServoCodec:
        return cls(params.calibrations, params.pca9685, params.limits.lower, params.limits.upper)

    def clamp(self, q: np.ndarray) -> np.ndarray:
        """`q` (..., 4) rad clipped to the joint limits."""
        return np.clip(np.asarray(q, dtype=float), self.lower, self.upper)

    def exact_counts(self, q: np.ndarray, clip_pulse: bool = True) -> np.ndarray:
        """Fractional counts (..., 4) for angles `q` (rad), clamped to the joint limits and
        (unless `clip_pulse` is False) to each servo's pulse range."""
        horn = self._zero_horn + self._direction * self.clamp(q)
        us = pulse_of_horn(horn, self._p0, self._h0, self._dp, self._dh)
        if clip_pulse:
            us = np.clip(us, self._pulse_min, self._pulse_max)
        return us * 1e-6 / self.pca.tick_s

    def range_excess(self, counts: np.ndarray) -> np.ndarray:
        """How far (counts, (..., 4)) fractional `counts` lie beyond each servo's whole-count
        range by more than one count (what a rounding to the range's end still serves); 0
        where the servo reaches them."""
        c = np.asarray(counts, dtype=float)
        return np.maximum(np.maximum(self.count_min - 1 - c, c - self.count_max - 1), 0.0)

    def clip_counts(self, counts: np.ndarray) -> np.ndarray:
        """Counts (..., 4) clipped to each servo's pulse range (int)."""
        return np.clip(np.asarray(counts), self.count_min, self.count_max).astype(int)

    def encode(self, q: np.ndarray) -> np.ndarray:
        """Nearest whole counts (..., 4) for angles `q` (rad), clamped."""
        return self.clip_counts(np.rint(self.exact_counts(q)))

    def decode(self, counts: np.ndarray) -> np.ndarray:
        """Joint angles (..., 4) rad that counts (..., 4) in joint order stand for."""
        us = np.asarray(counts, dtype=float) * self.pca.tick_s * 1e6
        horn = horn_of_pulse(us, self._p0, self._h0, self._dp, self._dh)
        return (horn - self._zero_horn) / self._direction

    def quantise(self, q: np.ndarray) -> np.ndarray:
        """The angles (rad) that the nearest counts of `q` stand for."""
        return self.decode(self.encode(q))

    def to_channels(self, counts: np.ndarray) -> tuple[int, ...]:
        """Counts in joint order (4,) -> counts of PCA9685 channels 0..3, as the S line carries them."""
        out = [0] * len(self.calibrations)
        for j, ch in enumerate(self.channels):
            out[int(ch)] = int(counts[j])
        return tuple(out)

    def from_channels(self, channel_counts) -> np.ndarray:
        """Counts of PCA9685 channels (indexable by channel) -> counts in joint order (4,)."""
        return np.array([int(channel_counts[int(ch)]) for ch in self.channels])

    def describe(self) -> dict:
        """What the counts mean, as JSON data: the PCA9685's tick (s) and each calibration.
        Two codecs with equal descriptions turn the same counts into the same angles."""
        return {"tick_s": self.pca.tick_s, "calibrations": [asdict(c) for c in self.calibrations]}
