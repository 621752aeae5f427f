"""Plan an insertion and play it on the servos: the Uno firmware under simavr by default,
or a real board with --port. Afterwards, the PCA9685 counts the firmware wrote (read back
from the emulator's event log) are compared with the plan's verified frames, and carried
through the servo codec, the servos' sag and the forward kinematics to where they put the
tool. Units: m, rad, s; PCA9685 counts only at the servo boundary.

    python examples/execute_on_servos.py                 # on the emulated Uno
    python examples/execute_on_servos.py --port /dev/ttyACM0
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from pegbot.models import load_robot_params
from pegbot.planning.exceptions import PlanningError
from pegbot.planning.plan_io import load_plan
from pegbot.planning.planner import VerifiedPlanner
from pegbot.robot_io.exceptions import RobotIOError
from pegbot.robot_io.hardware.plan_player import check_plan, play
from pegbot.stations import open_station


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hole", nargs=3, type=float, default=[0.0, -0.25, 0.05], help="hole mouth in B (m)")
    ap.add_argument("--axis", nargs=3, type=float, default=[0.0, -1.0, 0.0], help="hole axis, into the hole")
    ap.add_argument("--port", help="serial port of a real Uno (default: start the emulated one)")
    ap.add_argument("--log", type=Path, help="JSONL log of every line sent and received")
    args = ap.parse_args(argv)
    params = load_robot_params()
    planner = VerifiedPlanner(params)
    try:
        vp = planner.plan(args.hole, args.axis)
    except PlanningError as e:
        print(f"infeasible: {e}", file=sys.stderr)
        return 3
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "plan.json"
        path.write_text(json.dumps(planner.to_json(vp)))
        samples = load_plan(path)
    problems = check_plan(samples, params)
    if problems:
        print("refusing the plan: " + "; ".join(problems), file=sys.stderr)
        return 3
    emu = None
    try:
        if args.port is None:
            from pegbot.robot_io.firmware_loop.emulator import Emulator

            emu = Emulator(realtime=True)
        handle = open_station(
            params, "hardware", start=None, port=args.port or emu.pty, timeout_s=0.2, serial_log=args.log
        )
        with handle:
            uno = handle.board
            hello = uno.handshake()
            n = play(samples, uno.set_servo_counts)
            uno.stop()
    except RobotIOError as e:
        print(f"error: {e}", file=sys.stderr)
        return 4
    finally:
        if emu is not None:
            emu.stop()
    rate = params.pca9685.frame_hz
    print(
        f"{hello['firmware']} protocol {hello['protocol']}: "
        f"played {n} frames at {rate:g} Hz over {samples.t[-1]:.3f} s"
    )
    codec = uno.codec
    print(
        f"  counts {samples.frame_counts.min()}-{samples.frame_counts.max()}; one PCA9685 count = "
        f"{codec.pca.tick_s * 1e6:.2f} us"
    )
    if emu is not None:
        written = {}
        for _, _, (ch, c) in emu.events("SERVO"):
            written.setdefault(int(ch), []).append(int(c))
        got = np.array([written[int(ch)][-n:] for ch in codec.channels]).T  # (n, 4), joint order
        same = np.array_equal(got, samples.frame_counts)
        print(f"  the PCA9685 received {'exactly' if same else 'NOT'} the {n} frames that were verified")
        # the tool where those counts put it, the servos' sag included, against the plan
        sag = planner.quantizer.sag(
            vp.frames.q_planned, vp.plan.evaluate(vp.frames.t, 1), vp.plan.evaluate(vp.frames.t, 2)
        )
        kin = planner.quantizer.kin
        err = np.linalg.norm(
            kin.tool_point(codec.decode(got) - sag) - kin.tool_point(vp.frames.q_planned), axis=1
        )
        worst = float(err[vp.frames.on_line].max())
        print(
            f"  tool off its planned path inside the hole: {worst * 1000:.3f} mm "
            f"(the plan's quantisation figure {vp.frames.insertion_error_m * 1000:.3f} mm)"
        )
        if not same:
            print("  MISMATCH between the plan and what the PCA9685 received", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
