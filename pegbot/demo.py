"""`pegbot demo` (what `make demo` runs): the whole mission in simulation on the default
scenario, with its report and files under out/demo."""

from __future__ import annotations

import json
from pathlib import Path

from pegbot.models import load_robot_params
from pegbot.models.scenario import Scenario, default_scenario
from pegbot.planning.planner import VerifiedPlanner
from pegbot.preview import look_at_run, shared_meshcat
from pegbot.runs.sim_run import run_sim_mission, write_run_files


def run_demo(out_dir: Path, params_file: str | None = None, scenario: Scenario | None = None) -> dict:
    """Run the mission, write report.json, preview.html, camera.png, plan.png and run.jsonl."""
    params = load_robot_params(params_file)
    scenario = scenario or default_scenario(params.task)  # the board where the robot's task puts it
    meshcat = shared_meshcat()
    meshcat.Delete()
    planner = VerifiedPlanner(params)
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / "run.jsonl"
    log_path.unlink(missing_ok=True)
    report = run_sim_mission(params, scenario, log_path=log_path, meshcat=meshcat, planner=planner)
    look_at_run(meshcat, scenario.p_WH())
    files = write_run_files(report, out_dir, params, meshcat, planner)
    data = report.to_json()
    data["scenario"] = {
        "p_WH": scenario.p_WH().tolist(),
        "axis_W": scenario.axis_W().tolist(),
        "seed": scenario.seed,
    }
    data["files"] = ["report.json", *files, "run.jsonl"]
    (out_dir / "report.json").write_text(json.dumps(data, indent=2))
    return data


def print_summary(report: dict, out_dir: Path) -> None:
    verdict = "SUCCESS" if report["success"] else f"FAILED ({report['reason']})"

    def mm(x):
        return "n/a" if x is None else f"{x * 1000:.2f} mm"

    print(f"pegbot demo: the whole mission in simulation: {verdict}")
    print(
        f"  the hole measured from the car {mm(report['hole_estimate_error_m'])} off (the visual approach "
        "then aims the peg on the camera)"
    )
    print(
        f"  peg {mm(report['insertion_depth_m'])} deep, {mm(report['insertion_error_m'])} off the hole's axis"
    )
    print(f"  {report['sim_time_s']:.1f} s simulated in {report['wall_time_s']:.1f} s of wall time")
    print("  wrote " + ", ".join(str(out_dir / f) for f in report["files"]))
