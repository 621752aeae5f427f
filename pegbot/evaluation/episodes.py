"""One evaluation episode: its scenario drawn from (seed, i) over the mission's range and the
robot's flaws, the mission run and judged in whatever process runs it. Units: m, rad, s."""

from __future__ import annotations

import gc
import os
import resource
import traceback
from dataclasses import dataclass, field, replace

import numpy as np

from pegbot.models.clutter import draw_clutter
from pegbot.models.printing import PrintSpec
from pegbot.models.room import draw_room
from pegbot.models.scenario import Flaws, Scenario, TargetPlacement
from pegbot.models.task import TaskSpec

# The mission's documented range (README, issue 7): the board this far along the path (m);
# how far from it and how high, the robot's (`RobotParams.task`)
TARGET_X_M = (0.3, 2.0)
# The robot's flaws (README, "The simulated robot's flaws"): MG996R horn play 0-0.5 deg;
# a PCA9685 within 1% of the board the servo calibration was measured on; tracks losing up
# to 10% of their travel and turning up to 0.9 deg over the longest (2 m) search
BACKLASH_RAD = (0.0, 0.0087)
OSCILLATOR_SCALE = (0.99, 1.01)
TRACK_SLIP = (0.0, 0.10)
HEADING_DRIFT_RAD_PER_M = (-0.008, 0.008)


WORLDS = ("drawn", "scenario", "kind")  # EvalSpec.world: what surrounds each episode's robot


def _cli(flag: str, help: str, **bounds) -> dict:
    """A field's command-line option (pegbot.commands.options.add_config_options)."""
    return {"cli": {"flag": flag, "help": help, **bounds}}


@dataclass(frozen=True)
class EvalSpec:
    """What to evaluate: the base scenario, the calibration error sizes, the approach. The
    fields with an option (`_cli`) are `pegbot eval`'s, declared here once."""

    episodes: int
    seed: int = field(default=0, metadata=_cli("--seed", "episode i of seed S is always the same (integer)"))
    base: Scenario = Scenario()
    joint_offset_max_rad: float = field(
        default=0.0,
        metadata=_cli(
            "--joint-offset-max", "joint offsets up to this (rad, at most 0.35: 20 deg)", unit="rad", max=0.35
        ),
    )
    camera_offset_max_m: float = field(
        default=0.0,
        metadata=_cli(
            "--camera-offset-max", "camera mount offsets up to this (m, at most 0.05)", unit="m", max=0.05
        ),
    )
    approach: str = "visual"  # or "open-loop"
    visual_mode: str = "pbvs"  # the visual approach's law: "pbvs" or "ibvs"
    camera_rotation_max_rad: float = field(
        default=0.0,
        metadata=_cli(
            "--camera-rotation-max",
            "camera mount rotations up to this per axis (rad, at most 0.35)",
            unit="rad",
            max=0.35,
        ),
    )
    calibrate: bool = field(
        default=False,
        metadata=_cli(
            "--calibrate",
            "calibrate each episode's robot first (pegbot calibrate arm --sim) and run with the result",
        ),
    )
    world: str = field(
        default="drawn",
        metadata=_cli(
            "--world",
            "drawn: each episode's room (one to three ceiling lamps or windows at 2700-6500 K, shadows, a "
            "glossy print), the board's and the wall's clutter, the print's scale (0.94-1.03) and curl; "
            "scenario: the base scenario's own (default: a classroom); kind: two lights, one along the "
            "camera, a bare board, a print to size (the world of releases before it, for comparisons)",
            choices=WORLDS,
        ),
    )
    calibration_file: str | None = None
    params_file: str | None = None  # robot.toml (None: the packaged robot)
    # each episode through pegbot-fw under simavr (the robot's own code path)
    firmware: bool = field(
        default=False,
        metadata=_cli(
            "--firmware",
            "run each episode through pegbot-fw under simavr: the serial link, the Uno driver and the "
            "hardware station, as on the robot (needs the AVR toolchain and libsimavr)",
        ),
    )
    # with firmware: each episode's serial line corrupts bytes, both ways and from the start,
    # at a rate drawn uniformly in [0, fault_rate] per byte (0: a clean line)
    fault_rate: float = field(
        default=0.0,
        metadata=_cli(
            "--fault-rate",
            "with --firmware, each episode's serial line corrupts bytes (one bit each, both ways, from "
            "the start) at a rate drawn uniformly up to this (per byte, at most 0.5; 0: a clean line)",
            unit="per byte",
            max=0.5,
            metavar="RATE",
        ),
    )
    out_dir: str | None = None  # a failed episode's scenario and recording go to out_dir/episodes/NNN
    record: bool = True  # with out_dir: record each episode, kept where it fails (needs pegbot[record])
    # the worker may be another machine: it writes a failed episode's files in a folder of its
    # own and returns them in the record ("_shipped"), for the sweep to write under out_dir
    ship_files: bool = False
    # the robot's task range the boards are drawn over (TaskSpec.to_json()); None: the
    # packaged robot's
    task: dict | None = None

    def __post_init__(self):
        from pegbot.mission.config import approach_name

        if self.world not in WORLDS:
            raise ValueError(f"world {self.world!r}: one of {', '.join(WORLDS)}")
        object.__setattr__(self, "approach", approach_name(self.approach))

    def task_spec(self) -> TaskSpec:
        """The task range the episodes' boards are drawn over."""
        return TaskSpec() if self.task is None else TaskSpec(**self.task)

    def mission_config(self):
        """The MissionConfig each episode runs with."""
        from pegbot.mission import MissionConfig, VisualApproachConfig

        return MissionConfig(approach=self.approach, visual=VisualApproachConfig(mode=self.visual_mode))


def draw_flaws(rng: np.random.Generator, base: Flaws) -> Flaws:
    """The robot's flaws drawn uniformly over their documented ranges (README); an ideal
    part of `base` (no play, a nominal oscillator, no slip or drift) stays ideal."""
    return Flaws(
        camera_ideal=base.camera_ideal,
        servo_backlash_rad=float(rng.uniform(*BACKLASH_RAD)) if base.servo_backlash_rad > 0 else 0.0,
        oscillator_scale=float(rng.uniform(*OSCILLATOR_SCALE)) if base.oscillator_scale != 1.0 else 1.0,
        track_slip=float(rng.uniform(*TRACK_SLIP)) if base.track_slip > 0 else 0.0,
        heading_drift_rad_per_m=float(rng.uniform(*HEADING_DRIFT_RAD_PER_M))
        if base.heading_drift_rad_per_m != 0
        else 0.0,
    )


FAULT_STREAM = 1  # the line noise's own generator, (seed, i, FAULT_STREAM): the other draws stay
WORLD_STREAM = 2  # the room's, the clutter's and the print's generator, (seed, i, WORLD_STREAM)
PRINT_SCALE = (0.94, 1.03)  # "fit to page" to a slightly generous printer
PRINT_CURL_RAD = (0.0, 0.015)  # the page lifted up to 0.4 mm at the outer ring's edge


def draw_noise_rate(spec: EvalSpec, i: int) -> float:
    """Episode i's serial line noise (per byte): uniform in [0, spec.fault_rate], from a
    generator of its own seeded by (seed, i), so a sweep's other draws do not change."""
    if spec.fault_rate <= 0.0:
        return 0.0
    return float(np.random.default_rng([spec.seed, i, FAULT_STREAM]).uniform(0.0, spec.fault_rate))


def draw_scenario(spec: EvalSpec, i: int) -> Scenario:
    """Episode i: the target over the documented range, lighting, noise, the robot's flaws
    and calibration errors drawn uniformly (joint offsets up to +-joint_offset_max_rad,
    camera mount offsets up to +-camera_offset_max_m per axis), from a generator seeded by
    (seed, i)."""
    rng = np.random.default_rng([spec.seed, i])
    b, task = spec.base, spec.task_spec()
    target = TargetPlacement(
        x=float(rng.uniform(*TARGET_X_M)),
        lateral=float(rng.uniform(*task.lateral_m)),
        height=float(rng.uniform(*task.height_m)),
        yaw=float(rng.uniform(*task.yaw_rad)),
        present=b.target.present,
    )
    scenario = replace(
        b,
        seed=int(rng.integers(0, 2**31 - 1)),
        target=target,
        light_intensity=float(rng.uniform(0.75, 1.25)),
        pixel_noise=float(rng.uniform(0.0, 4.0)),
        depth_noise_m=float(rng.uniform(0.0, 0.002)),
        joint_offsets=tuple(float(x) for x in rng.uniform(-1, 1, 4) * spec.joint_offset_max_rad),
        camera_offset=tuple(float(x) for x in rng.uniform(-1, 1, 3) * spec.camera_offset_max_m),
        flaws=draw_flaws(rng, b.flaws),
    )
    # drawn last, so that the other draws of episode i stay those of earlier versions
    rotation = tuple(float(x) for x in rng.uniform(-1, 1, 3) * spec.camera_rotation_max_rad)
    return draw_world(replace(scenario, camera_rotation=rotation), spec, i)


def draw_world(scenario: Scenario, spec: EvalSpec, i: int) -> Scenario:
    """Episode i's room, clutter and print. `spec.world` "drawn": from a generator of their
    own seeded by (seed, i, WORLD_STREAM): the room's lights, shadows and gloss
    (`draw_room`), the board's and the wall's clutter (`draw_clutter`), the print's scale
    (PRINT_SCALE) and curl, the camera's white balance on; "scenario": the base scenario's;
    "kind": `Scenario.kind()`'s."""
    from pegbot.models.board import load_board

    if spec.world == "scenario":
        return scenario
    if spec.world == "kind":
        k = Scenario.kind()
        world = {"room": k.room, "clutter": k.clutter, "printed": k.printed, "white_balance": k.white_balance}
        return replace(scenario, **world)
    rng = np.random.default_rng([spec.seed, i, WORLD_STREAM])
    room = draw_room(rng, scenario.p_WH()[0])
    board = load_board()
    keep_clear = board.ring_centre_radii_m[-1] + board.ring_width_m / 2 + 0.008
    clutter = draw_clutter(rng, min(board.width_m, board.height_m) / 2, keep_clear, scenario.p_WH()[0])
    printed = PrintSpec(
        float(rng.uniform(*PRINT_SCALE)), float(rng.uniform(*PRINT_CURL_RAD)), float(rng.uniform(0, np.pi))
    )
    return replace(scenario, room=room, clutter=clutter, printed=printed, white_balance=True)


_CACHE: dict = {}


def run_episode(spec: EvalSpec, i: int) -> dict:
    """One episode (in whatever process runs it): the mission on scenario i, judged."""
    from pegbot.models import load_robot_params
    from pegbot.planning.planner import VerifiedPlanner
    from pegbot.runs.sim_run import run_firmware_mission, run_sim_mission

    model = (spec.params_file, spec.calibration_file)
    if _CACHE.get("model") != model:  # one robot per process, loaded once
        _CACHE["params"] = load_robot_params(*model)
        _CACHE["planner"] = VerifiedPlanner(_CACHE["params"])
        _CACHE["model"] = model
    scenario = draw_scenario(spec, i)
    config = spec.mission_config()
    params, planner, calibration, overlay = _CACHE["params"], _CACHE["planner"], None, None
    shipping = None
    if spec.out_dir is not None and spec.ship_files:
        import tempfile

        shipping = tempfile.TemporaryDirectory(prefix="pegbot-episode-")
    folder = episode_dir(spec, i, None if shipping is None else shipping.name)
    record = folder / "run.mcap" if folder is not None and spec.record else None
    try:
        if spec.calibrate:
            params, calibration, overlay = calibrate_episode(params, scenario)
            planner = VerifiedPlanner(params)
        if spec.firmware:
            r = run_firmware_mission(
                params,
                scenario,
                planner=planner,
                config=config,
                record=record,
                sweep=True,
                faults=noise_faults(draw_noise_rate(spec, i)),
            )
        else:
            r = run_sim_mission(params, scenario, planner=planner, config=config, record=record, sweep=True)
    except Exception as e:  # a bug in one episode is that episode's failure, not the sweep's
        rec = error_record(spec, i, f"{type(e).__name__}: {e}", traceback.format_exc())
        if folder is not None:
            rec.update(keep_episode(spec, i, scenario, folder, overlay))
        return ship(rec, folder, shipping)
    finally:
        free_stations()
    files = {}
    if folder is not None:
        if r.success:
            drop_episode(folder)
        else:
            files = keep_episode(spec, i, scenario, folder, overlay)
    visual = [p for p in r.phases if p["name"] == "visual" and p["t_end"] is not None]
    record = {
        "episode": i,
        "success": r.success,
        "reason": r.reason,
        "hole_estimate_error_m": r.hole_estimate_error_m,
        "insertion_error_m": r.insertion_error_m,
        "wall_gap_m": r.wall_gap_m,
        "joint_offset_max_abs_rad": float(np.max(np.abs(scenario.joint_offsets))),
        "camera_offset_max_abs_m": float(np.max(np.abs(scenario.camera_offset))),
        "visual_time_s": visual[0]["t_end"] - visual[0]["t_start"] if visual else None,
        "sim_time_s": r.sim_time_s,
        "wall_time_s": r.wall_time_s,
        "peak_rss_mb": peak_rss_mb(),
        "pid": os.getpid(),
        "calibration": calibration,
        "serial": r.serial,
        "noise_rate": draw_noise_rate(spec, i) if spec.firmware else None,
        "fault": r.fault if spec.firmware else None,
        **files,
    }
    return ship(record, folder, shipping)


def noise_faults(rate: float) -> tuple:
    """The firmware loop's faults for line noise at `rate` per byte from t = 0 (none at 0)."""
    if rate <= 0.0:
        return ()
    from pegbot.robot_io.firmware_loop.loop import Fault

    return (Fault("noise", 0.0, rate),)


def ship(record: dict, folder, shipping) -> dict:
    """With `shipping` (a temporary folder), the files written in `folder` go into the
    record ("_shipped": {path under out_dir: bytes}) and the temporary folder away."""
    if shipping is None:
        return record
    try:
        if folder is not None and folder.is_dir():
            root = folder.parent.parent
            record["_shipped"] = {str(p.relative_to(root)): p.read_bytes() for p in folder.iterdir()}
    finally:
        shipping.cleanup()
    return record


def write_shipped(record: dict, out_dir) -> dict:
    """A shipped record's files written under `out_dir` (atomically each); the record
    without them."""
    from pathlib import Path

    for rel, data in record.pop("_shipped", {}).items():
        path = Path(out_dir) / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.part")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    return record


def episode_dir(spec: EvalSpec, i: int, root: str | None = None):
    """Where episode i's files go (out_dir/episodes/NNN; under `root` instead, if given), or
    None without an out_dir."""
    from pathlib import Path

    if spec.out_dir is None:
        return None
    return Path(root or spec.out_dir) / "episodes" / f"{i:03d}"


def drop_episode(folder) -> None:
    """A successful episode keeps no files: its recording and folder go."""
    (folder / "run.mcap").unlink(missing_ok=True)
    try:
        folder.rmdir()
    except OSError:
        pass


def keep_episode(spec: EvalSpec, i: int, scenario: Scenario, folder, overlay: dict | None = None) -> dict:
    """A failed episode's files: scenario.toml (and, for a calibrating sweep, the
    calibration `overlay` it ran with), beside its recording; returns the record's "files"
    and "reproduce" (the `pegbot sim` command that runs it again)."""
    from pathlib import Path

    from pegbot.models.calibration import write_calibration
    from pegbot.models.scenario import scenario_to_toml

    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / ".scenario.toml.tmp"
    tmp.write_text(f"# pegbot eval --seed {spec.seed}, episode {i}\n" + scenario_to_toml(scenario))
    os.replace(tmp, folder / "scenario.toml")
    rel = f"episodes/{i:03d}"
    public = Path(spec.out_dir) / rel  # where the sweep keeps them (the worker's folder may differ)
    files = {"scenario": f"{rel}/scenario.toml"}
    if (folder / "run.mcap").is_file():
        files["recording"] = f"{rel}/run.mcap"
    calibration = spec.calibration_file or "none"
    if overlay is not None:
        write_calibration(folder / "calibration.toml", overlay, {"episode": i})
        files["calibration"] = f"{rel}/calibration.toml"
        calibration = str(public / "calibration.toml")
    command = f"pegbot sim --scenario {public / 'scenario.toml'} --calibration {calibration}"
    if spec.params_file is not None:
        command += f" --params {spec.params_file}"
    if spec.firmware:
        command += " --firmware"
        rate = draw_noise_rate(spec, i)
        command += f" --fault noise:{rate:.6g}@0" if rate > 0 else ""
    return {"files": files, "reproduce": command}


def free_stations() -> None:
    """Collect the episode's stations now: they live in reference cycles, and left to the
    collector's own pace several stations' worth (some 60 MB each) piles up before it runs,
    memory the process keeps. Only where this Drake frees them at all."""
    from pegbot.models.drake_compat import frees_python_systems

    if frees_python_systems():
        gc.collect()


def calibrate_episode(params, scenario: Scenario):
    """`pegbot calibrate arm --sim` on the episode's robot (its errors and flaws, parked in
    front of the ChArUco board): the params it gives, what it recovered (the estimates'
    largest errors against the scenario's truth, rad and m, the measured play's error, rad,
    and its fit, px) and its overlay. A calibration that fails leaves the model as it was
    (recorded; no overlay)."""
    from pegbot.calibration.procedure import calibrate_arm, sim_calibration_scenario
    from pegbot.models.charuco import load_charuco
    from pegbot.models.params import calibrated_params
    from pegbot.planning.exceptions import CalibrationError
    from pegbot.stations import open_station

    spec = load_charuco()
    handle = open_station(
        params, "sim", scenario=sim_calibration_scenario(scenario), charuco=spec, start=None
    )
    try:
        run = calibrate_arm(handle.station, params, spec)
    except CalibrationError as e:
        return params, {"error": str(e)}, None
    finally:
        handle.close()
    r = run.result
    record = {
        "joint_offset_error_max_rad": float(np.max(np.abs(r.joint_offsets_rad - scenario.joint_offsets))),
        "camera_offset_error_max_m": float(np.max(np.abs(r.camera_offset_m - scenario.camera_offset))),
        "camera_rotation_error_max_rad": float(
            np.max(np.abs(r.camera_rotation_rad - scenario.camera_rotation))
        ),
        "play_error_rad": float(r.play_rad - scenario.flaws.servo_backlash_rad),
        "residual_px": r.residual_px,
        "views": r.views,
        "held": sorted(r.held),
    }
    return calibrated_params(params, run.overlay), record, run.overlay


def error_record(spec: EvalSpec, i: int, error: str, tb: str, in_worker: bool = True) -> dict:
    """Episode i's record when it raised instead of ending (its scenario redrawn); made
    outside the worker (`in_worker` False: it died), it has no worker memory or pid."""
    scenario = draw_scenario(spec, i)
    return {
        "episode": i,
        "success": False,
        "reason": f"error: {error}",
        "traceback": tb,
        "hole_estimate_error_m": None,
        "insertion_error_m": None,
        "wall_gap_m": None,
        "joint_offset_max_abs_rad": float(np.max(np.abs(scenario.joint_offsets))),
        "camera_offset_max_abs_m": float(np.max(np.abs(scenario.camera_offset))),
        "visual_time_s": None,
        "sim_time_s": None,
        "wall_time_s": None,
        "peak_rss_mb": peak_rss_mb() if in_worker else None,
        "pid": os.getpid() if in_worker else None,
    }


def peak_rss_mb() -> float:
    """The largest resident memory (MiB) this process has held so far (Linux: ru_maxrss
    is in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
