"""`pegbot eval`: the Monte-Carlo evaluation of the mission in simulation."""

from __future__ import annotations

import json

from pegbot.commands._common import (
    EXIT_OK,
    bounded_float,
    calibration_path,
    check_output_dir,
    load_scenario_arg,
)
from pegbot.exceptions import UsageError


def cmd_eval(args) -> int:
    from pegbot.evaluation import EvalSpec, evaluate, write_plots

    if args.episodes < 1:
        raise UsageError(f"--episodes must be at least 1, got {args.episodes}")
    if args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    out = check_output_dir(args.out, "evaluation folder") if args.out else None
    spec = EvalSpec(
        episodes=args.episodes,
        seed=args.seed,
        base=load_scenario_arg(args.scenario),
        joint_offset_max_rad=args.joint_offset_max,
        camera_offset_max_m=args.camera_offset_max,
        approach=args.approach,
        servo_mode=args.servo_mode,
        camera_rotation_max_rad=args.camera_rotation_max,
        calibrate=args.calibrate,
        firmware=args.firmware,
        calibration_file=None if calibration_path(args) is None else str(calibration_path(args)),
    )
    ray_address = False if args.ray is None else (args.ray or None)
    summary = evaluate(spec, args.workers, ray_address, progress=not args.json)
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
            f"in {data['wall_time_s']:.0f} s; workers' peak memory {data['peak_rss_mb']:.0f} MiB"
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


def register(sub, common) -> None:
    p = sub.add_parser("eval", parents=[common], help="Monte-Carlo evaluation of the mission in simulation")
    p.add_argument("--episodes", type=int, default=20, help="number of randomized episodes (count)")
    p.add_argument("--scenario", metavar="FILE", help="base scenario TOML (m, rad)")
    p.add_argument("--seed", type=int, default=0, help="episode i of seed S is always the same (integer)")
    p.add_argument(
        "--joint-offset-max",
        type=bounded_float(0.0, 0.35, "rad"),
        default=0.0,
        help="joint offsets up to this (rad, at most 0.35: 20 deg)",
    )
    p.add_argument(
        "--camera-offset-max",
        type=bounded_float(0.0, 0.05, "m"),
        default=0.0,
        help="camera mount offsets up to this (m, at most 0.05)",
    )
    p.add_argument(
        "--camera-rotation-max",
        type=bounded_float(0.0, 0.35, "rad"),
        default=0.0,
        help="camera mount rotations up to this per axis (rad, at most 0.35)",
    )
    p.add_argument(
        "--firmware",
        action="store_true",
        help="run each episode through pegbot-fw under simavr: the serial link, the Uno driver and the "
        "hardware station, as on the robot (needs the AVR toolchain and libsimavr)",
    )
    p.add_argument(
        "--calibrate",
        action="store_true",
        help="calibrate each episode's robot first (pegbot calibrate arm --sim) and run with the result",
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
