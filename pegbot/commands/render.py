"""`pegbot render`: the simulated camera's colour and depth (mm) images."""

from __future__ import annotations

import json

import numpy as np

from pegbot.commands._common import (
    EXIT_OK,
    check_output_dir,
    emit,
    finite_float,
    load_params,
    load_scenario_arg,
)
from pegbot.commands.options import add_command, json_option
from pegbot.exceptions import UsageError


def cmd_render(args) -> int:
    import cv2

    from pegbot.stations import open_station

    params = load_params(args)
    out = check_output_dir(args.out)
    scenario = load_scenario_arg(args.scenario, params)
    q = np.array(args.q) if args.q is not None else params.home_q
    if not params.limits.contains(q):
        raise UsageError(f"--q {q.tolist()} rad is outside the joint limits")
    handle = open_station(params, "sim", start=None, scenario=scenario, q0=q)
    with handle as station:
        station.wait(1.0 / params.camera.frame_rate_hz)
        frame = station.read_frame()
        depth_m = frame.depth_m
        X_WC = handle.sim.world.X_WC_true(handle.sim.context)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"cannot create {out}: {e.strerror or e}") from None
    from pegbot.perception.sources import write_depth

    cv2.imwrite(str(out / "color.png"), frame.color)
    info = {"q": q.tolist(), "t": frame.t, "X_WC": X_WC.tolist(), "p_WH": scenario.p_WH().tolist()}
    (out / "camera.json").write_text(json.dumps(info, indent=2))
    cam = params.camera
    data = {"color": str(out / "color.png"), "camera": str(out / "camera.json")}
    if depth_m is None:  # a colour-only camera
        emit(
            data | {"depth": None, "depth_profile": None, "depth_min_m": None},
            args.json,
            f"wrote {out / 'color.png'} and {out / 'camera.json'} (a colour-only camera: no depth)",
        )
        return EXIT_OK
    write_depth(out / "color.depth.png", depth_m, cam.depth_unit_m)
    w, h = cam.intrinsics.size if scenario.flaws.camera_ideal else cam.depth.size
    data |= {
        "depth": str(out / "color.depth.png"),
        "depth_profile": f"{w}x{h}",
        "depth_min_m": cam.depth_min_m,
    }
    text = (
        f"wrote {out / 'color.png'}, {out / 'color.depth.png'} (16-bit mm, 0 = no depth; profile {w}x{h}, "
        f"Min-Z {cam.depth_min_m} m) and {out / 'camera.json'}"
    )
    emit(data, args.json, text)
    return EXIT_OK


def register(sub) -> None:
    p = add_command(
        sub,
        "render",
        cmd_render,
        "render the simulated camera's colour and depth (mm) images",
        json_option(),
        needs="simulated",
    )
    p.add_argument(
        "--scenario", metavar="FILE", help="scenario TOML (m, rad; default: the built-in scenario)"
    )
    p.add_argument(
        "--q",
        nargs=4,
        type=finite_float,
        metavar=("Q1", "Q2", "Q3", "Q4"),
        help="arm configuration (rad; default: home)",
    )
    p.add_argument("--out", default="out/render", metavar="DIR", help="output folder (default: out/render)")
