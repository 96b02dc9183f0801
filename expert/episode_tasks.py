"""Seeded episodes of a named policy as a task of :mod:`dyngrasp_eval.parallel`: what ``dyngrasp rollout`` and
``dyngrasp demos`` hand their workers.

A worker builds the env and the policy once (:meth:`PolicyEpisodes.setup`: the expert plans once per
process) and runs episodes by seed; with ``record`` it also returns the episode's transitions for a
Minari dataset. Everything an episode does follows from its seed (:func:`dyngrasp_eval.episodes.run_episode`
seeds a stochastic policy per episode), so the results do not depend on which worker ran it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

import dyngrasp_env  # noqa: F401 - registers the ids
from dyngrasp_eval.episodes import EpisodeResult, RolloutSummary, record_episode, run_episode, summarize
from dyngrasp_eval.parallel import Backend, RunStats, run_seeds
from dyngrasp_eval.seeds import episode_seeds
from expert.policies import make_policy


@dataclass
class PolicyEpisodes:
    """Episodes of ``policy`` (a name of :data:`expert.policies.POLICIES`) in ``env_id``."""

    env_id: str
    policy: str
    randomization: Any = "none"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    record: bool = False
    """Also return the transitions (observations, actions, rewards, flags, infos) of each episode."""

    def __getstate__(self) -> dict[str, Any]:  # what travels to a worker: the settings, not a live env
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_")}

    def setup(self) -> None:
        self._env = gym.make(self.env_id, randomization=self.randomization, **self.env_kwargs)
        self._policy = make_policy(self.policy, self._env, **self.policy_kwargs)

    def run(self, seed: int) -> tuple[dict[str, Any] | None, EpisodeResult]:
        if not self.record:
            return None, run_episode(self._env, self._policy, seed)
        return record_episode(self._env, self._policy, seed)

    @property
    def control_period_s(self) -> float:
        return float(self._env.unwrapped.dt) if hasattr(self, "_env") else _control_period(self.env_id)


def _control_period(env_id: str) -> float:
    env = gym.make(env_id)
    try:
        return float(env.unwrapped.dt)
    finally:
        env.close()


def evaluate_on(
    task: PolicyEpisodes,
    episodes: int,
    seed: int = 0,
    backend: Backend | None = None,
    progress: bool = True,
) -> tuple[RolloutSummary, list[EpisodeResult], RunStats]:
    """:func:`expert.rollout.evaluate` on ``backend``'s workers: the same episodes (seeds ``seed`` ..
    ``seed + episodes − 1``), the same summary; also the run's :class:`~dyngrasp_eval.parallel.RunStats`."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    out, stats = run_seeds(task, episode_seeds(seed, episodes), backend, progress=progress,
                           desc=f"{task.env_id} {task.policy}",
                           postfix=lambda done: {"success": f"{sum(r.success for _, r in done)}/{len(done)}"})
    results = [r for _, r in out]
    summary = summarize(results, task.env_id, task.policy, str(task.randomization), seed,
                        task.control_period_s, stats.wall_s)
    return summary, results, stats
