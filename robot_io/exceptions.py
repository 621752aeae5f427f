"""Errors raised by `robot_io`. Each says what happened and what to do."""

from __future__ import annotations

from pegbot.models.exceptions import EXIT_DEVICE, EXIT_FAILED, EXIT_USAGE, PegbotError


class RobotIOError(PegbotError):
    """Base of every error raised by `robot_io`: a device that is not there or does not
    answer (exit 4)."""

    exit_status = EXIT_DEVICE


class UnknownPartError(RobotIOError):
    """robot.toml names a part kind (or a board) that no module has registered.

    Attributes:
        name: the kind named.
        role: its role ("actuators", "base", "camera", "board"; None: any).
        known: the kinds of that role there are.
    """

    exit_status = EXIT_USAGE

    def __init__(self, name: str, role: str | None, known: list[str]):
        self.name, self.role, self.known = name, role, list(known)
        what = f"{role} kind" if role else "part kind"
        super().__init__(
            f"no {what} named {name!r} (known: {', '.join(self.known) or 'none'}); "
            "`pegbot robots` lists them, and a plug-in registers its own (pegbot.robot_io.parts)"
        )


class StationClosedError(RobotIOError):
    """The simulated station was closed: its camera's world and noise are freed."""

    exit_status = EXIT_FAILED

    def __init__(self, what: str):
        self.what = what
        super().__init__(f"cannot {what}: the simulated station was closed; build a new one")


class PortNotFoundError(RobotIOError):
    """The serial port does not exist or cannot be opened; lists the ports that do."""

    def __init__(self, port: str, available: list[str], reason: str = "cannot be opened"):
        self.port, self.available = port, available
        listing = ", ".join(available) if available else "none found"
        super().__init__(f"serial port {port!r} {reason}; ports on this machine: {listing}")


class DeviceTimeoutError(RobotIOError):
    """No valid reply to a command after every retry."""

    def __init__(
        self,
        port: str,
        command: str,
        attempts: int,
        timeout_s: float,
        baud: int | tuple[int, ...] | None = None,
        heard: list[str] | tuple[str, ...] = (),
    ):
        self.port, self.command, self.attempts, self.timeout_s = port, command, attempts, timeout_s
        self.baud, self.heard = baud, tuple(heard)
        rates = baud if isinstance(baud, tuple) else (baud,) if baud else ()
        at = f" at {' and '.join(str(b) for b in rates)} baud" if rates else ""
        if self.heard:
            garbled = sum(h == "a garbled reply" or " CHECKSUM" in h or " SYNTAX" in h for h in self.heard)
            came = "; came back instead: " + ", ".join(dict.fromkeys(self.heard))
            hint = (
                f" ({garbled} of {len(self.heard)} corrupted: noise on the line? check the USB "
                "cable, its length and the motors' ground)"
                if garbled
                else ""
            )
            msg = f"no reply from {port} to {command!r} after {attempts} attempts of {timeout_s:.3f} s"
            msg += f"{at}{came}{hint}"
        else:
            msg = (
                f"no reply from {port} to {command!r} after {attempts} attempts of {timeout_s:.3f} s{at}; "
                "is the board powered and flashed with pegbot-fw (1,000,000 baud, or 115,200)?"
            )
        super().__init__(msg)


class LinkNoiseError(RobotIOError):
    """Too many of the serial line's recent exchanges came back corrupted to keep timing
    servo frames on it."""

    def __init__(self, port: str, corrupted: int, window: int, max_share: float):
        self.port, self.corrupted, self.window, self.max_share = port, corrupted, window, max_share
        super().__init__(
            f"the serial line to {port} is noisy: {corrupted} of the last {window} exchanges came back "
            f"corrupted (more than {max_share:.0%}); stopping. Check the USB cable (short, shielded, "
            "away from the motor wires) and that the motors' supply shares the Uno's ground"
        )


class DeviceLostError(RobotIOError):
    """The device disappeared (unplugged, emulator stopped) while in use."""

    def __init__(self, port: str, reason: str):
        self.port = port
        super().__init__(
            f"lost the device on {port}: {reason}; the motors stop on the board's 300 ms watchdog"
        )


class DeviceRejectedError(RobotIOError):
    """The device answered ERR."""

    def __init__(self, command: str, reason: str):
        self.command, self.reason = command, reason
        super().__init__(f"the device rejected {command!r}: {reason}")


class DeviceResetError(DeviceRejectedError):
    """The board restarted under the host (a brown-out, a reset): it refuses servo and motor
    lines until it is greeted again, so that nothing is sent to it blind."""

    def __init__(self, port: str, command: str):
        self.port = port
        DeviceRejectedError.__init__(self, command, "RESET")
        self.args = (
            f"the board on {port} restarted (a brown-out or a reset: check the servos' supply); "
            "its servo outputs are off and the motors stopped; run the command again",
        )

    def __str__(self) -> str:
        return self.args[0]


class FirmwareMismatchError(RobotIOError):
    """The board answers, but not as pegbot-fw of this host's protocol version."""

    def __init__(self, port: str, firmware: str, protocol, expected: int):
        self.port, self.firmware, self.protocol, self.expected = port, firmware, protocol, expected
        super().__init__(
            f"the board on {port} runs {firmware!r} protocol {protocol}; this pegbot needs pegbot-fw "
            f"protocol {expected}: flash it (make -C robot_io/hardware/firmware flash PORT={port})"
        )


class EmulatorError(RobotIOError):
    """The firmware emulator cannot be built or started."""


class CameraTimeoutError(RobotIOError):
    """The camera gave no frame in time while the robot was running."""

    def __init__(self, timeout_s: float):
        self.timeout_s = timeout_s
        super().__init__(
            f"no camera frame within {timeout_s:.1f} s; check the camera's USB 3 cable and port "
            "(`rs-enumerate-devices` lists it), then run again"
        )


class CameraLostError(RobotIOError):
    """The camera failed while the robot was running (unplugged, USB error)."""

    def __init__(self, camera: str, reason: str):
        self.camera, self.reason = camera, reason
        super().__init__(f"the camera ({camera}) failed: {reason}; reconnect it and run again")
