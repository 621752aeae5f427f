"""The servo and motor drivers: joint angles (rad) and car speed (m/s) in, protocol lines
out. Every command is clamped; pulse widths (us), PCA9685 counts and PWM duties live only
here, at the boundary."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models import RobotParams
from robot_io.protocol import FIRMWARE_NAME, PROTOCOL_VERSION, parse_status
from robot_io.serial_link import SerialLink


@dataclass(frozen=True)
class ServoFrame:
    """What one servo command became: angles asked (rad), clamped (rad), pulse widths (us),
    the PCA9685 counts the firmware will write, and the angles those counts stand for (rad)."""

    q_asked: np.ndarray
    q_clamped: np.ndarray
    pulse_us: np.ndarray
    counts: np.ndarray
    q_quantised: np.ndarray
    channel_pulse_us: tuple[int, int, int, int]  # what the S line carries: channels 0..3 in order


class ServoMapper:
    """Joint angles <-> pulse widths through each servo's calibration."""

    def __init__(self, params: RobotParams):
        self.params = params
        self.cals = params.calibrations
        self.pca = params.pca9685
        self.lower, self.upper = params.limits.lower, params.limits.upper

    def frame(self, q: np.ndarray) -> ServoFrame:
        q = np.asarray(q, dtype=float)
        if q.shape != (4,) or not np.all(np.isfinite(q)):
            raise ValueError(f"servo command must be 4 finite angles (rad), got {q!r}")
        qc = np.clip(q, self.lower, self.upper)
        us = np.array([int(round(float(c.joint_to_pulse_us(qc[j])))) for j, c in enumerate(self.cals)])
        counts = self.pca.pulse_to_counts(us * 1e-6)
        q_quant = np.array(
            [c.pulse_us_to_joint(self.pca.counts_to_pulse(counts[j]) * 1e6) for j, c in enumerate(self.cals)]
        )
        pulses = [0] * 4
        for j, cal in enumerate(self.cals):
            pulses[cal.channel] = int(us[j])
        return ServoFrame(q, qc, us, counts, q_quant, tuple(pulses))


class Uno:
    """The board: handshake, status, servos and motors over one serial link."""

    def __init__(self, link: SerialLink, params: RobotParams):
        self.link = link
        self.params = params
        self.mapper = ServoMapper(params)
        self.last_frame: ServoFrame | None = None
        channels = sorted(c.channel for c in params.calibrations)
        if channels != [0, 1, 2, 3]:
            raise ValueError(f"pegbot-fw drives PCA9685 channels 0-3; the calibration uses {channels}")

    def hello(self) -> dict:
        payload = self.link.command("HELLO")
        name, _, version = payload.partition(" ")
        return {
            "firmware": name,
            "protocol": int(version) if version.isdigit() else version,
            "compatible": name == FIRMWARE_NAME and version == str(PROTOCOL_VERSION),
        }

    def status(self) -> dict:
        return parse_status(self.link.command("Q"))

    def set_servos(self, q: np.ndarray) -> ServoFrame:
        """Clamp to the joint limits and send the four pulse widths in one line."""
        frame = self.mapper.frame(q)
        self.link.command("S", *frame.channel_pulse_us)
        self.last_frame = frame
        return frame

    def set_speed(self, v_m_s: float) -> tuple[int, int]:
        """Car speed (m/s, clamped, dead zone) -> the same signed PWM duty on both tracks."""
        duty, direction = self.params.motors.speed_to_pwm(v_m_s if np.isfinite(v_m_s) else 0.0)
        pwm = duty * direction
        self.link.command("M", pwm, pwm)
        return pwm, pwm

    def stop(self) -> None:
        """Motors off; servos hold their last pulse."""
        self.link.command("M", 0, 0)
