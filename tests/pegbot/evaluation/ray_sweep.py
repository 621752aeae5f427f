"""A sweep on a two-node Ray cluster on this machine's loopback, its worker node removed
once the first episode is in: run as a script (Ray's loopback setting must come before
Ray is imported), it prints JSON of what happened. Used by test_ray_cluster.py."""

import json
import os
import socket
import sys
import threading
import time
from pathlib import Path

from pegbot.evaluation.cluster import LOOPBACK_ENV

os.environ.update(LOOPBACK_ENV)

import ray  # noqa: E402
from ray.cluster_utils import Cluster  # noqa: E402

from pegbot.evaluation import EvalSpec, evaluate  # noqa: E402

RAY_NAMES = ("raylet", "gcs_server", "ray::")


def ray_pids() -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            comm = (d / "comm").read_text().strip()
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if (
            comm.startswith(RAY_NAMES)
            or "ray/_private" in cmd
            or "ray/dashboard" in cmd
            or "ray/autoscaler" in cmd
        ):
            pids.append(int(d.name))
    return pids


def _addr(hexaddr: str) -> str:
    host, port = hexaddr.split(":")
    raw = bytes.fromhex(host)
    if len(raw) == 4:
        ip = socket.inet_ntop(socket.AF_INET, raw[::-1])
    else:  # four little-endian 32-bit words
        ip = socket.inet_ntop(socket.AF_INET6, b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4)))
    return f"{ip}:{int(port, 16)}"


def sockets(pids: list[int]) -> dict:
    """The TCP sockets of `pids`: {"listen": [local addresses], "connected": [remote addresses]}."""
    inodes = set()
    for pid in pids:
        try:
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                link = os.readlink(fd)
                if link.startswith("socket:["):
                    inodes.add(link[8:-1])
        except OSError:
            continue
    out = {"listen": [], "connected": []}
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            if f[9] not in inodes:
                continue
            if f[3] == "0A":
                out["listen"].append(_addr(f[1]))
            elif f[3] == "01":
                out["connected"].append(_addr(f[2]))
    return out


def main(out_dir: str, episodes: int) -> None:
    cluster = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 1, "node_ip_address": "127.0.0.1", "include_dashboard": False},
    )
    worker = cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1")
    cluster.wait_for_nodes()
    # offsets this large fail some episodes: their files must come back from the worker nodes
    spec = EvalSpec(episodes=episodes, seed=3, out_dir=out_dir, joint_offset_max_rad=0.3, world="kind")
    journal = Path(out_dir) / "episodes.jsonl"
    seen: dict = {}

    def kill_worker_node() -> None:
        while not (journal.exists() and journal.read_text().count("\n") >= 1):
            time.sleep(0.1)
        seen["nodes"] = [n["NodeManagerAddress"] for n in ray.nodes()]
        seen["sockets"] = sockets(ray_pids())
        seen["journal_at_removal"] = journal.read_text().count("\n")
        cluster.remove_node(worker)
        seen["removed"] = True

    killer = threading.Thread(target=kill_worker_node, daemon=True)
    killer.start()
    address = cluster.address
    summary = evaluate(spec, workers=2, ray_address=address, progress=False)
    killer.join(timeout=60)
    cluster.shutdown()
    print(
        json.dumps(
            {
                "address": address,
                "episodes": summary["episodes"],
                "successes": summary["successes"],
                **seen,
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
