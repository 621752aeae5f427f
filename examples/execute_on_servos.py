"""Plan an insertion and play it on the servos: the Uno firmware under simavr by default,
or a real board with --port. Afterwards, the PCA9685 counts the firmware wrote (read back
from the emulator's event log) are compared with the plan. Units: m, rad, s; pulse widths
in microseconds only at the servo boundary.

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
from pegbot.planning.verified import VerifiedPlanner
from pegbot.robot_io.drivers import Uno
from pegbot.robot_io.exceptions import RobotIOError
from pegbot.robot_io.plan_player import check_plan, play
from pegbot.robot_io.serial_link import SerialLink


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
            from pegbot.robot_io.emulator import Emulator

            emu = Emulator(realtime=True)
        uno = Uno(SerialLink(args.port or emu.pty, timeout_s=0.2, log_path=args.log), params)
        hello = uno.hello()
        sent = []
        n = play(samples, lambda q: sent.append(uno.set_servos(q)))
        uno.stop()
        uno.link.close()
    except RobotIOError as e:
        print(f"error: {e}", file=sys.stderr)
        return 4
    finally:
        if emu is not None:
            emu.stop()
    print(
        f"{hello['firmware']} protocol {hello['protocol']}: "
        f"played {n} frames at 50 Hz over {samples.t[-1]:.3f} s"
    )
    tick_us = params.pca9685.tick_s * 1e6
    planned = np.array([f.pulse_us for f in sent])
    print(f"  pulse widths {planned.min():.0f}-{planned.max():.0f} us; one PCA9685 count = {tick_us:.2f} us")
    if emu is not None:
        written = {}
        for _, _, (ch, c) in emu.events("SERVO"):
            written.setdefault(int(ch), []).append(int(c))
        last = np.array([written[cal.channel][-1] for cal in params.calibrations])
        expected = sent[-1].counts
        print(f"  last frame: firmware wrote counts {last.tolist()}, the plan asked {expected.tolist()}")
        print(f"  frames seen by the PCA9685: {min(len(v) for v in written.values())} per channel")
        if not np.array_equal(last, expected):
            print("  MISMATCH between the plan and what the firmware wrote", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
