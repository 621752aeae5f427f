"""Command lines per second and round-trip latency against the emulated firmware (paced to
real time, so the 115200-baud wire is modelled), and bytes on the wire per 50 Hz servo
frame against the budget (11,520 bytes/s). Writes out/benchmarks/io.json.

Usage: python -m benchmarks.io [--n 300]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from pegbot.models import load_robot_params
from pegbot.robot_io.drivers import Uno
from pegbot.robot_io.emulator import Emulator
from pegbot.robot_io.protocol import encode
from pegbot.robot_io.serial_link import BAUD, SerialLink

from benchmarks._common import report

BYTES_PER_S = BAUD / 10  # 8N1: ten bits a byte


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300, help="commands per measurement (count)")
    ap.add_argument("--out", type=Path, help="JSON output path")
    args = ap.parse_args(argv)
    params = load_robot_params()
    frame_s = 1.0 / params.pca9685.frame_hz
    rows = []
    with Emulator(realtime=True) as emu:
        link = SerialLink(emu.pty, timeout_s=0.5)
        uno = Uno(link, params)
        uno.hello()
        rng = np.random.default_rng(0)
        qs = rng.uniform(params.limits.lower, params.limits.upper, (args.n, 4))
        for name, fn in (
            ("HELLO", lambda i: link.command("HELLO")),
            ("S (four servos)", lambda i: uno.set_servos(qs[i])),
            ("M (motors)", lambda i: uno.set_speed(0.1)),
        ):
            lat = []
            t0 = time.perf_counter()
            for i in range(args.n):
                t = time.perf_counter()
                fn(i)
                lat.append(time.perf_counter() - t)
            wall = time.perf_counter() - t0
            rows.append(
                {
                    "command": name,
                    "lines_per_s": args.n / wall,
                    "rtt_ms_median": float(np.median(lat) * 1e3),
                    "rtt_ms_p99": float(np.percentile(lat, 99) * 1e3),
                }
            )
        link.close()
    servo_line = encode(65535, "S", 512, 512, 512, 512)  # the longest servo line (counts)
    ack = b"ACK 65535*XX\n"
    motor_line = encode(65535, "M", -255, -255)
    frame_bytes = len(servo_line) + len(motor_line)
    extra = {
        "servo_line_bytes": len(servo_line),
        "servo_line_share_of_frame": len(servo_line) / BYTES_PER_S / frame_s,
        "servo_plus_motor_bytes_per_frame": frame_bytes,
        "servo_plus_motor_share_of_frame": frame_bytes / BYTES_PER_S / frame_s,
        "ack_bytes": len(ack),
        "budget_bytes_per_s": BYTES_PER_S,
    }
    report("io", rows, extra, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
