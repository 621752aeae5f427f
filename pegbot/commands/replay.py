"""`pegbot replay`: a recorded run's perception done again from its frames."""

from __future__ import annotations

import json

from pegbot.commands._common import EXIT_MISSION_FAILED, EXIT_OK, load_params
from pegbot.commands.options import add_command, json_option


def cmd_replay(args) -> int:
    from pegbot.recording import Recording
    from pegbot.runs.replay import replay

    params = load_params(args)
    with Recording(args.recording) as rec:
        result = replay(rec, params)
    data = result.to_json()
    if args.json:
        print(json.dumps(data))
    else:
        hole = "none" if result.hole_B_m is None else ", ".join(f"{x:.4f}" for x in result.hole_B_m)
        verdict = "the same as recorded" if result.same else f"{len(result.mismatches)} differ"
        print(f"replayed {result.detections} sightings on {result.frames} frames: {verdict}")
        print(f"  hole in B (m): {hole}")
        for m in result.mismatches[:5]:
            print(f"  t = {m['frame_t']:.3f} s ({m['phase']}): {', '.join(m['differs'])}")
    return EXIT_OK if result.same else EXIT_MISSION_FAILED


def register(sub) -> None:
    p = add_command(
        sub,
        "replay",
        cmd_replay,
        "feed a recording's frames through the mission's perception and compare (m, px)",
        json_option(),
    )
    p.add_argument("recording", metavar="RUN.mcap", help="a recording made with --record")
