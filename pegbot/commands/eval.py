"""`pegbot eval`: the Monte-Carlo evaluation of the mission in simulation."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from pegbot.commands._common import (
    EXIT_OK,
    check_output_dir,
    check_scenario_reach,
    load_params,
    load_scenario_arg,
    write_atomic,
)
from pegbot.commands.options import (
    add_command,
    add_config_options,
    approach_options,
    config_from_args,
    json_option,
)
from pegbot.exceptions import UsageError

DEFAULT_EPISODES = 20


def spec_options() -> dict[str, str]:
    """The options that make a sweep's spec, by dest: their flags (--resume takes them from
    the saved spec, so none may be given with it)."""
    from pegbot.evaluation import EvalSpec

    flags = {f.name: f.metadata["cli"]["flag"] for f in dataclasses.fields(EvalSpec) if "cli" in f.metadata}
    return flags | {"scenario": "--scenario", "approach": "--approach", "visual_mode": "--visual-mode"}


def _spec(args, out):
    """The sweep's spec: from the options, or with --resume the one saved in the folder
    (then no option of the spec may be given)."""
    from pegbot.evaluation import EvalSpec
    from pegbot.evaluation.journal import Journal
    from pegbot.recording.writer import have_record_extra

    if args.resume:
        options = spec_options()
        given = [flag for dest, flag in options.items() if getattr(args, dest) != args.defaults[dest]]
        given += ["--params"] if args.params is not None else []
        if given:
            flags = ", ".join(given)
            raise UsageError(
                f"--resume takes the sweep's options from {out}/spec.json (only --episodes may grow it); "
                f"drop {flags}"
            )
        saved = Journal(out).saved_spec()  # its files now go where the folder is
        episodes = saved.episodes
        if args.episodes is not None:
            if args.episodes < saved.episodes:
                raise UsageError(
                    f"--episodes {args.episodes}: the sweep in {out} has {saved.episodes} already; a "
                    "resumed sweep grows (give more) or keeps its size (drop --episodes)"
                )
            episodes = args.episodes
        return dataclasses.replace(
            saved,
            episodes=episodes,
            out_dir=str(out.resolve()),
            record=saved.record and have_record_extra(),
        )
    params = load_params(args)  # a robot.toml or calibration that does not load: one line, before the sweep
    from pegbot.models.task import TaskSpec

    check_scenario_reach(params, None, params.task.corners())  # the episodes' range, within its reach
    spec = config_from_args(
        EvalSpec,
        args,
        episodes=args.episodes,
        base=load_scenario_arg(args.scenario, params),
        approach=args.approach,
        visual_mode=args.visual_mode,
        calibration_file=None if params.calibration_file is None else str(params.calibration_file),
        params_file=None if args.params is None else str(Path(args.params).resolve()),
        task=None if params.task == TaskSpec() else params.task.to_json(),
    )
    if out is not None:
        record = have_record_extra() and not args.no_record
        spec = dataclasses.replace(spec, out_dir=str(out.resolve()), record=record)
    return spec


def cmd_eval(args) -> int:
    from pegbot.evaluation import evaluate, write_plots
    from pegbot.evaluation.journal import JOURNAL
    from pegbot.evaluation.report import EXTRA, have_plotly, report_html
    from pegbot.logs import note

    if args.episodes is None and not args.resume:
        args.episodes = DEFAULT_EPISODES
    if args.episodes is not None and args.episodes < 1:
        raise UsageError(f"--episodes must be at least 1, got {args.episodes}")
    if args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    if args.fault_rate > 0 and not args.firmware and not args.resume:
        raise UsageError(f"--fault-rate {args.fault_rate:g} draws serial line noise: it needs --firmware")
    if args.resume and args.out:
        raise UsageError("--resume DIR writes to DIR: drop --out")
    folder = args.resume or args.out
    out = check_output_dir(folder, "evaluation folder") if folder else None
    if args.out and (out / JOURNAL).is_file() and (out / JOURNAL).stat().st_size > 0:
        raise UsageError(
            f"{out} holds a sweep already: --resume {out} runs its missing episodes, or pick another --out"
        )
    if args.resume and not (out / JOURNAL).is_file():
        raise UsageError(f"--resume {out}: no {JOURNAL} there (not a folder eval --out wrote)")
    spec = _spec(args, out)
    if out is not None and not spec.record and not args.no_record:
        note("eval", "failed episodes are not recorded (pip install 'pegbot[record]')")
    if out is not None and not have_plotly():
        note("eval", f"no report.html without plotly (pip install '{EXTRA}')")
    ray_address = False if args.ray is None else (args.ray or None)
    progress = not args.json and sys.stderr.isatty()  # a bar on a terminal, never in a redirected log
    summary = evaluate(spec, args.workers, ray_address, progress=progress, resume=bool(args.resume))
    written = []
    if out is not None:
        try:
            written += write_plots(summary, out)
            write_atomic(out / "eval.json", lambda tmp: tmp.write_text(json.dumps(summary, indent=2)))
            written.append(out / "eval.json")
            if have_plotly():
                page = report_html(spec, summary)
                write_atomic(out / "report.html", lambda tmp: tmp.write_text(page))
                written.append(out / "report.html")
        except OSError as e:
            raise UsageError(f"cannot write to {out}: {e.strerror or e}") from None
    data = {k: v for k, v in summary.items() if k != "episodes_detail"}
    if args.json:
        print(json.dumps(data))
    else:
        print(summary_text(data, spec.approach))
        if out is not None:
            failed = summary["episodes"] - summary["successes"]
            kept = f", each failed episode's files under {out / 'episodes'}" if failed else ""
            print(f"wrote {', '.join(p.name for p in sorted(written))} and episodes.jsonl in {out}{kept}")
    return EXIT_OK


def summary_text(data: dict, approach: str) -> str:
    """The sweep's summary as a person reads it (%, s, mm)."""
    lo, hi = data["ci95"]
    lines = [
        f"{data['successes']}/{data['episodes']} succeeded ({data['success_rate'] * 100:.1f}%, "
        f"95% CI {lo * 100:.1f}-{hi * 100:.1f}%) with approach {approach} "
        f"in {data['wall_time_s']:.0f} s; workers' peak memory {data['peak_rss_mb']:.0f} MiB"
    ]
    st = data["visual_time_s"]
    if st is not None:
        lines.append(
            f"  visual approach: median {st['median']:.2f} s, longest {st['max']:.2f} s of sim time; "
            f"{st['share_within_goal'] * 100:.0f}% within {st['goal_s']:.0f} s"
        )
    gap = data["wall_gap_m"]
    if gap is not None:
        lines.append(
            f"  the peg's smallest gap to the hole's wall: {gap['min'] * 1e3:.2f} mm; "
            f"5th percentile {gap['p05'] * 1e3:.2f} mm, median {gap['median'] * 1e3:.2f} mm"
        )
    lines += [f"  {n:4d}  {reason}" for reason, n in sorted(data["failures"].items(), key=lambda x: -x[1])]
    if data.get("worker_deaths"):
        lines.append(
            f"  {data['worker_deaths']} worker processes died under an episode; their episodes ran again"
        )
    return "\n".join(lines)


def register(sub) -> None:
    from pegbot.evaluation import EvalSpec

    p = add_command(
        sub,
        "eval",
        cmd_eval,
        "Monte-Carlo evaluation of the mission in simulation",
        json_option(),
        approach_options(),
        needs="simulated",
    )
    p.add_argument(
        "--episodes",
        type=int,
        help=f"number of randomized episodes (count; default {DEFAULT_EPISODES}; with --resume, the "
        "sweep's, or more to grow it)",
    )
    p.add_argument("--scenario", metavar="FILE", help="base scenario TOML (m, rad)")
    add_config_options(p, EvalSpec)
    p.add_argument("--workers", type=int, default=2, help="parallel processes or Ray CPUs (count)")
    p.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="run as Ray tasks (a local cluster without ADDRESS; needs pegbot[ray])",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="write there: episodes.jsonl (each episode as it ends), eval.json, report.html, plots, and "
        "for each failed episode episodes/NNN/{scenario.toml, run.mcap}",
    )
    p.add_argument(
        "--no-record",
        action="store_true",
        help="with --out, keep a failed episode's scenario but not its recording (recording every "
        "episode to keep the failed ones' costs a sweep about a quarter of its wall time)",
    )
    p.add_argument(
        "--resume",
        metavar="DIR",
        help="run only the episodes missing from DIR/episodes.jsonl, with the sweep's saved options; "
        "with --episodes N, grow the sweep to N episodes (the same draws)",
    )
    p.set_defaults(defaults={dest: p.get_default(dest) for dest in spec_options()})
