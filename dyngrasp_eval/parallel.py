"""Seeded work over many workers — local processes or Ray — with results in seed order.

A *task* is a picklable object with ``setup()`` (what each worker builds once: an env, a policy, a model)
and ``run(seed) -> result``, and a result that depends on its seed alone. The seeds are cut into shards
(blocks of consecutive seeds, sized by ``configs/parallel.yaml``) that workers run and return whole, and
the driver puts the shards back in seed order: the results are the same list whatever the backend, the
number of workers or the shard size.

A worker that dies (killed, out of memory, its node lost) loses the shard it held; the driver runs that
shard again on a fresh worker and counts its seeds in :attr:`RunStats.retried_episodes`. A shard's
results are accepted once, from the one attempt that finished, so nothing is counted twice. An exception
raised by the task itself is a bug, not a lost worker: it ends the run at once with the worker's
traceback. One progress bar (tqdm) in the driver covers all workers.

Backends: ``local`` (``workers`` processes; 1 runs in this process) and ``ray`` (Ray tasks of one CPU
each, on a Ray started for the run with ``workers`` CPUs or on the cluster at ``address``; see
``docs/scale-out.md``). Ray is the optional ``ray`` extra, imported only by the ray backend.
"""

from __future__ import annotations

import ctypes
import math
import multiprocessing as mp
import os
import re
import signal
import socket
import sys
import threading
import time
import traceback
import uuid
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from importlib.util import find_spec
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any, Protocol

import yaml
from tqdm.auto import tqdm

from dyngrasp_eval.interrupts import sigint_blocked, sigint_noted

BACKENDS = ("local", "ray")
SETTINGS: dict[str, int] = yaml.safe_load((Path(__file__).parent / "configs" / "parallel.yaml").read_text())
_ADDRESS = re.compile(r"^(auto|(ray://)?[A-Za-z0-9_.-]+:\d{1,5})$")


class SeedTask(Protocol):
    """What a worker runs: ``setup()`` once per worker, then ``run(seed)`` for each seed of its shards."""

    def setup(self) -> None: ...

    def run(self, seed: int) -> Any: ...


@dataclass(frozen=True)
class Backend:
    """Where the work runs. ``workers``: local processes; with Ray the CPUs of the Ray started for the run
    (default: this machine's), or with ``address`` the shards run at once (default: the cluster's CPUs)."""

    name: str = "local"
    workers: int | None = None
    address: str | None = None

    def __post_init__(self) -> None:
        check_backend(self.name, self.workers, self.address)

    @property
    def label(self) -> str:
        if self.name == "local":
            return f"local, {self.local_workers} worker(s)"
        where = self.address or "a local Ray"
        return f"ray ({where}, {self.workers if self.workers else 'all'} CPU(s))"

    @property
    def local_workers(self) -> int:
        return self.workers or 1


def check_backend(name: str, workers: int | None, address: str | None) -> None:
    """Refuse a backend that cannot run, naming the bad value (before any work starts)."""
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; valid: {', '.join(BACKENDS)}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if address is not None:
        if name != "ray":
            raise ValueError(f"a Ray address ({address!r}) needs the ray backend, not {name!r}")
        if not _ADDRESS.match(address):
            raise ValueError(f"invalid Ray address {address!r}: expected auto, HOST:PORT or ray://HOST:PORT")
    if name == "ray" and find_spec("ray") is None:
        raise ValueError("the ray backend needs Ray: pip install -e '.[ray]' (the ray extra)")


@dataclass
class RunStats:
    """What the run did besides its results: shards, retries (seeds run again after a worker died)."""

    backend: str
    workers: int
    shards: int
    shard_size: int
    retried_shards: int = 0
    retried_episodes: int = 0
    lost_workers: int = 0
    startup_s: float = 0.0
    """Starting the backend (a local Ray's start-up, or connecting to a cluster); 0 for local."""
    wall_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def shard(seeds: Sequence[int], workers: int, size: int | None = None) -> list[list[int]]:
    """Consecutive blocks of ``seeds``: ``size`` each, or about ``shards_per_worker`` per worker."""
    n = len(seeds)
    if size is None:
        size = max(1, min(SETTINGS["max_shard"], math.ceil(n / (workers * SETTINGS["shards_per_worker"]))))
    if size < 1:
        raise ValueError(f"shard size must be >= 1, got {size}")
    return [list(seeds[i:i + size]) for i in range(0, n, size)]


def run_seeds(
    task: SeedTask,
    seeds: Sequence[int],
    backend: Backend | None = None,
    *,
    progress: bool = True,
    desc: str = "",
    postfix: Callable[[list[Any]], dict[str, Any]] | None = None,
    shard_size: int | None = None,
    max_retries: int | None = None,
) -> tuple[list[Any], RunStats]:
    """``[task.run(s) for s in seeds]``, on ``backend``'s workers; also the run's :class:`RunStats`.

    ``postfix(results so far)`` labels the progress bar (e.g. successes); ``max_retries`` (default from
    ``configs/parallel.yaml``) attempts more per shard before a worker death ends the run."""
    backend = backend or Backend()
    seeds = [int(s) for s in seeds]
    if len(set(seeds)) != len(seeds):
        raise ValueError("seeds must be distinct: a seed names one episode")
    retries = SETTINGS["max_retries"] if max_retries is None else int(max_retries)
    t0 = time.perf_counter()
    bar = tqdm(total=len(seeds), desc=desc or None, unit="ep", disable=not progress)
    done: list[Any] = []

    def advance(results: list[Any]) -> None:
        done.extend(results)
        bar.update(len(results))
        if postfix is not None:
            bar.set_postfix(postfix(done))

    try:
        if backend.name == "ray":
            by_shard, stats = _run_ray(task, seeds, backend, shard_size, retries, advance)
        else:
            by_shard, stats = _run_local(task, seeds, backend.local_workers, shard_size, retries, advance)
    finally:
        bar.close()
    stats.wall_s = time.perf_counter() - t0
    return [r for results in by_shard for r in results], stats


# ---------------------------------------------------------------------------- local processes
def _run_local(task: SeedTask, seeds: list[int], workers: int, size: int | None, retries: int,
               advance: Callable[[list[Any]], None]) -> tuple[list[list[Any]], RunStats]:
    shards = shard(seeds, workers, size)
    stats = RunStats("local", workers, len(shards), len(shards[0]) if shards else 0)
    if workers == 1:  # in this process: nothing to lose but the run itself
        task.setup()
        out = []
        for s in shards:
            out.append([task.run(seed) for seed in s])
            advance(out[-1])
        return out, stats
    return _Pool(task, workers, shards, retries, stats, advance).run(), stats


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """Make this (worker) process end when the process ``parent_pid`` that started it ends, however that
    ends (SIGKILL included): Linux's parent-death signal (``prctl(PR_SET_PDEATHSIG, SIGKILL)``), and
    everywhere a daemon thread that exits the process once ``os.getppid()`` is no longer ``parent_pid``
    (an orphan is re-parented). Without it a killed driver's workers live on under PID 1, blocked on
    their pipes. Ctrl-C is the driver's to handle: the worker ignores SIGINT (a terminal sends it to the
    whole process group) and is stopped by the driver."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):  # started with SIGINT blocked (_Pool._start): ignored from now
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl in this C library: the watchdog below alone
            pass
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def _local_worker(conn: Connection, task: SeedTask, parent_pid: int) -> None:
    """A pool process: set up on its first shard, then run shards until told to stop (``None``); it dies
    with its driver (:func:`die_with_parent`)."""
    die_with_parent(parent_pid)
    ready = False
    while True:
        msg = conn.recv()
        if msg is None:
            return
        index, seeds = msg
        try:
            if not ready:
                task.setup()
                ready = True
            conn.send((index, True, [task.run(s) for s in seeds]))
        except Exception:  # noqa: BLE001 - the task's bug, reported to the driver with its traceback
            conn.send((index, False, traceback.format_exc()))


class _Pool:
    """Processes with a pipe each: the driver sees which shard a dead process held (its sentinel fires),
    which ``concurrent.futures`` (a broken pool fails every pending future) cannot tell it."""

    def __init__(self, task: SeedTask, workers: int, shards: list[list[int]], retries: int, stats: RunStats,
                 advance: Callable[[list[Any]], None]) -> None:
        self.task, self.shards, self.retries, self.stats, self.advance = task, shards, retries, stats, advance
        self.ctx = mp.get_context()
        self.procs: dict[int, tuple[Any, Connection]] = {}
        self.busy: dict[int, int] = {}
        self.attempts = [0] * len(shards)
        self.pending = deque(range(len(shards)))
        self.results: dict[int, list[Any]] = {}
        self.next_id = 0
        self.workers = workers

    def _start(self) -> None:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=_local_worker, args=(child, self.task, os.getpid()), daemon=True)
        with sigint_blocked():  # the child ignores SIGINT before it can take one (die_with_parent)
            proc.start()
        child.close()
        self.procs[self.next_id] = (proc, parent)
        self.next_id += 1

    def run(self) -> list[list[Any]]:
        with sigint_noted() as interrupted:
            return self._run(interrupted)

    def _run(self, interrupted: Callable[[], bool]) -> list[list[Any]]:
        try:
            for _ in range(self.workers):
                self._start()
            while len(self.results) < len(self.shards):
                if interrupted():  # a Ctrl-C whose KeyboardInterrupt Python's at-fork hooks swallowed
                    raise KeyboardInterrupt
                for wid in [w for w in self.procs if w not in self.busy]:
                    if not self.pending:
                        break
                    index = self.pending.popleft()
                    self.attempts[index] += 1
                    self.busy[wid] = index
                    self.procs[wid][1].send((index, self.shards[index]))
                by_handle: dict[Any, tuple[int, str]] = {}
                for wid, (proc, conn) in self.procs.items():
                    by_handle[conn] = (wid, "conn")
                    by_handle[proc.sentinel] = (wid, "dead")
                for handle in wait(list(by_handle)):
                    wid, kind = by_handle[handle]
                    if wid in self.procs:
                        self._receive(wid) if kind == "conn" else self._lost(wid)
            out = [self.results[i] for i in range(len(self.shards))]
        except BaseException:  # Ctrl-C or a task's error: nothing more to wait for, stop the workers now
            self._close(wait_s=0.0)
            raise
        self._close()
        return out

    def _receive(self, wid: int) -> None:
        try:
            msg = self.procs[wid][1].recv()
        except (EOFError, OSError):  # the process died while it wrote
            self._lost(wid)
            return
        self._accept(wid, msg)

    def _accept(self, wid: int, msg: tuple[int, bool, Any]) -> None:
        index, ok, payload = msg
        if not ok:
            raise RuntimeError(f"seeds {self.shards[index][0]}..{self.shards[index][-1]}: the task failed in "
                               f"a worker process:\n{payload}")
        del self.busy[wid]
        self.results[index] = payload
        self.advance(payload)

    def _lost(self, wid: int) -> None:
        proc, conn = self.procs.pop(wid)
        try:
            while wid in self.busy and conn.poll():  # a shard it sent before it died is complete: kept
                self._accept(wid, conn.recv())
        except (EOFError, OSError):
            pass
        proc.join(timeout=5)
        conn.close()
        self.stats.lost_workers += 1
        index = self.busy.pop(wid, None)
        if index is not None:
            _retry(self.shards[index], self.attempts[index], self.retries, self.stats,
                   f"worker process {proc.pid} exited with code {proc.exitcode}")
            self.pending.appendleft(index)
        self._start()

    def _close(self, wait_s: float = 5.0) -> None:
        """Tell idle workers to stop and wait ``wait_s`` for them, then kill the rest (``wait_s`` 0: kill
        them at once, e.g. on Ctrl-C, where a worker may be in the middle of a shard)."""
        if wait_s > 0:
            for _proc, conn in self.procs.values():
                try:
                    conn.send(None)
                except OSError:
                    pass
        deadline = time.monotonic() + wait_s
        for proc, _conn in self.procs.values():
            proc.join(timeout=max(0.0, deadline - time.monotonic()))
        for proc, conn in self.procs.values():
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5)
            conn.close()
        self.procs.clear()


def _retry(seeds: list[int], attempts: int, retries: int, stats: RunStats, why: str) -> None:
    """Count a lost shard as retried, or end the run when it has been lost too often."""
    if attempts > retries:
        raise RuntimeError(f"seeds {seeds[0]}..{seeds[-1]}: the worker died {attempts} times ({why}); "
                           f"gave up after {retries} retries")
    stats.retried_shards += 1
    stats.retried_episodes += len(seeds)


# ---------------------------------------------------------------------------- Ray
_RAY_STATE: dict[str, Any] = {"token": None, "task": None}


def _ray_shard(token: str, task: SeedTask, seeds: list[int]) -> list[Any]:
    """A Ray task: the shard's results; the worker process sets the run's task up once (``token``)."""
    if _RAY_STATE["token"] != token:
        task.setup()
        _RAY_STATE.update(token=token, task=task)
    return [_RAY_STATE["task"].run(s) for s in seeds]


def ray_connect(backend: Backend) -> bool:
    """Start a local Ray with ``backend.workers`` CPUs, or connect to ``backend.address``; ``True`` when
    this call started (or connected) Ray and the caller should ``ray.shutdown()`` it."""
    import ray  # the ray extra: only the ray backend needs it

    if ray.is_initialized():
        return False
    if backend.address not in (None, "auto"):
        check_reachable(backend.address)
    try:
        if backend.address is None:
            ray.init(num_cpus=backend.workers or os.cpu_count() or 1, include_dashboard=False,
                     logging_level="WARNING")
        else:
            ray.init(address=backend.address, logging_level="WARNING")
    except (ConnectionError, TimeoutError) as exc:
        raise RuntimeError(f"cannot reach the Ray cluster at {backend.address!r}: {exc}") from exc
    return True


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A TCP connection to the head's ``HOST:PORT`` opens, or a clear error: ``ray.init`` itself retries an
    unreachable address for minutes and ignores SIGTERM while it does (measured with 127.0.0.1:1)."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise RuntimeError(f"cannot reach the Ray cluster at {address!r}: {exc.strerror or exc} (is "
                           "`ray start --head` running there, and is the port open?)") from None


def _run_ray(task: SeedTask, seeds: list[int], backend: Backend, size: int | None, retries: int,
             advance: Callable[[list[Any]], None]) -> tuple[list[list[Any]], RunStats]:
    import ray  # the ray extra: only the ray backend needs it
    from ray.exceptions import (  # the ray extra
        NodeDiedError,
        ObjectLostError,
        OutOfMemoryError,
        RayTaskError,
        WorkerCrashedError,
    )

    lost_worker = (WorkerCrashedError, NodeDiedError, OutOfMemoryError, ObjectLostError)
    t0 = time.perf_counter()
    started = ray_connect(backend)
    try:
        workers = backend.workers or int(ray.cluster_resources().get("CPU", 1))
        startup = time.perf_counter() - t0
        shards = shard(seeds, workers, size)
        stats = RunStats("ray", workers, len(shards), len(shards[0]) if shards else 0, startup_s=startup)
        # Ray's own retries are off: the driver retries a lost shard itself, so that it can count it
        remote = ray.remote(_ray_shard).options(num_cpus=1, max_retries=0)
        token, task_ref = uuid.uuid4().hex, ray.put(task)
        pending = deque(range(len(shards)))
        attempts = [0] * len(shards)
        in_flight: dict[Any, int] = {}
        results: dict[int, list[Any]] = {}
        while len(results) < len(shards):
            while pending and len(in_flight) < workers * SETTINGS["in_flight_per_worker"]:
                index = pending.popleft()
                attempts[index] += 1
                in_flight[remote.remote(token, task_ref, shards[index])] = index
            (ref,), _ = ray.wait(list(in_flight), num_returns=1)
            index = in_flight.pop(ref)
            try:
                results[index] = ray.get(ref)
            except lost_worker as exc:
                stats.lost_workers += 1
                _retry(shards[index], attempts[index], retries, stats, type(exc).__name__)
                pending.appendleft(index)
                continue
            except RayTaskError as exc:
                raise RuntimeError(f"seeds {shards[index][0]}..{shards[index][-1]}: the task failed in a Ray "
                                   f"worker:\n{exc}") from None
            advance(results[index])
        return [results[i] for i in range(len(shards))], stats
    finally:
        if started:
            ray.shutdown()
