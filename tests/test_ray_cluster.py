"""The two-node recipe of docs/scale-out.md, as far as one machine allows: a head and a worker node started
with ``ray start`` (two raylets on 127.0.0.1, one CPU each), the work sent with ``--ray-address`` /
``ray.init(address=...)``. Both nodes run shards, the results are the local ones, and a worker node that
is killed mid-run loses its shard to a retry on the head, counted once."""

from __future__ import annotations

import ast
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from expert.parallel import Backend, run_seeds

ray = pytest.importorskip("ray", reason="the ray extra")
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
RAY = str(Path(sys.executable).with_name("ray"))


class Where:
    """A seed's draw and the node that computed it; ``slow`` seconds per seed so both nodes get work."""

    def __init__(self, slow: float = 0.0, marker: str | None = None) -> None:
        self.slow, self.marker = slow, marker

    def setup(self) -> None:
        pass

    def run(self, seed: int) -> tuple[int, np.ndarray, str]:
        time.sleep(self.slow)
        node = ray.get_runtime_context().get_node_id() if ray.is_initialized() else "this process"
        if self.marker is not None:
            Path(self.marker + ".node").write_text(node)
        return seed, np.random.default_rng(seed).standard_normal(3), node


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args: list[str], log: Path) -> subprocess.Popen:
    # its own session: the test ends exactly the processes it started, by their group
    return subprocess.Popen([RAY, "start", "--block", "--disable-usage-stats", "--node-ip-address=127.0.0.1",
                             "--num-cpus=1", f"--dashboard-agent-listen-port={_free_port()}",
                             f"--metrics-export-port={_free_port()}", *args],
                            stdout=log.open("w"), stderr=subprocess.STDOUT, start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)


def _cpus(address: str) -> float:
    ray.init(address=address, logging_level="WARNING")
    try:
        return ray.cluster_resources().get("CPU", 0.0)
    finally:
        ray.shutdown()


@pytest.fixture()
def cluster(tmp_path: Path) -> Iterator[tuple[str, subprocess.Popen]]:
    """``ray start --head`` and ``ray start --address=HEAD`` on this machine; the head's address."""
    port = _free_port()
    address = f"127.0.0.1:{port}"
    # a short temp dir: Ray's sockets live below it and an AF_UNIX path may not exceed 107 bytes
    # (tmp_path's /tmp/pytest-of-root/pytest-NN/<test name>/ leaves too little room)
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")
    head = _start(["--head", f"--port={port}", "--include-dashboard=false",
                   f"--ray-client-server-port={_free_port()}", f"--temp-dir={temp}"],
                  tmp_path / "head.log")
    worker = None
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline or head.poll() is not None:
                    pytest.fail(f"the head did not start: {(tmp_path / 'head.log').read_text()[-3000:]}")
                time.sleep(0.5)
        worker = _start([f"--address={address}"], tmp_path / "worker.log")
        while _cpus(address) < 2:
            if time.monotonic() > deadline or worker.poll() is not None:
                pytest.fail(f"the worker node did not join: {(tmp_path / 'worker.log').read_text()[-3000:]}")
            time.sleep(1)
        yield address, worker
    finally:
        for proc in (worker, head):
            if proc is not None:
                _stop(proc)
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_two_node_cluster_runs_the_same_results_on_both_nodes(cluster, tmp_path):
    address, worker = cluster
    seeds = range(0, 12)
    ref, _ = run_seeds(Where(), seeds, Backend("local", 1), progress=False)
    out, stats = run_seeds(Where(slow=0.2), seeds, Backend("ray", address=address), progress=False,
                           shard_size=3)
    assert [r[0] for r in out] == list(seeds)
    for a, b in zip(ref, out, strict=True):
        np.testing.assert_array_equal(a[1], b[1])
    assert stats.workers == 2 and stats.retried_episodes == 0  # the cluster's CPUs
    assert len({r[2] for r in out}) == 2  # both nodes ran shards

    # the worker node dies while it holds a shard: the shard runs again on the head, counted once
    marker = str(tmp_path / "seen")
    run = subprocess.Popen([sys.executable, "-c", _KILL_NODE_RUN.format(address=address, marker=marker)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           cwd=Path(__file__).parent)
    deadline = time.monotonic() + 120
    while not Path(marker + ".node").exists() and time.monotonic() < deadline and run.poll() is None:
        time.sleep(0.1)
    _stop(worker)  # the whole worker node: its raylet and its worker processes
    stdout, stderr = run.communicate(timeout=300)
    assert run.returncode == 0, stderr[-3000:]
    seeds_out, retried, nodes = ast.literal_eval(stdout.strip().splitlines()[-1])
    assert seeds_out == list(range(12)) and retried >= 3 and retried % 3 == 0 and len(nodes) >= 1


_KILL_NODE_RUN = """
import sys, ray
sys.path.insert(0, ".")
import test_ray_cluster as t
from expert.parallel import Backend, run_seeds
out, stats = run_seeds(t.Where(slow=1.0, marker={marker!r}), range(12), Backend("ray", address={address!r}),
                       progress=False, shard_size=3)
print(repr(([r[0] for r in out], stats.retried_episodes, sorted({{r[2] for r in out}}))))
"""
