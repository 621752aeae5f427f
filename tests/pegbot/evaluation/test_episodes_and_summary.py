"""The evaluation: its episodes drawn and run, the pool and Ray, the summary."""

from collections import Counter

import pytest

from pegbot.evaluation import EvalSpec, draw_scenario, evaluate, failure_kind, wilson_interval
from pegbot.evaluation.episodes import draw_noise_rate, noise_faults
from pegbot.models.scenario import Scenario, scenario_to_toml


def test_line_noise_is_drawn_per_episode_without_moving_the_other_draws():
    clean, noisy = (
        EvalSpec(episodes=40, seed=7),
        EvalSpec(episodes=40, seed=7, firmware=True, fault_rate=0.004),
    )
    rates = [draw_noise_rate(noisy, i) for i in range(40)]
    assert all(0.0 <= r <= 0.004 for r in rates) and len(set(rates)) == 40
    assert rates == [draw_noise_rate(noisy, i) for i in range(40)]  # seeded by (seed, episode)
    assert max(rates) > 0.003 and min(rates) < 0.001  # spread over the range, not a constant
    assert all(draw_noise_rate(clean, i) == 0.0 for i in range(40)) and noise_faults(0.0) == ()
    assert all(
        scenario_to_toml(draw_scenario(clean, i)) == scenario_to_toml(draw_scenario(noisy, i))
        for i in range(40)
    )
    (fault,) = noise_faults(rates[0])
    assert (fault.kind, fault.t_s, fault.rate) == ("noise", 0.0, rates[0])


def test_wilson_interval():
    lo, hi = wilson_interval(95, 100)
    assert lo == pytest.approx(0.888, abs=1e-3) and hi == pytest.approx(0.978, abs=1e-3)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0


def test_episodes_are_reproducible():
    spec = EvalSpec(3, 42, Scenario(), 0.03, 0.002)
    assert draw_scenario(spec, 1) == draw_scenario(spec, 1)
    assert draw_scenario(spec, 1) != draw_scenario(spec, 2)
    s = draw_scenario(spec, 0)
    assert max(abs(x) for x in s.joint_offsets) <= 0.03 and max(abs(x) for x in s.camera_offset) <= 0.002
    assert 0.22 <= s.target.lateral <= 0.28


@pytest.mark.slow
def test_eval_on_a_local_ray_cluster(tmp_path):
    pytest.importorskip("ray")
    summary = evaluate(
        EvalSpec(2, 3, Scenario.kind(), world="kind"), workers=2, ray_address=None, progress=False
    )
    assert summary["episodes"] == 2
    assert set(summary) >= {"successes", "success_rate", "ci95", "failures", "errors_m", "wall_time_s"}


def test_failures_are_counted_by_kind():
    assert failure_kind("lateral error 2.01 mm beyond the 2.0 mm clearance") == failure_kind(
        "lateral error 2.77 mm beyond the 2.0 mm clearance"
    )
    assert failure_kind("collision: board / link4 at t = 8.27 s") == "collision: board / link4 at t = N s"
    assert (
        failure_kind("peg stopped at -0.1 mm of the planned 25 mm")
        == "peg stopped at N mm of the planned N mm"
    )
    assert failure_kind(None) == "unknown"


@pytest.mark.slow
def test_eval_on_the_process_pool():
    summary = evaluate(EvalSpec(2, 3, Scenario()), workers=2, progress=False)
    assert summary["episodes"] == 2 and [e["episode"] for e in summary["episodes_detail"]] == [0, 1]
    assert summary["visual_time_s"] is None or summary["visual_time_s"]["max"] > 0
    gaps = [e["wall_gap_m"] for e in summary["episodes_detail"] if e["wall_gap_m"] is not None]
    if gaps:  # the summary's are the episodes' own
        assert summary["wall_gap_m"]["min"] == min(gaps) and summary["wall_gap_m"]["episodes"] == len(gaps)
        assert summary["wall_gap_m"]["min"] <= summary["wall_gap_m"]["p05"] <= summary["wall_gap_m"]["median"]
    assert summary["peak_rss_mb"] > 100.0  # a worker holds Drake, VTK and a station at least


@pytest.mark.slow
def test_no_worker_process_runs_more_than_its_batch():
    """pydrake 1.51 keeps every station a process built: a process ends after its batch."""
    from pegbot.evaluation.pool import run_pool

    results = run_pool(
        EvalSpec(3, 5, Scenario.kind(), world="kind"), workers=1, progress=False, per_process=2
    )
    assert [r["episode"] for r in results] == [0, 1, 2]
    by_pid = Counter(r["pid"] for r in results)
    assert sorted(by_pid.values()) == [1, 2], by_pid


def test_batches_cover_every_episode_once_and_feed_every_worker():
    from pegbot.evaluation.pool import batches as make_batches

    for episodes, workers, per in ((200, 2, 8), (2, 2, 8), (7, 3, 2), (1, 4, 8), (200, 2, 50), (201, 2, 50)):
        batches = make_batches(episodes, workers, per)
        assert sorted(i for b in batches for i in b) == list(range(episodes))
        assert max(len(b) for b in batches) <= per
        assert len(batches) >= min(workers, episodes)
    # whole rounds of batches: no worker is left alone with a last batch
    assert [len(b) for b in make_batches(200, 2, 50)] == [50] * 4
    assert len(make_batches(201, 2, 50)) % 2 == 0


def test_an_episode_that_raises_is_a_failure_not_the_end_of_the_sweep(monkeypatch):
    import pegbot.runs.sim_run
    from pegbot.evaluation import run_episode

    def broken(*a, **k):
        raise RuntimeError("the simulator fell over")

    monkeypatch.setattr(pegbot.runs.sim_run, "run_sim_mission", broken)
    r = run_episode(EvalSpec(1, 3, Scenario()), 0)
    assert r["success"] is False and r["reason"] == "error: RuntimeError: the simulator fell over"
    assert "Traceback" in r["traceback"]
    assert failure_kind(r["reason"]) == r["reason"]
