"""Firmware in the loop, with a fault: the mission through the real robot's host code and
pegbot-fw under simavr, on the simulated robot; at --at seconds (simulated) the USB cable is
pulled out (or another --fault), and the script prints how the robot came to rest: when the
board's drive was cut and the car stopped (s after the fault), how far the arm moved (rad),
and the last events of the run log. Needs gcc-avr, avr-libc, arduino-core-avr,
libsimavr-dev and libelf-dev.

    python examples/firmware_fault.py [--fault unplug] [--at 3.0] [--log RUN.jsonl]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from pegbot.models import load_robot_params
from pegbot.models.scenario import load_scenario
from pegbot.robot_io.exceptions import EmulatorError
from pegbot.robot_io.firmware_loop.loop import FAULT_KINDS, Fault
from pegbot.runs.sim_run import run_firmware_mission


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    kinds = [k for k in FAULT_KINDS if k != "noise"]
    ap.add_argument("--fault", choices=kinds, default="unplug", help="what goes wrong")
    ap.add_argument(
        "--at", type=float, default=3.0, help="when (s of simulated time; 3 s is during the search)"
    )
    ap.add_argument("--log", type=Path, help="the run log (JSON lines, SI units; default: a temporary file)")
    args = ap.parse_args(argv)
    if not args.at >= 0:
        ap.error("--at must be a time >= 0 s")
    params = load_robot_params()
    log = args.log or Path(tempfile.mkdtemp(prefix="pegbot-fault-")) / "run.jsonl"
    try:
        report = run_firmware_mission(
            params, load_scenario(), faults=[Fault(args.fault, args.at)], log_path=log
        )
    except EmulatorError as e:
        print(f"firmware_fault: {e}", file=sys.stderr)
        return 4
    f = report.fault or {}
    if not f.get("error"):
        print(f"the {args.fault} at {args.at} s changed nothing: mission success {report.success}")
        return 0
    off = "never" if f["motors_off_after_s"] is None else f"{f['motors_off_after_s']:.3f} s"
    moved, drift = f["arm_moved_rad"], f["arm_drift_rad"]
    print(f"fault: {args.fault} at {args.at:.3f} s; the host saw {f['error_kind']}: {f['error']}")
    print(f"drive cut after {off}, car stopped after {f['car_stopped_after_s']:.3f} s")
    print(f"arm moved {moved:.4f} rad while the host was silent, {drift:.5f} rad in its last 0.5 s")
    print(f"serial: {report.serial['lines']} lines sent, {report.serial['retries']} retries")
    print(f"run log {log}, last events: " + ", ".join(_last_events(log)))
    return 0


def _last_events(path: Path, n: int = 4) -> list[str]:
    import json

    return [json.loads(line)["event"] for line in path.read_text().splitlines()[-n:]]


if __name__ == "__main__":
    sys.exit(main())
