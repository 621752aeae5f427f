"""`pegbot render` and `sim`: the simulated camera and the mission in simulation (m, rad, s)."""

from __future__ import annotations

import json
import sys

from pegbot.commands._common import (
    EXIT_DEVICE,
    EXIT_MISSION_FAILED,
    EXIT_OK,
    add_record_arg,
    add_viz_args,
    check_output_file,
    check_scenario_reach,
    check_tap_outputs,
    close_tap,
    device_errors,
    finite_float,
    load_params,
    load_scenario_arg,
    run_tap,
    write_atomic,
)
from pegbot.commands.options import add_command, json_option, serial_log_option
from pegbot.exceptions import UsageError


def cmd_sim(args) -> int:
    from pegbot.preview import look_at_run, shared_meshcat
    from pegbot.runs.sim_run import run_firmware_mission, run_sim_mission

    params = load_params(args)
    if args.html:
        check_output_file(args.html, "preview", (".html",))
    check_tap_outputs(args)
    scenario = load_scenario_arg(args.scenario, params)
    if args.seed is not None:
        scenario = scenario.with_changes(seed=args.seed)
    faults = _firmware_faults(args)
    planner = check_scenario_reach(params, scenario)  # the run plans with it too
    tap = run_tap(args, params)  # opened once every input is checked
    meshcat = None
    if args.html or args.live:
        meshcat = shared_meshcat()
        meshcat.Delete()
    if args.live:
        print(f"pegbot sim: live view at {meshcat.web_url()}", file=sys.stderr, flush=True)
    if args.firmware:
        try:
            report = run_firmware_mission(
                params,
                scenario,
                faults=faults,
                log_path=args.log,
                serial_log=args.serial_log,
                meshcat=meshcat,
                boot_delay_s=args.boot_delay,
                tap=tap,
                planner=planner,
            )
        except OSError as e:
            raise UsageError(f"cannot write a log: {e.strerror or e} ({e.filename})") from None
        except device_errors() as e:  # the emulator itself (not a fault in the run)
            print(f"pegbot sim: error: {e}", file=sys.stderr)
            return EXIT_DEVICE
    else:
        report = run_sim_mission(
            params, scenario, log_path=args.log, meshcat=meshcat, tap=tap, planner=planner
        )
    if tap is not None:
        close_tap(tap, "sim")
    if args.html:
        look_at_run(meshcat, scenario.p_WH())
        page = meshcat.StaticHtml()
        write_atomic(args.html, lambda tmp: tmp.write_text(page))
    data = report.to_json()
    data.pop("contacts", None)
    if args.json:
        print(json.dumps(data))
    else:
        print(_sim_summary(data))
    if report.device_failed:
        print(f"pegbot sim: error: {report.fault['error']}", file=sys.stderr)
        return EXIT_DEVICE
    return EXIT_OK if report.success else EXIT_MISSION_FAILED


def _firmware_faults(args) -> list:
    """The --fault list, parsed; --firmware's options checked (they need it, in range)."""
    if not args.firmware and (args.serial_log or args.boot_delay is not None):
        raise UsageError("--serial-log and --boot-delay need --firmware")
    if args.boot_delay is not None and not 0 <= args.boot_delay <= 10:
        raise UsageError(f"--boot-delay must be in [0, 10] s, got {args.boot_delay}")
    if not args.fault:
        return []
    if not args.firmware:
        raise UsageError("--fault needs --firmware (faults are injected on the emulated board's wire)")
    from pegbot.robot_io.firmware_loop.loop import Fault

    try:
        return [Fault.parse(text) for text in args.fault]
    except ValueError as e:
        raise UsageError(str(e)) from None


def _mm(x) -> str:
    return "n/a" if x is None else f"{x * 1000:.2f} mm"


def _sim_summary(data: dict) -> str:
    verdict = "SUCCESS" if data["success"] else f"FAILED ({data['reason']})"
    phases = ", ".join(
        f"{p['name']} {p['t_start']:.1f}-{(p['t_end'] if p['t_end'] is not None else p['t_start']):.1f} s"
        for p in data["phases"]
    )
    text = (
        f"mission: {verdict}\n  phases: {phases}\n"
        f"  hole estimate error {_mm(data['hole_estimate_error_m'])}, "
        f"insertion lateral error {_mm(data['insertion_error_m'])}, "
        f"the peg's smallest gap to the hole's wall {_mm(data.get('wall_gap_m'))}\n"
        f"  {data['sim_time_s']:.1f} s simulated in {data['wall_time_s']:.1f} s"
    )
    if "serial" in data:
        s = data["serial"]
        text += f"\n  serial: {s['lines']} lines sent, {s['errors']} errors, {s['retries']} retries"
    f = data.get("fault")
    if f and f.get("error"):
        off = f["motors_off_after_s"]
        text += (
            f"\n  after the fault: motors off after {'never' if off is None else f'{off:.2f} s'}, "
            f"car stopped after {f['car_stopped_after_s']:.2f} s, arm moved {f['arm_moved_rad']:.4f} rad"
        )
    return text


def register(sub) -> None:
    p = add_command(
        sub,
        "sim",
        cmd_sim,
        "run the whole mission in simulation (m, rad, s)",
        json_option(),
        serial_log_option(),
        needs="simulated",
    )
    p.add_argument(
        "--scenario", metavar="FILE", help="scenario TOML (m, rad; default: the built-in scenario)"
    )
    p.add_argument("--seed", type=int, help="override the scenario's seed (integer)")
    p.add_argument("--html", metavar="PREVIEW.html", help="save the Meshcat recording of the run")
    p.add_argument(
        "--log", metavar="RUN.jsonl", help="write the run log (JSON lines, SI units) as the run goes"
    )
    p.add_argument("--live", action="store_true", help="show the run live in Meshcat (prints its URL)")
    add_record_arg(p)
    add_viz_args(p)
    p.add_argument(
        "--firmware",
        action="store_true",
        help="firmware in the loop: the real robot's host code and pegbot-fw under simavr drive the "
        "simulated robot, on the simulation's clock (needs the firmware toolchain and libsimavr)",
    )
    p.add_argument(
        "--fault",
        action="append",
        metavar="KIND@T",
        help="with --firmware, inject a fault at T s of simulated time: unplug, reset, stall, "
        "noise:RATE (bytes corrupted with probability RATE per byte, from T on), camera-timeout, "
        "camera-lost (repeatable)",
    )
    p.add_argument(
        "--boot-delay",
        type=finite_float,
        metavar="S",
        help="with --firmware, the bootloader's wait after the port opens (s; default 1.0, a stock Uno's)",
    )
