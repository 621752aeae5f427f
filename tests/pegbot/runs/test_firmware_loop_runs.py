"""Firmware in the loop, mission level: `pegbot sim --firmware` runs the real robot's host
code (serial link, driver, hardware station) and pegbot-fw under simavr on the simulated
robot; faults injected at random times during the search, the visual servoing and the
insertion end the run safely (exit 4, the car stopped within 0.6 s, the arm holding, every
log line kept)."""

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from pegbot.models.scenario import scenario_to_toml
from pegbot.runs.sim_run import run_firmware_mission, run_sim_mission
from tests.conftest import require_toolchain, run_pegbot
from tests.pegbot.mission.test_mission import documented_scenarios

pytestmark = pytest.mark.slow

STOP_WITHIN_S = 0.6  # the car keeps moving at most this long after a fault
# the arm finishes the move to the last pulse the board wrote (the search's tilt steps are
# single jumps the servo makes at its own speed), then holds there: over the second half of
# the silent second it moves no more than this
ARM_DRIFT_RAD = 2e-3
CAMERA_FAULTS = ("camera-timeout", "camera-lost")
FAULT_KINDS = ("unplug", "reset", "stall", "camera-timeout", "camera-lost")
FAULT_PHASES = ("search", "visual", "insert")
NOISE_RATE = 1e-4  # bytes corrupted per byte, both ways


@pytest.fixture(scope="module")
def toolchain():
    require_toolchain()


HELD_OUT = 3  # seeded scenarios run both ways
# the same missions, their servo frames timed by the serial round trips instead of at once:
# a marginal one (link 4 grazing the board) may go either way
MAX_SUCCESS_DEFICIT = 1
HOLE_ESTIMATE_AGREEMENT_M = 0.005


def test_the_mission_through_the_firmware_succeeds_as_in_the_plain_simulation(params, toolchain):
    plain, fw = [], []
    for scenario in documented_scenarios(HELD_OUT, 2026):
        plain.append(run_sim_mission(params, scenario))
        fw.append(run_firmware_mission(params, scenario))
        assert fw[-1].serial["lines"] > 500 and fw[-1].fault is None
    assert sum(r.success for r in fw) >= sum(r.success for r in plain) - MAX_SUCCESS_DEFICIT, [
        (p.reason, f.reason) for p, f in zip(plain, fw, strict=True)
    ]
    for p, f in zip(plain, fw, strict=True):
        if p.hole_estimate_error_m is not None and f.hole_estimate_error_m is not None:
            assert abs(f.hole_estimate_error_m - p.hole_estimate_error_m) < HOLE_ESTIMATE_AGREEMENT_M


@pytest.fixture(scope="module")
def fault_scenario(tmp_path_factory):
    """The scenario the faults are injected into: the first of the held-out placements,
    not the built-in one. Every plan keeps link 4 2 mm off the board at full depth; under
    the firmware's timing the built-in placement's tilt at depth eats that (a graze, whose
    exit status 1 would hide the faults' own), depending on the renderer's last pixel."""
    path = tmp_path_factory.mktemp("scenario") / "scenario.toml"
    path.write_text(scenario_to_toml(next(iter(documented_scenarios(1, 2026)))))
    return path


@pytest.fixture(scope="module")
def clean_run(toolchain, tmp_path_factory, fault_scenario):
    """That scenario through the firmware, without faults: its phases' times."""
    out = tmp_path_factory.mktemp("clean")
    r = run_pegbot(
        "sim", "--firmware", "--scenario", fault_scenario, "--json", "--serial-log", out / "lines.jsonl",
        timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["success"] and data["serial"]["lines"] > 500
    return data


def _fault_run(out_dir, fault: str, scenario):
    log, lines = out_dir / "run.jsonl", out_dir / "lines.jsonl"
    r = run_pegbot(
        "sim", "--firmware", "--scenario", scenario, "--fault", fault, "--json", "--log", log,
        "--serial-log", lines, timeout=600,
    )  # fmt: skip
    return r, log, lines


def _fault_times(clean_run):
    rng = np.random.default_rng(20261213)
    phases = {p["name"]: p for p in clean_run["phases"]}
    out = []
    for kind in FAULT_KINDS:
        for name in FAULT_PHASES:
            p = phases[name]
            t = rng.uniform(p["t_start"] + 0.05, p["t_end"] - 0.05)
            out.append((kind, name, f"{kind}@{t:.3f}"))
    return out


def test_every_fault_in_every_phase_stops_the_robot_safely(clean_run, fault_scenario, tmp_path):
    cases = _fault_times(clean_run)
    dirs = []
    for i, _ in enumerate(cases):
        d = tmp_path / f"case{i}"
        d.mkdir()
        dirs.append(d)
    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = zip(cases, dirs, strict=True)
        results = list(pool.map(lambda c: _fault_run(c[1], c[0][2], fault_scenario), runs))
    problems = []
    for (kind, phase, fault), (r, log, lines) in zip(cases, results, strict=True):
        where = f"{fault} (during {phase})"
        if kind in CAMERA_FAULTS and phase == "insert" and r.returncode == 0:
            # the insertion is played open-loop: no frame is read after the fault, and the
            # mission ends as it would have; the fault is still recorded
            data = json.loads(r.stdout)
            assert data["success"] and data["fault"]["injected"][0]["kind"] == kind, where
            assert data["fault"]["error"] is None, where
            continue
        if r.returncode != 4 or "Traceback" in r.stderr or len(r.stderr.strip().splitlines()) != 1:
            problems.append(f"{where}: exit {r.returncode}, stderr {r.stderr!r}")
            continue
        data = json.loads(r.stdout)
        f = data["fault"]
        print(
            f"{where}: {f['error_kind']} after {f['detected_t_s'] - f['injected'][0]['t_s']:.3f} s; "
            f"drive off {f['motors_off_after_s']} s, car stopped {f['car_stopped_after_s']:.3f} s, "
            f"arm moved {f['arm_moved_rad']:.4f} rad"
        )
        assert not data["success"] and data["reason"].startswith("device: ")
        assert f["injected"][0]["kind"] == kind and f["error"], where
        if f["motors_off_after_s"] is None or f["motors_off_after_s"] > STOP_WITHIN_S:
            problems.append(f"{where}: motors off after {f['motors_off_after_s']} s")
        if f["car_stopped_after_s"] > STOP_WITHIN_S:
            problems.append(f"{where}: car stopped after {f['car_stopped_after_s']:.3f} s")
        if f["arm_drift_rad"] > ARM_DRIFT_RAD:
            moved, drift = f["arm_moved_rad"], f["arm_drift_rad"]
            problems.append(f"{where}: arm moved {moved:.4f} rad, then drifted {drift:.5f} rad")
        # the run log: complete, in order, each line a JSON object
        events = [json.loads(x) for x in log.read_text().splitlines()]
        names = [e["event"] for e in events]
        assert "device_error" in names and names[-1] == "judged", (where, names[-5:])
        starts = [e["phase"] for e in events if e["event"] == "phase_start"]
        ends = [e["phase"] for e in events if e["event"] == "phase_end"]
        assert starts[: len(ends)] == ends and len(starts) - len(ends) <= 1, where
        # the serial log: every line sent is there, on the simulation's clock
        serial = [json.loads(x) for x in lines.read_text().splitlines()]
        assert sum(x["dir"] == "tx" for x in serial) == data["serial"]["lines"], where
        t = [x["t"] for x in serial]
        assert t == sorted(t) and t[-1] <= data["sim_time_s"] + 1e-9, where
    assert not problems, "\n".join(problems)


@pytest.fixture(scope="module")
def noise_scenario(tmp_path_factory):
    """The placement the noisy wire is tried on: the third held-out one. The first two
    graze link 4 on the board at full depth once the retries retime the servo frames (the
    2 mm every plan leaves there, see the README's evaluation): a mission failure that
    says nothing of the wire's."""
    path = tmp_path_factory.mktemp("noise") / "scenario.toml"
    path.write_text(scenario_to_toml(list(documented_scenarios(3, 2026))[2]))
    return path


@pytest.fixture(scope="module")
def noise_clean_run(toolchain, noise_scenario):
    """That placement through the firmware, without noise: its phases' times."""
    r = run_pegbot("sim", "--firmware", "--scenario", noise_scenario, "--json", timeout=600)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["success"], data["reason"]
    return data


@pytest.mark.parametrize(("rate", "from_phase"), [(NOISE_RATE, None), (10 * NOISE_RATE, "plan")])
def test_with_a_noisy_wire_the_mission_succeeds_and_counts_its_retries(
    noise_clean_run, noise_scenario, tmp_path, rate, from_phase
):
    """Noise all along, or ten times as much from the plan on (through the visual servoing
    and the insertion: the search and the alignment, timed differently by the retries, may
    otherwise take a marginal scenario elsewhere)."""
    t = (
        0.0
        if from_phase is None
        else next(p["t_start"] for p in noise_clean_run["phases"] if p["name"] == from_phase)
    )
    r, log, lines = _fault_run(tmp_path, f"noise:{rate}@{t:.3f}", noise_scenario)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["success"], data["reason"]
    assert data["serial"]["errors"] >= 1 and data["serial"]["retries"] >= data["serial"]["errors"]
    serial = [json.loads(x) for x in lines.read_text().splitlines()]
    assert sum(x["dir"] == "tx" for x in serial) == data["serial"]["lines"]


# one flipped bit in a thousand bytes, both ways, from the start: every exchange matched by
# its number (the run succeeds); five in a thousand: the link stops the run, naming the noise
SURVIVED_NOISE = 0.001
STOPPING_NOISE = 0.005


def test_the_link_survives_noise_from_the_start_and_stops_where_it_is_too_much(toolchain, tmp_path):
    """The fourth held-out placement (the second and third graze link 4 at full depth once
    the retries retime the servo frames: the 2 mm margin, not the wire)."""
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(scenario_to_toml(list(documented_scenarios(4, 2026))[3]))
    (tmp_path / "a").mkdir()
    r, _, lines = _fault_run(tmp_path / "a", f"noise:{SURVIVED_NOISE}@0", scenario)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["success"] and data["serial"]["errors"] >= 10, data["serial"]
    sent = [json.loads(x) for x in lines.read_text().splitlines() if '"tx"' in x]
    # every attempt of a line keeps its sequence number: no number is skipped
    numbers = [int(x["line"].split(" ", 1)[0]) for x in sent if x["line"].strip()]
    assert all(b - a in (0, 1) for a, b in zip(numbers, numbers[1:], strict=False)), numbers[:50]
    (tmp_path / "b").mkdir()
    r, _, _ = _fault_run(tmp_path / "b", f"noise:{STOPPING_NOISE}@0", scenario)
    assert r.returncode == 4, r.stderr
    data = json.loads(r.stdout)
    assert "noisy" in data["fault"]["error"] and data["fault"]["car_stopped_after_s"] < STOP_WITHIN_S
    ours = [x for x in r.stderr.strip().splitlines() if not x.startswith("INFO:drake:")]
    assert len(ours) == 1 and "noisy" in ours[0] and "Traceback" not in r.stderr


def test_bad_fault_arguments_are_usage_errors(tmp_path):
    for args in (
        ("--firmware", "--fault", "melt@3"),
        ("--firmware", "--fault", "noise@1"),
        ("--fault", "unplug@3"),
        ("--serial-log", str(tmp_path / "x.jsonl")),
        ("--firmware", "--boot-delay", "-1"),
    ):
        r = run_pegbot("sim", *args, timeout=120)
        assert r.returncode == 2, (args, r.stderr)
        assert "Traceback" not in r.stderr and "error" in r.stderr, args


def test_a_scenario_file_runs_through_the_firmware(params, toolchain, tmp_path):
    """The held-out placement closest to the board's edge (README's documented scenarios)."""
    scenario = next(iter(documented_scenarios(1, 7)))
    path = tmp_path / "scenario.toml"
    path.write_text(scenario_to_toml(scenario))
    r = run_pegbot("sim", "--firmware", "--scenario", path, "--json", timeout=600)
    data = json.loads(r.stdout)
    assert r.returncode == (0 if data["success"] else 1), r.stderr
    assert data["serial"]["lines"] > 100
