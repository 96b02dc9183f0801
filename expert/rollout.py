"""Seeded runs of a policy in a dyngrasp environment: :func:`evaluate` (``dyngrasp rollout``).

The episode, its summary and the Wilson interval are the evaluation layer's
(:mod:`dyngrasp_eval.episodes`, re-exported here); this module adds the progress bar, the first episode's
video and the re-planning expert's re-solve counts.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

import dyngrasp_env  # noqa: F401 - registers the ids
from dyngrasp_env.show import write_video
from dyngrasp_eval.episodes import EpisodeResult, RolloutSummary, run_episode, summarize, wilson_interval
from dyngrasp_eval.policy import ClosablePolicy, Policy
from dyngrasp_eval.seeds import episode_seeds

__all__ = ["EpisodeResult", "Policy", "RolloutSummary", "evaluate", "replan_summary", "run_episode",
           "summarize", "wilson_interval"]


def replan_summary(replans: list, latency_s: float) -> dict[str, Any]:
    """Counts and solve-time percentiles of a re-planning expert's re-solves (:class:`~expert.replan.Replan`
    records)."""
    done = [r for r in replans if r.solve_time_s is not None]
    t = np.array([r.solve_time_s for r in done]) * 1e3
    return {
        "launched": sum(r.status != "not_launched" for r in replans), "adopted": sum(r.adopted for r in done),
        "not_converged": sum(not r.adopted for r in done), "late": sum(r.late for r in done),
        "solve_median_ms": float(np.median(t)) if len(t) else None,
        "solve_p99_ms": float(np.percentile(t, 99)) if len(t) else None,
        "solve_max_ms": float(t.max()) if len(t) else None, "latency_ms": 1e3 * latency_s,
    }


def evaluate(
    env_id: str,
    make_policy: Callable[[gym.Env], Policy],
    episodes: int,
    seed: int = 0,
    randomization: str = "none",
    env_kwargs: dict[str, Any] | None = None,
    policy_name: str = "policy",
    progress: bool = True,
    video: Path | None = None,
    video_fps: int = 25,
) -> tuple[RolloutSummary, list[EpisodeResult]]:
    """Run ``episodes`` seeded episodes with a progress bar; ``video`` renders the first one."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    env = gym.make(env_id, randomization=randomization, render_mode="rgb_array" if video else None,
                   **(env_kwargs or {}))
    policy = make_policy(env)
    results: list[EpisodeResult] = []
    t0 = time.perf_counter()
    bar = tqdm(episode_seeds(seed, episodes), desc=f"{env_id} {policy_name}", unit="ep", disable=not progress)
    try:
        for i, episode_seed in enumerate(bar):
            frames: list[np.ndarray] = []
            render = None
            if video is not None and i == 0:
                every = max(1, round(env.unwrapped.metadata["render_fps"] / video_fps))
                counter = {"k": 0}

                def render(frames=frames, counter=counter, every=every):
                    if counter["k"] % every == 0:
                        frames.append(env.render())
                    counter["k"] += 1

            res = run_episode(env, policy, episode_seed, render=render)
            results.append(res)
            if frames:
                write_video(frames, video, fps=video_fps)
            ok = sum(r.success for r in results)
            bar.set_postfix(success=f"{ok}/{len(results)}")
    finally:
        env.close()
        if isinstance(policy, ClosablePolicy):
            policy.close()
    summary = summarize(results, env_id, policy_name, randomization, seed, env.unwrapped.dt,
                        time.perf_counter() - t0)
    if getattr(policy, "replanning", False):
        summary.replans = replan_summary(policy.replans, policy.replan_latency)
    return summary, results
