"""A sweep on a two-node Ray cluster (head and worker started on this machine, both on
127.0.0.1), the worker node removed mid-sweep: every episode comes back exactly once, and no
node, listener or connection of Ray's uses another address than the loopback."""

import ipaddress
import json
import subprocess
import sys
from pathlib import Path

import pytest

EPISODES = 4


def loopback(addr: str) -> bool:
    ip = ipaddress.ip_address(addr.rsplit(":", 1)[0])
    mapped = getattr(ip, "ipv4_mapped", None)
    return ip.is_loopback or (mapped is not None and mapped.is_loopback)


@pytest.mark.slow
def test_a_sweep_survives_a_lost_node_with_every_episode_once(tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "sweep"
    script = Path(__file__).with_name("ray_sweep.py")
    r = subprocess.run(
        [sys.executable, str(script), str(out), str(EPISODES)], capture_output=True, text=True, timeout=900
    )
    assert r.returncode == 0, r.stderr[-3000:]
    data = json.loads(r.stdout.strip().splitlines()[-1])
    assert data["removed"] and data["journal_at_removal"] < EPISODES
    assert data["address"].startswith("127.0.0.1:")
    assert data["nodes"] == ["127.0.0.1", "127.0.0.1"]
    assert data["sockets"]["listen"] and all(loopback(a) for a in data["sockets"]["listen"]), data["sockets"]
    assert all(loopback(a) for a in data["sockets"]["connected"]), data["sockets"]
    records = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert sorted(x["episode"] for x in records) == list(range(EPISODES))  # each exactly once
    assert data["episodes"] == EPISODES
    assert not any(str(x.get("reason", "")).startswith("error:") for x in records)
    failed = [x for x in records if not x["success"]]
    assert failed and all("_shipped" not in x for x in records)
    for x in failed:  # written by the driver, from what the worker sent back
        assert (out / x["files"]["scenario"]).is_file() and (out / x["files"]["recording"]).stat().st_size > 0
        assert str(out) in x["reproduce"]
