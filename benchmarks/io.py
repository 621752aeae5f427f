"""Command lines per second and round-trip latency against the emulated firmware (paced to
real time, so the wire's rate is modelled), at the firmware's default 1,000,000 baud and,
in the same run, at the 115,200 baud of the reference build; bytes on the wire per 50 Hz
servo frame against each rate's budget. Writes out/benchmarks/io.json.

Usage: python -m benchmarks.io [--n 300]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks._common import report
from pegbot.models import load_robot_params
from pegbot.robot_io.firmware_loop.emulator import Emulator
from pegbot.robot_io.hardware.drivers import Uno
from pegbot.robot_io.hardware.protocol import encode
from pegbot.robot_io.hardware.serial_link import BAUDS, SerialLink

REFERENCE_BAUD = 115_200


def measure(params, baud: int, n: int) -> list[dict]:
    """Round trips (ms) and lines per second of HELLO, S and M with firmware built at `baud`."""
    rows = []
    with Emulator(realtime=True, baud=baud) as emu:
        link = SerialLink(emu.pty, timeout_s=0.5, bauds=(baud,))
        uno = Uno(link, params)
        uno.handshake()
        rng = np.random.default_rng(0)
        qs = rng.uniform(params.limits.lower, params.limits.upper, (n, 4))
        for name, fn in (
            ("HELLO", lambda i: link.command("HELLO")),
            ("S (four servos)", lambda i: uno.set_servos(qs[i])),
            ("M (motors)", lambda i: uno.set_speed(0.1)),
        ):
            lat = []
            t0 = time.perf_counter()
            for i in range(n):
                t = time.perf_counter()
                fn(i)
                lat.append(time.perf_counter() - t)
            wall = time.perf_counter() - t0
            rows.append(
                {
                    "baud": baud,
                    "command": name,
                    "lines_per_s": n / wall,
                    "rtt_ms_median": float(np.median(lat) * 1e3),
                    "rtt_ms_p99": float(np.percentile(lat, 99) * 1e3),
                }
            )
        link.close()
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300, help="commands per measurement (count)")
    ap.add_argument("--out", type=Path, help="JSON output path")
    args = ap.parse_args(argv)
    params = load_robot_params()
    frame_s = 1.0 / params.pca9685.frame_hz
    rows = measure(params, BAUDS[0], args.n) + measure(params, REFERENCE_BAUD, args.n)
    by = {(r["baud"], r["command"]): r["rtt_ms_median"] for r in rows}
    for r in rows:
        r["rtt_vs_115200"] = r["rtt_ms_median"] / by[(REFERENCE_BAUD, r["command"])]
    servo_line = encode(65535, "S", 512, 512, 512, 512)  # the longest servo line (counts)
    ack = b"ACK 65535*XX\n"
    motor_line = encode(65535, "M", -255, -255)
    frame_bytes = len(servo_line) + len(motor_line)
    extra = {"servo_line_bytes": len(servo_line), "ack_bytes": len(ack)}
    for baud in (BAUDS[0], REFERENCE_BAUD):
        bytes_per_s = baud / 10  # 8N1: ten bits a byte
        extra[f"servo_line_share_of_frame_at_{baud}"] = len(servo_line) / bytes_per_s / frame_s
        extra[f"servo_plus_motor_share_of_frame_at_{baud}"] = frame_bytes / bytes_per_s / frame_s
    report("io", rows, extra, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
