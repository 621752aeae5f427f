"""`pegbot eval --firmware`: each episode through the robot's own code path (serial link,
Uno driver, hardware station) against pegbot-fw under simavr, with the same summary."""

import json

import pytest

from tests.conftest import require_toolchain, run_pegbot

pytestmark = pytest.mark.slow

EPISODES = 2
MIN_LINES = 500  # a mission sends a servo frame and a track command every 20 ms
NOISE_RATE = "0.002"  # per byte: some 1000 bytes a second each way, a few corrupted lines a second


# the kind world: these tests are of the wire, not of the room
WORLD = ("--world", "kind")
DRAWS = ("--episodes", str(EPISODES), "--workers", "2", "--seed", "3", "--joint-offset-max", "0.0349", *WORLD)
ONE_DRAW = ("--episodes", "1", "--workers", "1", "--seed", "3", "--joint-offset-max", "0.0349", *WORLD)


def test_eval_through_the_firmware_runs_every_episode_over_the_wire(tmp_path):
    require_toolchain()
    out = tmp_path / "eval"
    r = run_pegbot("eval", "--firmware", *DRAWS, "--json", "--out", out, timeout=900)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["firmware"] is True and summary["episodes"] == EPISODES
    detail = json.loads((out / "eval.json").read_text())["episodes_detail"]
    assert len(detail) == EPISODES
    for ep in detail:
        assert ep["serial"]["lines"] > MIN_LINES, ep
        assert ep["success"] or ep["reason"], ep
    # the same draws as the plain simulation: an episode's scenario is its seed's
    plain = run_pegbot("eval", *DRAWS, "--out", tmp_path / "p", timeout=900)
    assert plain.returncode == 0, plain.stderr
    plain_detail = json.loads((tmp_path / "p" / "eval.json").read_text())["episodes_detail"]
    for a, b in zip(detail, plain_detail, strict=True):
        assert a["joint_offset_max_abs_rad"] == b["joint_offset_max_abs_rad"] > 0 and b["serial"] is None


def test_eval_through_the_firmware_draws_line_noise_per_episode(tmp_path):
    """--fault-rate: each episode's line corrupts bytes at its own drawn rate; the exchanges
    it corrupted are retried (or the run stops, saying so), and the records say the rate."""
    require_toolchain()
    out = tmp_path / "noisy"
    r = run_pegbot(
        "eval", "--firmware", "--fault-rate", NOISE_RATE, *ONE_DRAW, "--json", "--out", out, timeout=900
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["fault_rate"] == float(NOISE_RATE)
    for ep in json.loads((out / "eval.json").read_text())["episodes_detail"]:
        assert 0.0 < ep["noise_rate"] <= float(NOISE_RATE), ep
        assert ep["fault"]["injected"], ep
        assert ep["serial"]["retries"] > 0 or "noisy" in (ep["reason"] or ""), ep
