"""The `pegbot` command line. Units: m, rad, s (degrees only with --degrees)."""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from models import ModelError, load_robot_params
from pegbot.exceptions import PegbotError, UsageError
from planning.exceptions import InvalidInputError, OutsideJointLimitsError, UnreachableError
from planning.kinematics import ArmKinematics

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_UNREACHABLE = 3
EXIT_DEVICE = 4


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message: str) -> None:  # noqa: D102
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_USAGE)


def _emit(data: dict, as_json: bool, text: str) -> None:
    print(json.dumps(data) if as_json else text)


def _angles(values: Sequence[float], degrees: bool) -> np.ndarray:
    q = np.array(values, dtype=float)
    return np.radians(q) if degrees else q


def _kinematics(args) -> ArmKinematics:
    return ArmKinematics.from_params(load_robot_params(args.params))


# --------------------------------------------------------------------- commands
def cmd_fk(args) -> int:
    k = _kinematics(args)
    q = _angles(args.q, args.degrees)
    X = k.fk(q)
    data = {"p_BE": X[:3, 3].tolist(), "phi": float(k.pitch(q)), "X_BE": X.tolist()}
    p = X[:3, 3]
    text = f"p_BE = [{p[0]:.6f}, {p[1]:.6f}, {p[2]:.6f}] m, phi = {data['phi']:.6f} rad\n" + "\n".join(
        "  " + " ".join(f"{v: .6f}" for v in row) for row in X
    )
    _emit(data, args.json, text)
    return EXIT_OK


def _solution_json(s) -> dict:
    return {"q": s.q.tolist(), "within_limits": s.within_limits, "branch": s.branch}


def cmd_ik(args) -> int:
    k = _kinematics(args)
    p = np.array(args.xyz, dtype=float)
    near = _angles(args.near, args.degrees) if args.near is not None else None
    try:
        if args.phi is None:
            res = k.ik_free_pitch(p)
            if near is not None:
                res = k.ik(p, res.phi, near)
        else:
            phi = math.radians(args.phi) if args.degrees else args.phi
            res = k.ik(p, phi, near)
    except UnreachableError as e:
        _emit({"error": "unreachable", "message": str(e), "miss_m": e.miss_m}, args.json, f"error: {e}")
        return EXIT_UNREACHABLE
    except OutsideJointLimitsError as e:
        data = {
            "error": "outside_limits",
            "message": str(e),
            "excess_rad": e.excess_rad,
            "solutions": [_solution_json(s) for s in e.solutions],
        }
        _emit(data, args.json, f"error: {e}")
        return EXIT_UNREACHABLE
    out = np.degrees(res.q) if args.degrees else res.q
    unit = "deg" if args.degrees else "rad"
    data = {
        "q": res.q.tolist(),
        "phi": res.phi,
        "branch": res.branch,
        "solutions": [_solution_json(s) for s in res.solutions],
    }
    lines = [f"q = [{', '.join(f'{v:.6f}' for v in out)}] {unit} ({res.branch}, phi = {res.phi:.6f} rad)"]
    for s in res.solutions:
        qs = np.degrees(s.q) if args.degrees else s.q
        mark = "within limits" if s.within_limits else "outside limits"
        lines.append(f"  {s.branch:17s} [{', '.join(f'{v:.6f}' for v in qs)}] {unit}  {mark}")
    _emit(data, args.json, "\n".join(lines))
    return EXIT_OK


def cmd_model(args) -> int:
    params = load_robot_params(args.params)
    out = Path(args.urdf)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(params.arm_urdf, out)
    except OSError as e:
        raise UsageError(f"cannot write {out}: {e.strerror or e}") from None
    print(f"wrote {out} (from {params.arm_urdf})")
    return EXIT_OK


# --------------------------------------------------------------------- parser
def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


Registrar = Callable[[argparse._SubParsersAction, argparse.ArgumentParser], None]


def _register_kinematics(sub, common) -> None:
    p = sub.add_parser("fk", parents=[common], help="forward kinematics: joint angles -> tool pose (m, rad)")
    p.add_argument(
        "q", nargs=4, type=_finite_float, metavar="Q", help="joint angles q1..q4 (rad; deg with --degrees)"
    )
    p.add_argument("--degrees", action="store_true", help="angles in degrees instead of rad")
    p.add_argument("--json", action="store_true", help="print JSON {p_BE (m), phi (rad), X_BE (4x4, m)}")
    p.set_defaults(func=cmd_fk)

    p = sub.add_parser(
        "ik", parents=[common], help="inverse kinematics: tool point (m) -> every branch (rad)"
    )
    p.add_argument(
        "xyz", nargs=3, type=_finite_float, metavar="X", help="tool point X Y Z in the base frame B (m)"
    )
    p.add_argument(
        "--phi",
        type=_finite_float,
        help="tool pitch q2+q3+q4 (rad; deg with --degrees); "
        "default: the pitch with the best joint-limit margin",
    )
    p.add_argument(
        "--near",
        nargs=4,
        type=_finite_float,
        metavar="Q",
        help="choose the solution nearest these angles (rad)",
    )
    p.add_argument("--degrees", action="store_true", help="angles (--phi, --near, output) in degrees")
    p.add_argument(
        "--json", action="store_true", help="print JSON {q (rad), solutions: [{q, within_limits, branch}]}"
    )
    p.set_defaults(func=cmd_ik)

    p = sub.add_parser("model", parents=[common], help="write the arm's URDF in use (lengths m, masses kg)")
    p.add_argument(
        "--urdf", required=True, metavar="PATH", help="where to write the URDF (lengths in m, masses in kg)"
    )
    p.set_defaults(func=cmd_model)


def cmd_plan(args) -> int:
    from planning.exceptions import InfeasiblePlanError
    from planning.plan_io import plot_plan
    from planning.verified import VerifiedPlanner

    params = load_robot_params(args.params)
    planner = VerifiedPlanner(params)
    q_from = np.array(args.q_from) if args.q_from is not None else None
    try:
        vp = planner.plan(args.hole, args.axis, q_from, standoff_m=args.standoff, depth_m=args.depth)
    except InfeasiblePlanError as e:
        _emit(e.to_json(), args.json, f"infeasible: {e}")
        return EXIT_UNREACHABLE
    data = planner.to_json(vp)
    for path, what in ((args.out, "plan"), (args.plot, "plot")):
        if path is None:
            continue
        try:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            if what == "plan":
                Path(path).write_text(json.dumps(data))
            else:
                plot_plan(data, path, params.joint_names)
        except OSError as e:
            raise UsageError(f"cannot write {path}: {e.strerror or e}") from None
    if args.html:
        from pegbot.preview import write_plan_preview

        write_plan_preview(params, vp.plan, args.html)
    if args.json:
        print(json.dumps(data))
    else:
        r = data["peak_ratio"]
        print(
            f"feasible plan: {data['duration_s']:.3f} s ({vp.plan.branch}, pitch {vp.plan.phi:.4f} rad)\n"
            + "".join(
                f"  {p['name']:9s} {p['t_start']:7.3f} -> {p['t_end']:7.3f} s\n" for p in data["phases"]
            )
            + f"  peak/limit: velocity {r['velocity']:.3f}, acceleration {r['acceleration']:.3f}, "
            f"torque {r['torque']:.3f}\n"
            f"  insertion deviation {data['insertion_deviation_m'] * 1000:.2e} mm; PCA9685 quantisation "
            f"{data['quantisation_error_m'] * 1000:.3f} mm; clearance {data['clearance_m'] * 1000:.1f} mm"
            + "".join(f"\n  wrote {p}" for p in (args.out, args.plot, args.html) if p)
        )
    return EXIT_OK


def _register_plan(sub, common) -> None:
    p = sub.add_parser(
        "plan", parents=[common], help="plan, verify and sample a time-optimal insertion (m, rad, s)"
    )
    p.add_argument(
        "--hole",
        nargs=3,
        type=_finite_float,
        required=True,
        metavar="X",
        help="centre of the hole's mouth in the base frame B (m)",
    )
    p.add_argument(
        "--axis",
        nargs=3,
        type=_finite_float,
        metavar="A",
        help="hole axis, into the hole (unitless; default: horizontal radial, pitch free within 0.2 rad)",
    )
    p.add_argument(
        "--from",
        dest="q_from",
        nargs=4,
        type=_finite_float,
        metavar="Q",
        help="start (and end) configuration (rad; default: the home pose of robot.toml)",
    )
    p.add_argument(
        "--standoff", type=_finite_float, default=0.04, help="pre-insert distance from the mouth (m)"
    )
    p.add_argument("--depth", type=_finite_float, default=0.025, help="insertion depth (m)")
    p.add_argument("--json", action="store_true", help="print the plan as JSON (SI units)")
    p.add_argument("--out", metavar="PLAN.json", help="write the plan JSON for `pegbot execute`")
    p.add_argument("--plot", metavar="PLOT.png", help="plot q (rad), qd (rad/s), tau (N m) against limits")
    p.add_argument(
        "--html", metavar="PREVIEW.html", help="write a Meshcat preview of the plan (self-contained HTML)"
    )
    p.set_defaults(func=cmd_plan)


def cmd_detect(args) -> int:
    import cv2

    from perception.annotate import annotate
    from perception.exceptions import ImageReadError
    from perception.geometry import estimate_hole
    from perception.hough import make_backend
    from perception.sources import read_color, read_depth
    from perception.target import TargetDetector

    params = load_robot_params(args.params)
    intr = params.camera.intrinsics
    try:
        color = read_color(args.image)
        depth = read_depth(args.depth, color.shape[:2], params.camera.depth_unit_m) if args.depth else None
    except ImageReadError as e:
        raise UsageError(str(e)) from None
    if depth is not None and color.shape[:2] != (intr.height, intr.width):
        raise UsageError(
            f"{args.image}: {color.shape[1]}x{color.shape[0]} px, but the camera's intrinsics are for "
            f"{intr.width}x{intr.height}; back-projection needs images of that size"
        )
    detection = TargetDetector(make_backend(args.backend)).detect(color)
    target = None
    if detection.target is not None:
        target = detection.target.to_json()
        if depth is not None:
            hole = estimate_hole(detection.target, depth, intr)
            if hole is not None:
                target["p_C"] = hole.p_C.tolist()
                target["n_C"] = hole.n_C.tolist()
    data = {
        "found": detection.found,
        "target": target,
        "circles": [{"uv": [c.u, c.v], "r": c.r} for c in detection.circles],
        "elapsed_s": detection.elapsed_s,
    }
    if args.annotate:
        if not cv2.imwrite(str(args.annotate), annotate(color, detection)):
            raise UsageError(f"cannot write {args.annotate}")
    if target is None:
        text = f"no target ({len(detection.circles)} circles, {detection.elapsed_s * 1000:.1f} ms)"
    else:
        text = (
            f"target at ({target['uv'][0]:.2f}, {target['uv'][1]:.2f}) px, rings "
            f"{', '.join(f'{r:.1f}' for r in target['radii_px'])} px, confidence {target['confidence']:.2f}"
        )
        if "p_C" in target:
            text += f"\n  hole p_C = [{', '.join(f'{v:.4f}' for v in target['p_C'])}] m, axis n_C = " + (
                f"[{', '.join(f'{v:.3f}' for v in target['n_C'])}]"
            )
    _emit(data, args.json, text)
    return EXIT_OK


def _register_detect(sub, common) -> None:
    p = sub.add_parser(
        "detect", parents=[common], help="find the three-ring target in an image (px; m with depth)"
    )
    p.add_argument("image", help="colour or grey PNG/JPEG")
    p.add_argument(
        "--depth", metavar="DEPTH.png", help="16-bit depth PNG in mm (0 = invalid), aligned to the image"
    )
    p.add_argument(
        "--backend",
        choices=["hough", "opencv"],
        default="hough",
        help="circle finder: the seed's Hough transform or cv2.HoughCircles",
    )
    p.add_argument("--json", action="store_true", help="print JSON (uv and radii in px, p_C in m)")
    p.add_argument("--annotate", metavar="OUT.png", help="write the image with what was found drawn on it")
    p.set_defaults(func=cmd_detect)


def _scenario(path):
    from models.scenario import load_scenario

    return load_scenario(path)


def cmd_render(args) -> int:
    import cv2

    from robot_io.sim_station import SimCameraSource, build_sim_station, make_simulator

    params = load_robot_params(args.params)
    scenario = _scenario(args.scenario)
    q = np.array(args.q) if args.q is not None else params.home_q
    if not params.limits.contains(q):
        raise UsageError(f"--q {q.tolist()} rad is outside the joint limits")
    station = build_sim_station(params, scenario, q0=q)
    sim, context = make_simulator(station, q)
    frame = SimCameraSource(station, sim, context).read()
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"cannot create {out}: {e.strerror or e}") from None
    from perception.sources import write_depth

    cv2.imwrite(str(out / "color.png"), frame.color)
    write_depth(out / "depth.png", frame.depth_m, params.camera.depth_unit_m)
    X_WC = station.X_WC_true(context)
    info = {"q": q.tolist(), "t": frame.t, "X_WC": X_WC.tolist(), "p_WH": scenario.p_WH().tolist()}
    (out / "camera.json").write_text(json.dumps(info, indent=2))
    print(f"wrote {out / 'color.png'}, {out / 'depth.png'} (16-bit mm) and {out / 'camera.json'}")
    return EXIT_OK


def _register_render(sub, common) -> None:
    p = sub.add_parser(
        "render", parents=[common], help="render the simulated camera's colour and depth (mm) images"
    )
    p.add_argument(
        "--scenario", metavar="FILE", help="scenario TOML (m, rad; default: the built-in scenario)"
    )
    p.add_argument(
        "--q", nargs=4, type=_finite_float, metavar="Q", help="arm configuration (rad; default: home)"
    )
    p.add_argument("--out", default="out/render", metavar="DIR", help="output folder (default: out/render)")
    p.set_defaults(func=cmd_render)


def cmd_sim(args) -> int:
    from pegbot.preview import look_at_run, shared_meshcat
    from pegbot.sim_run import run_sim_mission

    params = load_robot_params(args.params)
    scenario = _scenario(args.scenario)
    if args.seed is not None:
        scenario = scenario.with_changes(seed=args.seed)
    meshcat = None
    if args.html or args.live:
        meshcat = shared_meshcat()
        meshcat.Delete()
    if args.live:
        print(f"pegbot sim: live view at {meshcat.web_url()}", file=sys.stderr, flush=True)
    report = run_sim_mission(params, scenario, log_path=args.log, meshcat=meshcat)
    if args.html:
        look_at_run(meshcat, scenario.p_WH())
        html = Path(args.html)
        try:
            html.parent.mkdir(parents=True, exist_ok=True)
            html.write_text(meshcat.StaticHtml())
        except OSError as e:
            raise UsageError(f"cannot write {html}: {e.strerror or e}") from None
    data = report.to_json()
    data.pop("contacts", None)
    if args.json:
        print(json.dumps(data))
    else:
        print(_sim_summary(data))
    return EXIT_OK


def _mm(x) -> str:
    return "n/a" if x is None else f"{x * 1000:.2f} mm"


def _sim_summary(data: dict) -> str:
    verdict = "SUCCESS" if data["success"] else f"FAILED ({data['reason']})"
    phases = ", ".join(f"{p['name']} {p['t_start']:.1f}-{p['t_end']:.1f} s" for p in data["phases"])
    return (
        f"mission: {verdict}\n  phases: {phases}\n"
        f"  hole estimate error {_mm(data['hole_estimate_error_m'])}, "
        f"insertion lateral error {_mm(data['insertion_error_m'])}\n"
        f"  {data['sim_time_s']:.1f} s simulated in {data['wall_time_s']:.1f} s"
    )


def _register_sim(sub, common) -> None:
    p = sub.add_parser("sim", parents=[common], help="run the whole mission in simulation (m, rad, s)")
    p.add_argument(
        "--scenario", metavar="FILE", help="scenario TOML (m, rad; default: the built-in scenario)"
    )
    p.add_argument("--seed", type=int, help="override the scenario's seed (integer)")
    p.add_argument("--json", action="store_true", help="print the result as JSON (m, s)")
    p.add_argument("--html", metavar="PREVIEW.html", help="save the Meshcat recording of the run")
    p.add_argument(
        "--log", metavar="RUN.jsonl", help="write the run log (JSON lines, SI units) as the run goes"
    )
    p.add_argument("--live", action="store_true", help="show the run live in Meshcat (prints its URL)")
    p.set_defaults(func=cmd_sim)


def _device_errors():
    from robot_io.exceptions import RobotIOError

    return RobotIOError


def cmd_emulate(args) -> int:
    import signal

    from robot_io.emulator import Emulator

    with Emulator(realtime=not args.free_running, log_path=args.log) as emu:
        print(f"PTY {emu.pty}", flush=True)
        print(
            f"pegbot emulate: pegbot-fw under simavr; event log {emu.log_path}; Ctrl-C to stop",
            file=sys.stderr,
        )
        signal.signal(signal.SIGTERM, lambda *a: (_ for _ in ()).throw(KeyboardInterrupt()))
        try:
            while emu.alive():
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
    return EXIT_OK


def _open_uno(args, params):
    from robot_io.drivers import Uno
    from robot_io.serial_link import SerialLink

    link = SerialLink(args.port, timeout_s=args.timeout, log_path=getattr(args, "log", None))
    return Uno(link, params)


def cmd_ping(args) -> int:
    params = load_robot_params(args.params)
    try:
        uno = _open_uno(args, params)
        hello = uno.hello()
        status = uno.status()
    except _device_errors() as e:
        print(f"pegbot ping: error: {e}", file=sys.stderr)
        return EXIT_DEVICE
    data = {"firmware": hello["firmware"], "protocol": hello["protocol"], "status": status}
    _emit(
        data, args.json, f"{hello['firmware']} protocol {hello['protocol']} on {args.port}; status {status}"
    )
    uno.link.close()
    return EXIT_OK


def cmd_execute(args) -> int:
    from planning.plan_io import PlanFileError, load_plan
    from robot_io.drivers import ServoMapper
    from robot_io.plan_player import check_plan, play, servo_frames
    from robot_io.protocol import encode

    params = load_robot_params(args.params)
    try:
        samples = load_plan(args.plan)
    except PlanFileError as e:
        raise UsageError(str(e)) from None
    problems = check_plan(samples, params)
    if problems:
        print(f"pegbot execute: refusing {args.plan}: " + "; ".join(problems), file=sys.stderr)
        return EXIT_UNREACHABLE
    if args.dry_run:
        mapper = ServoMapper(params)
        t, q = servo_frames(samples)
        for k, (ti, qi) in enumerate(zip(t, q, strict=True)):
            pulses = mapper.frame(qi).channel_pulse_us
            print(f"{ti:8.3f} s  " + encode(k % 65536 + 1, "S", *pulses).decode().strip())
        print(f"{len(t)} frames at 50 Hz over {samples.t[-1]:.3f} s (dry run: nothing sent)")
        return EXIT_OK
    try:
        uno = _open_uno(args, params)
        uno.hello()
        n = play(samples, uno.set_servos)
        uno.stop()
    except _device_errors() as e:
        print(f"pegbot execute: error: {e}", file=sys.stderr)
        return EXIT_DEVICE
    print(f"played {n} servo frames at 50 Hz over {samples.t[-1]:.3f} s on {args.port}")
    return EXIT_OK


def cmd_run(args) -> int:
    from pegbot.mission import Mission, MissionConfig
    from pegbot.runlog import RunLog
    from perception.exceptions import PerceptionError
    from perception.sources import FolderSource, RealSenseSource
    from robot_io.hw_station import HardwareMissionStation

    params = load_robot_params(args.params)
    try:
        camera = RealSenseSource() if args.camera == "realsense" else FolderSource(args.camera)
    except PerceptionError as e:
        raise UsageError(str(e)) from None
    log = RunLog(args.log)
    station = None
    try:
        uno = _open_uno(args, params)
        uno.hello()
        station = HardwareMissionStation(uno, params, camera)
        config = MissionConfig(search_timeout_s=args.search_timeout)
        result = Mission(station, params, log, config).run()
    except KeyboardInterrupt:
        if station is not None:
            station.stop()
        log.write("interrupted")
        print("pegbot run: interrupted: motors stopped, servos holding", file=sys.stderr)
        return 130
    except _device_errors() as e:
        log.write("device_error", message=str(e))
        print(f"pegbot run: error: {e}", file=sys.stderr)
        return EXIT_DEVICE
    finally:
        log.close()
    verdict = "done" if result.success else f"failed: {result.reason}"
    print(f"mission {verdict}; phases: " + ", ".join(p["name"] for p in result.phases))
    return EXIT_OK


def _register_io(sub, common) -> None:
    p = sub.add_parser(
        "emulate", parents=[common], help="run pegbot-fw under simavr; print 'PTY <path>' first"
    )
    p.add_argument("--log", metavar="EVENTS.log", help="event log of PCA9685 writes and motor pins (t in us)")
    p.add_argument("--free-running", action="store_true", help="do not pace the emulated clock to real time")
    p.set_defaults(func=cmd_emulate)

    for name, func, text in (
        ("ping", cmd_ping, "handshake with the board: firmware, protocol version, status"),
        ("execute", cmd_execute, "play a plan (pegbot plan --out) on the servos at 50 Hz"),
        ("run", cmd_run, "the mission on the real robot (m, rad, s)"),
    ):
        p = sub.add_parser(name, parents=[common], help=text)
        if name == "execute":
            p.add_argument(
                "plan", metavar="PLAN.json", help="a plan written by `pegbot plan --out` (SI units)"
            )
            p.add_argument(
                "--dry-run", action="store_true", help="print the lines it would send; send nothing"
            )
        p.add_argument(
            "--port", required=name != "execute", help="serial port of the Uno, or the emulator's pty"
        )
        p.add_argument("--timeout", type=_finite_float, default=0.1, help="reply timeout per attempt (s)")
        if name == "ping":
            p.add_argument("--json", action="store_true", help="print JSON {firmware, protocol, status}")
        if name == "run":
            p.add_argument(
                "--camera",
                default="realsense",
                metavar="realsense|DIR",
                help="the RealSense, or a folder of colour/depth images",
            )
            p.add_argument("--log", metavar="RUN.jsonl", help="run log (JSON lines, SI units)")
            p.add_argument(
                "--search-timeout",
                type=_finite_float,
                default=25.0,
                help="give up the search after this long (s)",
            )
        p.set_defaults(func=func)


def cmd_eval(args) -> int:
    from pegbot.evaluation import EvalSpec, evaluate, write_plots

    if args.episodes < 1:
        raise UsageError(f"--episodes must be at least 1, got {args.episodes}")
    if args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    spec = EvalSpec(
        episodes=args.episodes,
        seed=args.seed,
        base=_scenario(args.scenario),
        joint_offset_max_rad=args.joint_offset_max,
        camera_offset_max_m=args.camera_offset_max,
        approach=args.approach,
        servo_mode=args.servo_mode,
    )
    ray_address = False if args.ray is None else (args.ray or None)
    summary = evaluate(spec, args.workers, ray_address, progress=not args.json)
    out = Path(args.out) if args.out else None
    if out is not None:
        try:
            write_plots(summary, out)
            (out / "eval.json").write_text(json.dumps(summary, indent=2))
        except OSError as e:
            raise UsageError(f"cannot write to {out}: {e.strerror or e}") from None
    data = {k: v for k, v in summary.items() if k != "episodes_detail"}
    if args.json:
        print(json.dumps(data))
    else:
        lo, hi = data["ci95"]
        print(
            f"{data['successes']}/{data['episodes']} succeeded ({data['success_rate'] * 100:.1f}%, "
            f"95% CI {lo * 100:.1f}-{hi * 100:.1f}%) with approach {spec.approach} "
            f"in {data['wall_time_s']:.0f} s"
        )
        st = data["servo_time_s"]
        if st is not None:
            print(
                f"  visual servo: median {st['median']:.2f} s, longest {st['max']:.2f} s of sim time; "
                f"{st['share_within_goal'] * 100:.0f}% within {st['goal_s']:.0f} s"
            )
        for reason, n in sorted(data["failures"].items(), key=lambda x: -x[1]):
            print(f"  {n:4d}  {reason}")
    return EXIT_OK


def _register_eval(sub, common) -> None:
    p = sub.add_parser("eval", parents=[common], help="Monte-Carlo evaluation of the mission in simulation")
    p.add_argument("--episodes", type=int, default=20, help="number of randomized episodes (count)")
    p.add_argument("--scenario", metavar="FILE", help="base scenario TOML (m, rad)")
    p.add_argument("--seed", type=int, default=0, help="episode i of seed S is always the same (integer)")
    p.add_argument(
        "--joint-offset-max", type=_finite_float, default=0.0, help="joint offsets up to this (rad)"
    )
    p.add_argument(
        "--camera-offset-max", type=_finite_float, default=0.0, help="camera mount offsets up to this (m)"
    )
    p.add_argument("--approach", choices=["servo", "open-loop"], default="servo", help="final approach")
    p.add_argument("--servo-mode", choices=["pbvs", "ibvs"], default="pbvs", help="visual servo law")
    p.add_argument("--workers", type=int, default=2, help="parallel processes or Ray CPUs (count)")
    p.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="run as Ray tasks (a local cluster without ADDRESS; needs pegbot[ray])",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON (errors in m)")
    p.add_argument("--out", metavar="DIR", help="write eval.json and plots there")
    p.set_defaults(func=cmd_eval)


def cmd_demo(args) -> int:
    from pegbot.demo import print_summary, run_demo

    out = Path(args.out)
    report = run_demo(out, args.params)
    print_summary(report, out)
    return EXIT_OK


def _register_demo(sub, common) -> None:
    p = sub.add_parser(
        "demo", parents=[common], help="run the demo and write its report (SI units) under --out"
    )
    p.add_argument("--out", default="out/demo", metavar="DIR", help="output folder (default: out/demo)")
    p.set_defaults(func=cmd_demo)


REGISTRARS: list[Registrar] = [
    _register_kinematics,
    _register_plan,
    _register_detect,
    _register_render,
    _register_sim,
    _register_io,
    _register_eval,
    _register_demo,
]


def build_parser() -> argparse.ArgumentParser:
    common = _Parser(add_help=False)
    common.add_argument(
        "--params",
        metavar="ROBOT.toml",
        help="robot parameter file (SI units; default: the packaged robot.toml)",
    )
    parser = _Parser(
        prog="pegbot",
        description="Model-based peg-in-hole for a tracked car with a 4-joint servo arm. Units: m, rad, s.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    for register in REGISTRARS:
        register(sub, common)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ModelError, InvalidInputError) as e:
        print(f"pegbot {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except PegbotError as e:
        print(f"pegbot {args.command}: error: {e}", file=sys.stderr)
        return e.exit_status
    except _device_errors() as e:
        print(f"pegbot {args.command}: error: {e}", file=sys.stderr)
        return EXIT_DEVICE
    except KeyboardInterrupt:
        print(f"pegbot {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
