"""`pegbot flash`: pegbot-fw built for robot.toml and uploaded to the Uno with avrdude."""

from __future__ import annotations

import sys

from pegbot.commands._common import (
    EXIT_DEVICE,
    EXIT_OK,
    emit,
    load_params,
)
from pegbot.commands.options import add_command, json_option
from pegbot.exceptions import UsageError


def avrdude_reason(output: str) -> str:
    """Why avrdude failed, from its output: the first line that says so (an error, a port it
    cannot open, a programmer that does not answer), not its sign-off "avrdude done"."""
    import re

    lines = [x.strip() for x in output.splitlines() if x.strip()]
    lines = [x for x in lines if not re.search(r"avrdude(\.exe)?(:)? done|thank you", x, re.I)]
    said = [x for x in lines if re.search(r"error|can't|cannot|not |fail|timeout|refused|denied", x, re.I)]
    return (said or lines or ["no output"])[0]


def avrdude_command(port: str, hex_path) -> list[str]:
    """avrdude's argument list that uploads `hex_path` to an Uno on `port` through its
    bootloader (115,200 baud): no shell, so no path is split at a space."""
    return ["avrdude", "-p", "atmega328p", "-c", "arduino", "-P", str(port), "-b", "115200", "-D",
            "-U", f"flash:w:{hex_path}:i"]  # fmt: skip


def cmd_flash(args) -> int:
    import shutil
    import subprocess

    from pegbot.robot_io.exceptions import EmulatorError
    from pegbot.robot_io.firmware_loop.emulator import build, make_vars

    params = load_params(args)
    if ":" in args.port:
        raise UsageError(f"--port {args.port!r}: avrdude cannot take a ':' in a port name")
    if not args.dry_run and shutil.which("avrdude") is None:
        raise UsageError("avrdude is not installed: sudo apt-get install avrdude (docs/hardware.md)")
    variables = make_vars(params)
    try:
        fw = build(variables, harness=False)
    except EmulatorError as e:
        raise UsageError(str(e)) from None
    if ":" in str(fw.hex):
        raise UsageError(
            f"the firmware's path {fw.hex} holds a ':' (avrdude splits there); set PEGBOT_CACHE_DIR"
        )
    cmd = avrdude_command(args.port, fw.hex)
    data = {"hex": str(fw.hex), "make_vars": variables, "command": cmd}
    if args.dry_run:
        emit(data, args.json, " ".join(cmd))
        return EXIT_OK
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        reason = avrdude_reason(f"{r.stderr}\n{r.stdout}")
        print(f"pegbot flash: error: avrdude failed on {args.port}: {reason}", file=sys.stderr)
        return EXIT_DEVICE
    emit(
        data,
        args.json,
        f"flashed pegbot-fw ({fw.hex}) to {args.port}; check it with pegbot ping --port {args.port}",
    )
    return EXIT_OK


def register(sub) -> None:
    p = add_command(
        sub,
        "flash",
        cmd_flash,
        "build pegbot-fw for robot.toml's servos and PCA9685 and upload it to the Uno with avrdude",
        json_option(),
    )
    p.add_argument("--port", required=True, help="the Uno's serial port (/dev/ttyACM0, say)")
    p.add_argument("--dry-run", action="store_true", help="build, print the avrdude command, upload nothing")
