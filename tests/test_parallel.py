"""expert.parallel: the same results in seed order whatever the backend, the number of workers or the shard
size; a worker that dies is retried and counted, its shard accepted once; a task's own error is not retried;
bad backends are named before any work."""

from __future__ import annotations

import os
import signal
import sys

import numpy as np
import pytest

from expert.parallel import Backend, run_seeds, shard

ray = pytest.importorskip("ray", reason="the ray extra")
# the tasks below live in this test module, which Ray's worker processes cannot import: send them by value
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])


class Draws:
    """A result that is a function of its seed alone, and the process that computed it."""

    def setup(self) -> None:
        self.pid = os.getpid()

    def run(self, seed: int) -> tuple[int, np.ndarray, int]:
        return seed, np.random.default_rng(seed).standard_normal(4), self.pid


class DiesOnce(Draws):
    """Kills its own worker process (SIGKILL: no clean-up, as the OOM killer or a lost node) the first time
    it reaches ``die_at``, anywhere: the marker file is created once across all processes."""

    def __init__(self, marker: str, die_at: int) -> None:
        self.marker, self.die_at = marker, die_at

    def run(self, seed: int) -> tuple[int, np.ndarray, int]:
        if seed == self.die_at:
            try:
                os.close(os.open(self.marker, os.O_CREAT | os.O_EXCL))
            except FileExistsError:
                pass
            else:
                os.kill(os.getpid(), signal.SIGKILL)
        return super().run(seed)


class Fails(Draws):
    def run(self, seed: int) -> tuple[int, np.ndarray, int]:
        if seed == 5:
            raise ZeroDivisionError("the task's own bug")
        return super().run(seed)


@pytest.fixture(scope="module")
def ray_2cpus():
    """A local Ray with 2 CPUs for the module (run_seeds uses a Ray that is already up, and leaves it up)."""
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING")
    yield Backend("ray", 2)
    ray.shutdown()


def _same(a: list, b: list) -> None:
    assert [r[0] for r in a] == [r[0] for r in b]
    for ra, rb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ra[1], rb[1])


def test_shards_are_consecutive_blocks_that_cover_the_seeds():
    seeds = list(range(10, 33))
    blocks = shard(seeds, 2, 5)
    assert [len(b) for b in blocks] == [5, 5, 5, 5, 3] and sum(blocks, []) == seeds
    assert sum(shard(seeds, 2), []) == seeds  # the configured size


def test_results_do_not_depend_on_workers_shards_or_backend(ray_2cpus):
    seeds = range(100, 120)
    ref, stats1 = run_seeds(Draws(), seeds, Backend("local", 1), progress=False)
    assert [r[0] for r in ref] == list(seeds) and stats1.retried_episodes == 0
    assert len({r[2] for r in ref}) == 1 and ref[0][2] == os.getpid()  # one worker: this process
    two, stats2 = run_seeds(Draws(), seeds, Backend("local", 2), progress=False, shard_size=3)
    _same(ref, two)
    assert len({r[2] for r in two}) == 2 and os.getpid() not in {r[2] for r in two}
    assert stats2.shards == 7 and stats2.retried_episodes == 0
    on_ray, stats3 = run_seeds(Draws(), seeds, ray_2cpus, progress=False, shard_size=4)
    _same(ref, on_ray)
    assert stats3.backend == "ray" and stats3.workers == 2 and stats3.shards == 5


@pytest.mark.parametrize("backend", ["local", "ray"])
def test_a_dead_worker_is_retried_and_counted_once(tmp_path, backend, request):
    be = request.getfixturevalue("ray_2cpus") if backend == "ray" else Backend("local", 2)
    seeds = range(0, 12)
    ref, _ = run_seeds(Draws(), seeds, Backend("local", 1), progress=False)
    marker = tmp_path / "died"
    seen: list[int] = []
    out, stats = run_seeds(DiesOnce(str(marker), die_at=7), seeds, be, progress=False, shard_size=3,
                           postfix=lambda done: seen.append(len(done)) or {})
    assert marker.exists()  # a worker did die
    _same(ref, out)  # every seed once, in order, with its own result
    # seeds 6..8 were lost with the worker and run again: 3 episodes, 1 shard; the progress bar counted
    # every shard once (4 shards of 3: never past 12)
    assert (stats.retried_episodes, stats.retried_shards, stats.lost_workers) == (3, 1, 1)
    assert seen == [3, 6, 9, 12]


def test_a_worker_that_keeps_dying_ends_the_run(tmp_path):
    class AlwaysDies(Draws):
        def run(self, seed: int):
            os.kill(os.getpid(), signal.SIGKILL)

    with pytest.raises(RuntimeError, match=r"seeds 0\.\.1: the worker died 2 times .* after 1 retries"):
        run_seeds(AlwaysDies(), range(2), Backend("local", 2), progress=False, shard_size=2, max_retries=1)


@pytest.mark.parametrize("backend", ["local", "ray"])
def test_a_task_error_is_reported_not_retried(backend, request):
    be = request.getfixturevalue("ray_2cpus") if backend == "ray" else Backend("local", 2)
    with pytest.raises(RuntimeError, match=r"(?s)seeds 4\.\.5: the task failed.*ZeroDivisionError"):
        run_seeds(Fails(), range(8), be, progress=False, shard_size=2)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"name": "dask"}, "unknown backend 'dask'; valid: local, ray"),
    ({"name": "local", "workers": 0}, "workers must be an integer >= 1, got 0"),
    ({"name": "local", "address": "auto"}, "needs the ray backend, not 'local'"),
    ({"name": "ray", "address": "head node"}, "invalid Ray address 'head node'"),
])
def test_bad_backends_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Backend(**kwargs)


def test_repeated_seeds_are_refused():
    with pytest.raises(ValueError, match="seeds must be distinct"):
        run_seeds(Draws(), [1, 2, 1], progress=False)
