"""The servo and motor drivers: joint angles (rad) or planned PCA9685 counts, and car speed
(m/s) in, protocol lines out. Every command is clamped; counts and PWM duties live only
here, at the boundary, and the counts come from the one servo codec
(pegbot.models.servo_codec)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pegbot.models import RobotParams
from pegbot.models.servo_codec import ServoCodec
from pegbot.robot_io.exceptions import DeviceTimeoutError, FirmwareMismatchError
from pegbot.robot_io.hardware.protocol import FIRMWARE_NAME, PROTOCOL_VERSION, parse_status
from pegbot.robot_io.hardware.serial_link import SerialLink

# A stock Uno's optiboot starts the sketch about 1 s after the reset that opening the port
# causes; older bootloaders wait up to 2 s. The host says HELLO for this long per rate (s).
BOOT_TIMEOUT_S = 2.5


@dataclass(frozen=True)
class ServoFrame:
    """What one servo command became: the PCA9685 counts sent (joint order) and the angles
    (rad) those counts stand for."""

    counts: np.ndarray
    q_commanded: np.ndarray


class Uno:
    """The board: handshake, status, servos and motors over one serial link."""

    def __init__(self, link: SerialLink, params: RobotParams):
        self.link = link
        self.params = params
        self.codec = ServoCodec.from_params(params)
        self.last_frame: ServoFrame | None = None
        channels = sorted(c.channel for c in params.calibrations)
        if channels != [0, 1, 2, 3]:
            raise ValueError(f"pegbot-fw drives PCA9685 channels 0-3; the calibration uses {channels}")

    def close(self) -> None:
        """Close the serial link."""
        self.link.close()

    def hello(self) -> dict:
        payload = self.link.command("HELLO")
        name, _, version = payload.partition(" ")
        return {
            "firmware": name,
            "protocol": int(version) if version.isdigit() else version,
            "compatible": name == FIRMWARE_NAME and version == str(PROTOCOL_VERSION),
        }

    def connect(self, boot_timeout_s: float = BOOT_TIMEOUT_S) -> dict:
        """HELLO until the board answers, at each of the link's rates in turn, fastest first:
        opening the port resets an Uno (DTR) and its bootloader holds the sketch for up to
        about a second (`boot_timeout_s` per rate, s); a board built for another rate reads
        garbage and stays silent. The link stays at the rate that answered. Returns HELLO's
        fields, compatible or not."""
        attempts = 0
        for baud in self.link.bauds:
            if self.link.baud != baud:
                self.link.set_baud(baud)
            deadline = self.link.clock.now() + boot_timeout_s
            while True:
                try:
                    return self.hello()
                except DeviceTimeoutError:
                    attempts += self.link.retries
                    if self.link.clock.now() >= deadline:
                        break
        raise DeviceTimeoutError(self.link.port, "HELLO", attempts, self.link.timeout_s, self.link.bauds)

    def handshake(self, boot_timeout_s: float = BOOT_TIMEOUT_S) -> dict:
        """`connect`, and refuse a board that does not speak this host's protocol."""
        hello = self.connect(boot_timeout_s)
        if not hello["compatible"]:
            raise FirmwareMismatchError(
                self.link.port, hello["firmware"], hello["protocol"], PROTOCOL_VERSION
            )
        return hello

    def status(self) -> dict:
        return parse_status(self.link.command("Q"))

    def set_servos(self, q: np.ndarray) -> ServoFrame:
        """Joint angles (rad), clamped to the joint limits, as their nearest counts."""
        q = np.asarray(q, dtype=float)
        if q.shape != (4,) or not np.all(np.isfinite(q)):
            raise ValueError(f"servo command must be 4 finite angles (rad), got {q!r}")
        return self.set_servo_counts(self.codec.encode(q))

    def set_servo_counts(self, counts: np.ndarray) -> ServoFrame:
        """Whole PCA9685 counts (joint order), clipped to each servo's pulse range, in one S line."""
        counts = self.codec.clip_counts(np.asarray(counts))
        self.link.command("S", *self.codec.to_channels(counts))
        self.last_frame = ServoFrame(counts, self.codec.decode(counts))
        return self.last_frame

    def set_speed(self, v_m_s: float) -> tuple[int, int]:
        """Car speed (m/s, clamped, dead zone) -> the same signed PWM duty on both tracks."""
        duty, direction = self.params.motors.speed_to_pwm(v_m_s if np.isfinite(v_m_s) else 0.0)
        pwm = duty * direction
        self.link.command("M", pwm, pwm)
        return pwm, pwm

    def set_track_duties(self, left: int, right: int) -> tuple[int, int]:
        """Each track's signed PWM duty (-pwm_max..pwm_max, clamped): a check of the wiring,
        not a way to drive the car (`set_speed` is)."""
        top = self.params.motors.pwm_max
        duties = tuple(int(max(-top, min(top, round(float(d))))) for d in (left, right))
        self.link.command("M", *duties)
        return duties

    def stop(self) -> None:
        """Motors off; servos hold their last pulse."""
        self.link.command("M", 0, 0)


def open_uno(params: RobotParams, port: str, timeout_s: float, serial_log=None) -> Uno:
    """The Uno's driver on `port` (`timeout_s` a reply's wait, s; every line to the file
    `serial_log`, whose OSError is raised as it is)."""
    return Uno(SerialLink(port, timeout_s=timeout_s, log_path=serial_log), params)
