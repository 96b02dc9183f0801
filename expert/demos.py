"""Demonstration datasets: seeded episodes of a policy written as a Minari dataset.

Episodes run on the workers of an :mod:`expert.parallel` backend — local processes or Ray, each building
its env and policy once — and come back to the driver in seed order, so the dataset is the same whatever
the backend or the number of workers. The driver alone writes the dataset, once, with
``minari.create_dataset_from_buffers`` from ``EpisodeBuffer`` objects — Minari's documented path that
needs no jax (its ``DataCollector`` pulls ``minari[create]``, ≈0.5 GB).
The dataset is written under a temporary root and moved into place only when complete, so an
interrupted run leaves nothing under the final id. The temporary root holds its writer's pid: a writer
killed (SIGKILL, power loss) before it could clean up leaves a ``.tmp-*`` folder, which the next
:func:`generate_demos` under the same datasets root removes once that pid is gone (and reports).
Failed episodes are kept or, with ``only_success``, dropped — and counted either way.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import time
import uuid
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import dyngrasp_env  # noqa: F401 - registers the ids
from expert.episode_tasks import PolicyEpisodes
from expert.parallel import Backend, run_seeds
from expert.policies import make_policy
from expert.rollout import run_episode

_DATASET_ID = re.compile(r"^[A-Za-z0-9_.-]+(/[A-Za-z0-9_.-]+)*-v\d+$")


@dataclass
class DemoReport:
    """What a demonstration run did (printed by ``dyngrasp demos``)."""

    dataset_id: str
    path: str
    env_id: str
    policy: str
    randomization: str
    seed: int
    episodes_run: int
    episodes_kept: int
    successes: int
    dropped_failures: int
    transitions: int
    workers: int
    wall_time_s: float
    episodes_per_s: float
    backend: str = "local"
    retried_episodes: int = 0
    """Episodes run again because the worker that held them died (each counted once in the dataset)."""
    startup_s: float = 0.0
    """Of ``wall_time_s``: starting the backend (a local Ray) or connecting to a cluster."""
    stale_removed: list[str] | None = None
    """Temporary folders of killed writers that this run removed (:func:`remove_stale_tmp`)."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def datasets_root() -> Path:
    """Minari's datasets root (``MINARI_DATASETS_PATH`` or ``~/.minari/datasets``)."""
    return Path(os.environ.get("MINARI_DATASETS_PATH", Path.home() / ".minari" / "datasets"))


def check_dataset_id(dataset_id: str) -> None:
    if not _DATASET_ID.match(dataset_id):
        raise ValueError(
            f"invalid dataset id {dataset_id!r}: expected (namespace/)name-vN, "
            "e.g. dyngrasp/catch-low/expert-v0"
        )


# ---------------------------------------------------------------------------- temporary roots
TMP_PREFIX = ".tmp-"
WRITER_FILE = "writer.pid"


def _new_tmp_root(root: Path) -> Path:
    """A fresh temporary datasets root under ``root``, holding this writer's pid and host."""
    tmp = root / f"{TMP_PREFIX}{uuid.uuid4().hex}"
    tmp.mkdir(parents=True)
    (tmp / WRITER_FILE).write_text(f"{os.getpid()} {socket.gethostname()}\n")
    return tmp


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, another user's
        return True
    return True


def remove_stale_tmp(root: Path) -> tuple[list[Path], list[Path]]:
    """Remove the temporary folders under ``root`` whose writer (pid on this host) is gone.

    Returns ``(removed, unknown)``: ``unknown`` are folders whose writer cannot be told (no pid file: an
    older version's, or another host's on a shared disk); they are left in place and warned about."""
    removed, unknown = [], []
    if not root.is_dir():
        return removed, unknown
    for d in sorted(root.glob(f"{TMP_PREFIX}*")):
        if not d.is_dir():
            continue
        try:
            pid_text, host = (d / WRITER_FILE).read_text().split()
            pid = int(pid_text)
        except (OSError, ValueError):
            unknown.append(d)
            continue
        if host != socket.gethostname():
            unknown.append(d)
        elif not _pid_alive(pid):
            shutil.rmtree(d, ignore_errors=True)
            removed.append(d)
    if unknown:
        warnings.warn(f"temporary dataset folders of unknown writers left in place (remove them by hand if "
                      f"no dataset is being written): {', '.join(map(str, unknown))}", stacklevel=2)
    return removed, unknown


# ---------------------------------------------------------------------------- dataset
def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                             text=True, timeout=5, check=True)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _reference_min_score(env_id: str, randomization: str, env_kwargs: dict[str, Any], seed: int,
                         episodes: int) -> float:
    """Mean return of a uniform random policy on held-out seeds (Minari's ``ref_min_score``)."""
    env = gym.make(env_id, randomization=randomization, **env_kwargs)
    policy = make_policy("random", env, seed=seed)
    returns = [run_episode(env, policy, seed + 10_000_000 + i).episode_return for i in range(episodes)]
    env.close()
    return float(np.mean(returns))


class DatasetExistsError(FileExistsError):
    """The dataset id is taken; ``overwrite=True`` (``dyngrasp demos --overwrite``) replaces it."""

    def __init__(self, dataset_id: str, path: Path, how: str = "pass overwrite=True") -> None:
        super().__init__(f"dataset {dataset_id!r} already exists at {path}; {how} to replace it")
        self.dataset_id, self.path = dataset_id, path

    def for_cli(self, flag: str = "--overwrite") -> DatasetExistsError:
        """The same error in a command line's words."""
        return DatasetExistsError(self.dataset_id, self.path, f"add {flag}")


def generate_demos(
    env_id: str,
    episodes: int,
    dataset_id: str,
    seed: int = 0,
    randomization: str = "none",
    workers: int = 1,
    only_success: bool = False,
    policy: str = "expert",
    policy_kwargs: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    overwrite: bool = False,
    ref_min_episodes: int = 10,
    code_permalink: str | None = None,
    author: str = "dyngrasp",
    author_email: str = "dyngrasp@users.noreply.github.com",
    progress: bool = True,
    backend: Backend | None = None,
) -> DemoReport:
    """Run ``episodes`` episodes (seeds ``seed … seed + episodes − 1``) and write them as a Minari dataset.

    ``backend`` runs them (:class:`expert.parallel.Backend`; default: ``workers`` local processes); the
    dataset is the same whatever it is."""
    import minari  # the demos extra (h5py and its stack): only when a dataset is written or read
    from minari.data_collector import EpisodeBuffer

    check_dataset_id(dataset_id)
    if episodes < 1 or workers < 1:
        raise ValueError(f"episodes and workers must be >= 1, got episodes={episodes}, workers={workers}")
    backend = backend or Backend("local", workers)
    env_kwargs = dict(env_kwargs or {})
    policy_kwargs = dict(policy_kwargs or {})
    root = datasets_root()
    final = root / dataset_id
    if final.exists() and not overwrite:
        raise DatasetExistsError(dataset_id, final)
    stale, _ = remove_stale_tmp(root)

    t0 = time.perf_counter()
    task = PolicyEpisodes(env_id, policy, randomization, env_kwargs, policy_kwargs, record=True)

    def postfix(done: list) -> dict[str, Any]:
        ok = sum(r.success for _, r in done)
        return {"success": f"{ok}/{len(done)}", "kept": len(done) if not only_success else ok}

    collected, stats = run_seeds(task, range(seed, seed + episodes), backend, progress=progress,
                                 desc=f"demos {dataset_id}", postfix=postfix)
    buffers: list[EpisodeBuffer] = []
    kept_returns: list[float] = []
    n_run = n_success = n_dropped = n_transitions = 0
    for episode, result in collected:
        n_run += 1
        n_success += result.success
        if only_success and not result.success:
            n_dropped += 1
        else:
            buffers.append(EpisodeBuffer(id=len(buffers), seed=episode["seed"], **{
                k: episode[k] for k in ("observations", "actions", "rewards", "terminations", "truncations",
                                        "infos")}))
            kept_returns.append(result.episode_return)
            n_transitions += len(episode["rewards"])
    if not buffers:
        raise RuntimeError(
            f"no episode to write: {n_run} run, {n_success} successful, {n_dropped} dropped (only_success)"
        )

    ref_min = _reference_min_score(env_id, randomization, env_kwargs, seed, ref_min_episodes)
    commit = _git_commit()
    description = (
        f"{policy} policy on {env_id} (randomization={randomization!r}, "
        f"env kwargs {json.dumps(env_kwargs)}), seeds {seed}..{seed + episodes - 1}; "
        f"{n_success}/{n_run} episodes successful (env info['is_success']: "
        f"soft catch held); {'failed episodes dropped' if only_success else 'failed episodes kept'} "
        f"({len(buffers)} kept). Generated by dyngrasp{f' at commit {commit}' if commit else ''}."
    )
    env = gym.make(env_id, randomization=randomization, **env_kwargs)
    tmp_root = _new_tmp_root(root)
    old = os.environ.get("MINARI_DATASETS_PATH")
    try:
        os.environ["MINARI_DATASETS_PATH"] = str(tmp_root)
        minari.create_dataset_from_buffers(
            dataset_id=dataset_id, buffer=buffers, env=env, eval_env=env.spec,
            algorithm_name=f"dyngrasp {policy}" + (" (FT-CDDP)" if policy == "expert" else ""),
            author=author, author_email=author_email, code_permalink=code_permalink,
            ref_min_score=ref_min, ref_max_score=float(np.mean(kept_returns)),
            description=description, requirements=["dyngrasp"],
        )
        if final.exists():
            shutil.rmtree(final)
        _move_into_place(tmp_root, root, dataset_id)
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old
        shutil.rmtree(tmp_root, ignore_errors=True)
        env.close()
    wall = time.perf_counter() - t0
    return DemoReport(
        dataset_id=dataset_id, path=str(final), env_id=env_id, policy=policy, randomization=randomization,
        seed=seed, episodes_run=n_run, episodes_kept=len(buffers), successes=n_success,
        dropped_failures=n_dropped, transitions=n_transitions, workers=stats.workers, wall_time_s=wall,
        episodes_per_s=n_run / wall, stale_removed=[str(p) for p in stale], backend=backend.name,
        retried_episodes=stats.retried_episodes, startup_s=stats.startup_s,
    )


def _move_into_place(tmp_root: Path, root: Path, dataset_id: str) -> None:
    """Move the finished dataset (and any missing namespace metadata) from ``tmp_root`` into ``root``."""
    parts = dataset_id.split("/")
    for depth in range(1, len(parts)):
        ns = Path(*parts[:depth])
        (root / ns).mkdir(parents=True, exist_ok=True)
        meta = tmp_root / ns / "namespace_metadata.json"
        if meta.exists() and not (root / ns / "namespace_metadata.json").exists():
            shutil.copy2(meta, root / ns / "namespace_metadata.json")
    os.replace(tmp_root / dataset_id, root / dataset_id)


EPISODE_FIELDS = ("observations", "actions", "rewards", "terminations", "truncations")


def episode_differences(a: Any, b: Any) -> list[str]:
    """Where two Minari datasets' episodes differ (ids, arrays and infos, bit for bit); empty if nowhere."""
    if a.total_episodes != b.total_episodes:
        return [f"{a.total_episodes} episodes against {b.total_episodes}"]
    diffs = []
    for ea, eb in zip(a.iterate_episodes(), b.iterate_episodes(), strict=True):
        arrays = [(name, getattr(ea, name), getattr(eb, name)) for name in EPISODE_FIELDS]
        if ea.infos.keys() != eb.infos.keys():
            diffs.append(f"episode {ea.id}: info keys {sorted(ea.infos)} against {sorted(eb.infos)}")
        else:
            arrays += [(f"infos[{k!r}]", ea.infos[k], eb.infos[k]) for k in ea.infos]
        if ea.id != eb.id:
            diffs.append(f"episode {ea.id} against {eb.id}")
        diffs += [f"episode {ea.id}: {name}" for name, x, y in arrays
                  if np.shape(x) != np.shape(y) or not np.array_equal(x, y)]
    return diffs


def load_demos(dataset_id: str, env_id: str | None = None):
    """``minari.load_dataset`` with clear errors for a missing or corrupt dataset, or wrong spaces."""
    import minari  # the demos extra (h5py and its stack): only when a dataset is written or read

    check_dataset_id(dataset_id)
    path = datasets_root() / dataset_id
    if not path.exists():
        local = sorted(minari.list_local_datasets()) if datasets_root().exists() else []
        raise FileNotFoundError(
            f"dataset {dataset_id!r} not found under {datasets_root()}; local datasets: {local or 'none'}"
        )
    try:
        ds = minari.load_dataset(dataset_id)
        next(ds.iterate_episodes())  # the metadata alone loads lazily: read one episode's data
    except Exception as exc:  # minari/h5py raise many types for a damaged file
        raise ValueError(f"dataset {dataset_id!r} at {path} is corrupt or unreadable: {exc}") from exc
    if env_id is not None:
        env = gym.make(env_id)
        for name in ("observation_space", "action_space"):
            if getattr(ds, name) != getattr(env, name):
                raise ValueError(
                    f"dataset {dataset_id!r} has {name} {getattr(ds, name)}, "
                    f"but {env_id} has {getattr(env, name)}"
                )
        env.close()
    return ds
