"""Monte-Carlo evaluation: many randomized simulated missions, in parallel on a process
pool or as Ray tasks. Episode i of seed S is always the same scenario. Units: m, rad, s.
"""

from __future__ import annotations

import gc
import math
import os
import queue
import re
import resource
import threading
import time
import traceback
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from pegbot.models.scenario import Flaws, Scenario, TargetPlacement

# The mission's documented range (README, issue 7)
TARGET_X_M = (0.3, 2.0)
LATERAL_M = (0.22, 0.28)
HEIGHT_M = (0.12, 0.23)
YAW_RAD = (-0.17, 0.17)
# The robot's flaws (README, "The simulated robot's flaws"): MG996R horn play 0-0.5 deg;
# a PCA9685 within 1% of the board the servo calibration was measured on; tracks losing up
# to 10% of their travel and turning up to 0.9 deg over the longest (2 m) search
BACKLASH_RAD = (0.0, 0.0087)
OSCILLATOR_SCALE = (0.99, 1.01)
TRACK_SLIP = (0.0, 0.10)
HEADING_DRIFT_RAD_PER_M = (-0.008, 0.008)


@dataclass(frozen=True)
class EvalSpec:
    """What to evaluate: the base scenario, the calibration error sizes, the approach."""

    episodes: int
    seed: int = 0
    base: Scenario = Scenario()
    joint_offset_max_rad: float = 0.0
    camera_offset_max_m: float = 0.0
    approach: str = "servo"
    servo_mode: str = "pbvs"
    camera_rotation_max_rad: float = 0.0
    calibrate: bool = False
    calibration_file: str | None = None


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


def draw_scenario(spec: EvalSpec, i: int) -> Scenario:
    """Episode i: the target over the documented range, lighting, noise, the robot's flaws
    and calibration errors drawn uniformly (joint offsets up to +-joint_offset_max_rad,
    camera mount offsets up to +-camera_offset_max_m per axis), from a generator seeded by
    (seed, i)."""
    rng = np.random.default_rng([spec.seed, i])
    b = spec.base
    target = TargetPlacement(
        x=float(rng.uniform(*TARGET_X_M)),
        lateral=float(rng.uniform(*LATERAL_M)),
        height=float(rng.uniform(*HEIGHT_M)),
        yaw=float(rng.uniform(*YAW_RAD)),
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
    return replace(scenario, camera_rotation=rotation)


_CACHE: dict = {}


def run_episode(spec: EvalSpec, i: int) -> dict:
    """One episode (in whatever process runs it): the mission on scenario i, judged."""
    from pegbot.mission import MissionConfig
    from pegbot.models import load_robot_params
    from pegbot.planning.verified import VerifiedPlanner
    from pegbot.sim_run import run_sim_mission

    if "params" not in _CACHE:
        _CACHE["params"] = load_robot_params(None, spec.calibration_file)
        _CACHE["planner"] = VerifiedPlanner(_CACHE["params"])
    scenario = draw_scenario(spec, i)
    config = MissionConfig(approach=spec.approach, servo_mode=spec.servo_mode)
    params, planner, calibration = _CACHE["params"], _CACHE["planner"], None
    try:
        if spec.calibrate:
            params, calibration = calibrate_episode(params, scenario)
            planner = VerifiedPlanner(params)
        r = run_sim_mission(params, scenario, planner=planner, config=config)
    except Exception as e:  # a bug in one episode is that episode's failure, not the sweep's
        return _error_record(spec, i, f"{type(e).__name__}: {e}", traceback.format_exc())
    finally:
        free_stations()
    servo = [p for p in r.phases if p["name"] == "servo" and p["t_end"] is not None]
    return {
        "episode": i,
        "success": r.success,
        "reason": r.reason,
        "hole_estimate_error_m": r.hole_estimate_error_m,
        "insertion_error_m": r.insertion_error_m,
        "joint_offset_max_abs_rad": float(np.max(np.abs(scenario.joint_offsets))),
        "camera_offset_max_abs_m": float(np.max(np.abs(scenario.camera_offset))),
        "servo_time_s": servo[0]["t_end"] - servo[0]["t_start"] if servo else None,
        "sim_time_s": r.sim_time_s,
        "wall_time_s": r.wall_time_s,
        "peak_rss_mb": peak_rss_mb(),
        "pid": os.getpid(),
        "calibration": calibration,
    }


def free_stations() -> None:
    """Collect the episode's stations now: they live in reference cycles, and left to the
    collector's own pace several stations' worth (some 60 MB each) piles up before it runs,
    memory the process keeps. Only where this Drake frees them at all."""
    from pegbot.models.drake_compat import frees_python_systems

    if frees_python_systems():
        gc.collect()


def calibrate_episode(params, scenario: Scenario):
    """`pegbot calibrate arm --sim` on the episode's robot (its errors and flaws, parked in
    front of the ChArUco board), and the params it gives with what it recovered: the
    estimates' largest errors against the scenario's truth (rad, m) and its fit (px). A
    calibration that fails leaves the model as it was (recorded)."""
    from pegbot.calibrate import calibrate_arm, sim_calibration_scenario
    from pegbot.models.charuco import load_charuco
    from pegbot.models.params import calibrated_params
    from pegbot.planning.exceptions import CalibrationError
    from pegbot.robot_io.sim.station import SimulatedStation

    spec = load_charuco()
    station = SimulatedStation(params, sim_calibration_scenario(scenario), charuco=spec)
    try:
        run = calibrate_arm(station, params, spec)
    except CalibrationError as e:
        return params, {"error": str(e)}
    finally:
        station.close()
    r = run.result
    record = {
        "joint_offset_error_max_rad": float(np.max(np.abs(r.joint_offsets_rad - scenario.joint_offsets))),
        "camera_offset_error_max_m": float(np.max(np.abs(r.camera_offset_m - scenario.camera_offset))),
        "camera_rotation_error_max_rad": float(
            np.max(np.abs(r.camera_rotation_rad - scenario.camera_rotation))
        ),
        "residual_px": r.residual_px,
        "views": r.views,
        "held": sorted(r.held),
    }
    return calibrated_params(params, run.overlay), record


def _error_record(spec: EvalSpec, i: int, error: str, tb: str, in_worker: bool = True) -> dict:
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
        "joint_offset_max_abs_rad": float(np.max(np.abs(scenario.joint_offsets))),
        "camera_offset_max_abs_m": float(np.max(np.abs(scenario.camera_offset))),
        "servo_time_s": None,
        "sim_time_s": None,
        "wall_time_s": None,
        "peak_rss_mb": peak_rss_mb() if in_worker else None,
        "pid": os.getpid() if in_worker else None,
    }


PARENT_CHECK_S = 1.0


def exit_with_parent(parent_pid: int) -> None:
    """In a worker: end this process within PARENT_CHECK_S (s) of the sweep's process
    ending (killed, interrupted), instead of running its batch on for nobody."""

    def watch() -> None:
        while True:
            time.sleep(PARENT_CHECK_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def peak_rss_mb() -> float:
    """The largest resident memory (MiB) this process has held so far (Linux: ru_maxrss
    is in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a success rate k/n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def _progress(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc="episodes", unit="ep", disable=not enabled)


# pydrake 1.51 never frees a diagram that holds a Python LeafSystem (RobotLocomotion/drake
# #23161): every episode's station stays in its process. Closing it frees its camera's world
# and noise (some 60 MB); about 7 MB an episode still stays. So there no process runs more
# than this many stations (a fresh process costs some 3 s of imports and first calls). A
# Drake that frees them (`frees_python_systems`, measured) runs each worker's share in one.
EPISODES_PER_PROCESS = 50


def episodes_per_process(spec: EvalSpec) -> int:
    """Episodes one process runs: all of them where this Drake frees a dropped station,
    else EPISODES_PER_PROCESS stations' worth (an episode that calibrates builds two)."""
    from pegbot.models.drake_compat import frees_python_systems

    if frees_python_systems():
        return max(1, spec.episodes)
    return max(1, EPISODES_PER_PROCESS // (2 if spec.calibrate else 1))


def _batches(episodes: int, workers: int, per_process: int) -> list[list[int]]:
    """Episode indices in consecutive batches of at most `per_process`, of one size, about a
    multiple of `workers` of them (so that the workers run out of work at about the same
    time), and one for each worker that can have one."""
    workers = max(workers, 1)
    count = workers * math.ceil(episodes / (workers * max(per_process, 1)))
    size = max(1, math.ceil(episodes / max(count, 1)))
    return [list(range(i, min(i + size, episodes))) for i in range(0, episodes, size)]


# What each worker of a pool starts with (unless set already): one thread for every library
# that would start its own, since the pool already keeps every core busy. Mesa's llvmpipe
# renders on LP_NUM_THREADS; OpenBLAS's threads, spinning beside another worker's, made
# the episodes 1.4 times slower (its small products: the plane fit, the dynamics).
WORKER_THREADS_ENV = {
    "LP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}


@contextmanager
def worker_threads_env():
    """os.environ with WORKER_THREADS_ENV's defaults while the pool's processes start."""
    saved = {k: os.environ.get(k) for k in WORKER_THREADS_ENV}
    for k, v in WORKER_THREADS_ENV.items():
        os.environ.setdefault(k, v)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_pool(
    spec: EvalSpec, workers: int, progress: bool = True, per_process: int | None = None
) -> list[dict]:
    """Every episode on `workers` processes at a time. Each batch of at most `per_process`
    episodes runs in a fresh process that ends with the batch (no worker recycling inside
    a pool, which deadlocked Python 3.11's executor once): a worker's memory is bounded by
    its batch (default `episodes_per_process(spec)`). A process that dies fails its batch's
    remaining episodes, not the sweep."""
    per_process = episodes_per_process(spec) if per_process is None else per_process
    pending: queue.SimpleQueue = queue.SimpleQueue()
    for batch in _batches(spec.episodes, workers, per_process):
        pending.put(batch)
    results: list[dict] = []
    lock = threading.Lock()

    def slot(bar) -> None:
        while True:
            try:
                batch = pending.get_nowait()
            except queue.Empty:
                return
            with ProcessPoolExecutor(
                max_workers=1,
                mp_context=get_context("spawn"),
                initializer=exit_with_parent,
                initargs=(os.getpid(),),
            ) as pool:
                futures = {pool.submit(run_episode, spec, i): i for i in batch}
                for f in as_completed(futures):
                    try:
                        r = f.result()
                    except Exception as e:  # the process died (BrokenProcessPool) or could not start
                        r = _error_record(spec, futures[f], f"worker process failed: {e}", "", False)
                    with lock:
                        results.append(r)
                        bar.update(1)

    with _progress(spec.episodes, progress) as bar, worker_threads_env():
        threads = [threading.Thread(target=slot, args=(bar,), daemon=True) for _ in range(max(1, workers))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    return sorted(results, key=lambda r: r["episode"])


def run_ray(spec: EvalSpec, address: str | None, workers: int, progress: bool = True) -> list[dict]:
    """Episodes as Ray tasks on the cluster at `address` (a local one when None)."""
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray needs the optional extra: pip install 'pegbot[ray]'") from None
    kwargs = {"include_dashboard": False, "log_to_driver": False, "ignore_reinit_error": True}
    if address:
        ray.init(address=address, **kwargs)
    else:
        ray.init(num_cpus=workers, **kwargs)
    try:
        env = {k: os.environ.get(k, v) for k, v in WORKER_THREADS_ENV.items()}
        per_process = episodes_per_process(spec)
        max_calls = 0 if per_process >= spec.episodes else per_process  # 0: a worker runs on
        task = ray.remote(max_calls=max_calls, runtime_env={"env_vars": env})(
            run_episode
        )  # workers with one thread each, as run_pool
        pending = [task.remote(spec, i) for i in range(spec.episodes)]
        results = []
        with _progress(len(pending), progress) as bar:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                results.extend(ray.get(done))
                bar.update(len(done))
    finally:
        ray.shutdown()
    return sorted(results, key=lambda r: r["episode"])


def failure_kind(reason: str | None) -> str:
    """A failure's reason with its numbers replaced by N, so that like failures count
    together ("lateral error N mm beyond the N mm clearance"); each episode keeps its own."""
    return re.sub(r"(?<![A-Za-z_\d])-?\d+(\.\d+)?", "N", reason or "unknown")


SERVO_GOAL_S = 2.0  # the final approach's visual servo should converge within this (sim time)


def _servo_times(results: list[dict]) -> dict | None:
    """The visual servo's phase durations (s of simulated time): median, largest, and the
    share of the servoed episodes within SERVO_GOAL_S."""
    t = np.array([r["servo_time_s"] for r in results if r.get("servo_time_s") is not None])
    if t.size == 0:
        return None
    return {
        "median": float(np.median(t)),
        "max": float(t.max()),
        "share_within_goal": float(np.mean(t <= SERVO_GOAL_S)),
        "goal_s": SERVO_GOAL_S,
    }


def versions() -> dict:
    """The Python and Drake a sweep ran on (its figures depend on both)."""
    import platform

    from pegbot.models.drake_compat import drake_version

    return {"python": platform.python_version(), "drake": drake_version()}


def summarize(spec: EvalSpec, results: list[dict], wall_time_s: float) -> dict:
    k = sum(r["success"] for r in results)
    n = len(results)
    return {
        "episodes": n,
        "successes": k,
        "success_rate": k / n if n else 0.0,
        "ci95": list(wilson_interval(k, n)),
        "failures": dict(Counter(failure_kind(r["reason"]) for r in results if not r["success"])),
        "errors_m": {
            "hole_estimate": [
                r["hole_estimate_error_m"] for r in results if r["hole_estimate_error_m"] is not None
            ],
            "insertion": [r["insertion_error_m"] for r in results if r["insertion_error_m"] is not None],
        },
        "servo_time_s": _servo_times(results),
        "wall_time_s": wall_time_s,
        # the largest resident memory any worker reached (MiB), at the end of its episodes
        "peak_rss_mb": max((r.get("peak_rss_mb") or 0.0 for r in results), default=None),
        "approach": spec.approach,
        "seed": spec.seed,
        "joint_offset_max_rad": spec.joint_offset_max_rad,
        "camera_offset_max_m": spec.camera_offset_max_m,
        "camera_rotation_max_rad": spec.camera_rotation_max_rad,
        "calibrate": spec.calibrate,
        "versions": versions(),
        "episodes_detail": results,
    }


def evaluate(
    spec: EvalSpec, workers: int = 2, ray_address: str | None | bool = False, progress: bool = True
) -> dict:
    """Run every episode; `ray_address` False: process pool; None or '': local Ray cluster."""
    from pegbot.robot_io.sim.render import renderer

    t0 = time.perf_counter()
    renderer()  # the render engine chosen (GL probed) once, here: the pool's workers inherit it
    if ray_address is False:
        results = run_pool(spec, workers, progress)
    else:
        results = run_ray(spec, ray_address or None, workers, progress)
    return summarize(spec, results, time.perf_counter() - t0)


def write_plots(summary: dict, out_dir: Path) -> list[Path]:
    """Error histograms and success against the calibration error's size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    eps = summary["episodes_detail"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key, title in zip(
        axes, ("hole_estimate", "insertion"), ("hole estimate error", "insertion lateral error"), strict=True
    ):
        data = np.array(summary["errors_m"][key]) * 1000
        ax.hist(data, bins=20, color="tab:blue")
        ax.set_xlabel(f"{title} (mm)")
        ax.set_ylabel("episodes")
    fig.tight_layout()
    p1 = out_dir / "errors.png"
    fig.savefig(p1, dpi=100)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    ok = np.array([e["success"] for e in eps])
    for ax, key, scale, label in (
        (axes[0], "joint_offset_max_abs_rad", 180 / np.pi, "largest joint offset (deg)"),
        (axes[1], "camera_offset_max_abs_m", 1000, "largest camera offset (mm)"),
    ):
        x = np.array([e[key] for e in eps]) * scale
        ax.scatter(x[ok], np.ones(ok.sum()), marker="|", color="tab:green", s=200, label="success")
        ax.scatter(x[~ok], np.zeros((~ok).sum()), marker="|", color="tab:red", s=200, label="failure")
        ax.set_yticks([0, 1], ["failed", "succeeded"])
        ax.set_xlabel(label)
    axes[0].legend(loc="center right")
    fig.suptitle(f"{summary['approach']}: {summary['successes']}/{summary['episodes']} succeeded")
    fig.tight_layout()
    p2 = out_dir / "success_vs_calibration.png"
    fig.savefig(p2, dpi=100)
    plt.close(fig)
    return [p1, p2]
