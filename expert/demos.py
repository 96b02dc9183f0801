"""Demonstration datasets: seeded episodes of a policy written as a Minari dataset (``dyngrasp demos``).

Episodes run on the workers of a :mod:`dyngrasp_eval.parallel` backend — local processes or Ray, each
building its env and policy once — and come back to the driver in seed order, so the dataset is the same
whatever the backend or the number of workers. The driver alone writes the dataset, once, with the
evaluation layer's writer (:func:`dyngrasp_eval.datasets.write_dataset`: a temporary root moved into
place when complete); before it runs, the temporary folders of killed writers under the same datasets
root are removed (:func:`~dyngrasp_eval.datasets.remove_stale_tmp`, reported). Failed episodes are kept
or, with ``only_success``, dropped — and counted either way.
"""

from __future__ import annotations

import json
import subprocess
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import dyngrasp_env  # noqa: F401 - registers the ids
from dyngrasp_eval.datasets import (  # noqa: F401 - the dataset layer, re-exported for the expert's users
    DatasetExistsError,
    check_dataset_id,
    datasets_root,
    episode_differences,
    remove_stale_tmp,
    write_dataset,
)
from dyngrasp_eval.datasets import load_dataset as load_demos  # noqa: F401 - dyngrasp demos' name
from dyngrasp_eval.episodes import run_episode
from dyngrasp_eval.parallel import Backend, run_seeds
from dyngrasp_eval.seeds import REFERENCE_SEED_OFFSET, episode_seeds
from expert.episode_tasks import PolicyEpisodes
from expert.policies import make_policy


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
    returns = [run_episode(env, policy, s).episode_return
               for s in episode_seeds(seed + REFERENCE_SEED_OFFSET, episodes)]
    env.close()
    return float(np.mean(returns))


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

    ``backend`` runs them (:class:`dyngrasp_eval.parallel.Backend`; default: ``workers`` local processes); the
    dataset is the same whatever it is."""
    from minari.data_collector import EpisodeBuffer  # the demos extra (h5py and its stack), only here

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

    collected, stats = run_seeds(task, episode_seeds(seed, episodes), backend, progress=progress,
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
    try:
        write_dataset(
            dataset_id, buffers, env, overwrite=overwrite, eval_env=env.spec,
            algorithm_name=f"dyngrasp {policy}" + (" (FT-CDDP)" if policy == "expert" else ""),
            author=author, author_email=author_email, code_permalink=code_permalink,
            ref_min_score=ref_min, ref_max_score=float(np.mean(kept_returns)),
            description=description, requirements=["dyngrasp"],
        )
    finally:
        env.close()
    wall = time.perf_counter() - t0
    return DemoReport(
        dataset_id=dataset_id, path=str(final), env_id=env_id, policy=policy, randomization=randomization,
        seed=seed, episodes_run=n_run, episodes_kept=len(buffers), successes=n_success,
        dropped_failures=n_dropped, transitions=n_transitions, workers=stats.workers, wall_time_s=wall,
        episodes_per_s=n_run / wall, stale_removed=[str(p) for p in stale], backend=backend.name,
        retried_episodes=stats.retried_episodes, startup_s=stats.startup_s,
    )
