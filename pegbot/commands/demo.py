"""`pegbot demo`: what `make demo` runs."""

from __future__ import annotations

from pegbot.commands._common import EXIT_MISSION_FAILED, EXIT_OK, check_output_dir
from pegbot.commands.options import add_command


def cmd_demo(args) -> int:
    from pegbot.demo import print_summary, run_demo

    out = check_output_dir(args.out)
    report = run_demo(out, args.params)
    print_summary(report, out)
    return EXIT_OK if report["success"] else EXIT_MISSION_FAILED


def register(sub) -> None:
    p = add_command(
        sub, "demo", cmd_demo, "run the demo and write its report (SI units) under --out", needs="simulated"
    )
    p.add_argument("--out", default="out/demo", metavar="DIR", help="output folder (default: out/demo)")
