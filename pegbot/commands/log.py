"""`pegbot log`: a recording's topics, run log or serial lines."""

from __future__ import annotations

import json
import sys

from pegbot.commands._common import EXIT_OK, check_output_file, write_atomic
from pegbot.commands.options import add_command, json_option
from pegbot.exceptions import UsageError


def cmd_log(args) -> int:
    from pegbot.recording import Recording
    from pegbot.recording import topics as T

    out = check_output_file(args.out, "export", (".jsonl",)) if args.out else None
    with Recording(args.recording) as rec:
        if not (args.jsonl or args.serial):
            counts: dict[str, int] = {}
            first = last = None
            for m in rec.messages():
                counts[m.topic] = counts.get(m.topic, 0) + 1
                first = m.t if first is None else first
                last = m.t
            types = rec.topics
            data = {"file": str(rec.path), "duration_s": 0.0 if first is None else last - first}
            data["topics"] = {t: {"type": types[t], "messages": n} for t, n in sorted(counts.items())}
            if args.json:
                print(json.dumps(data))
            else:
                print(f"{rec.path}: {data['duration_s']:.2f} s on the run's clock")
                for t, v in data["topics"].items():
                    print(f"  {v['messages']:6d}  {t}  ({v['type']})")
            return EXIT_OK
        topic = T.SERIAL if args.serial else T.EVENTS
        if topic not in rec.topics:
            what = "serial lines (a run without a board: --serial reads runs on the robot or --firmware)"
            raise UsageError(
                f"recording {rec.path} holds no {what if args.serial else 'run log'} (no {topic} topic)"
            )
        records = rec.json_records(topic)
    lines = "".join(json.dumps(r) + "\n" for r in records)
    if out is None:
        sys.stdout.write(lines)
    else:
        write_atomic(out, lambda tmp: tmp.write_text(lines))
        print(f"wrote {len(records)} records to {out}")
    return EXIT_OK


def register(sub) -> None:
    p = add_command(
        sub, "log", cmd_log, "a recording's topics, or its run log or serial lines", json_option()
    )
    p.add_argument("recording", metavar="RUN.mcap", help="a recording made with --record")
    what = p.add_mutually_exclusive_group()
    what.add_argument("--jsonl", action="store_true", help="the run log's events as JSON lines (SI units)")
    what.add_argument(
        "--serial", action="store_true", help='the serial lines as JSON lines {"t": s, "dir", "line"}'
    )
    p.add_argument("--out", metavar="FILE.jsonl", help="write the JSON lines there instead of stdout")
