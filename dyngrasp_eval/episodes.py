"""Seeded episodes of a policy in a dyngrasp environment, and their statistics.

A policy here is anything with ``reset(obs, info)`` and ``act(obs, info) -> action``
(:class:`~dyngrasp_eval.policy.Policy`). Episode ``i`` of a run with seed ``s`` resets the env with
``seed = s + i`` (:func:`~dyngrasp_eval.seeds.episode_seeds`), so a run is reproducible and two runs with
different seeds share no episode. Success rates come with a Wilson 95 % confidence interval
(:func:`wilson_interval`, the one every report uses).
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from scipy.stats import binomtest

from dyngrasp_env.vocabulary import FAILURES
from dyngrasp_eval.policy import Policy, SeededPolicy


@dataclass
class EpisodeResult:
    """Outcome and catch quality of one episode (from the env's final ``info``)."""

    seed: int
    success: bool
    failure: str
    steps: int
    episode_return: float
    landed: bool
    landing_spin: float | None
    peak_contact_force: float
    duration_s: float
    act_latency_s: list[float] = field(default_factory=list, repr=False)


@dataclass
class RolloutSummary:
    """Statistics of a run of episodes (what ``dyngrasp rollout --json`` prints)."""

    env_id: str
    policy: str
    randomization: str
    seed: int
    episodes: int
    successes: int
    success_rate: float
    success_ci95: tuple[float, float]
    failures: dict[str, int]
    landing_spin_median: float | None
    landing_spin_p90: float | None
    peak_force_median: float | None
    peak_force_p90: float | None
    mean_return: float
    latency_median_ms: float | None
    latency_p99_ms: float | None
    latency_max_ms: float | None
    control_period_ms: float
    wall_time_s: float
    replans: dict[str, Any] | None = None
    """Re-planning expert only (:mod:`expert.replan`): re-solves launched, adopted, not converged, late
    (slower than their latency), solve time median/p99/max (ms), latency (ms)."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def table(self) -> str:
        lo, hi = self.success_ci95
        lines = [
            f"{self.env_id}  policy={self.policy}  randomization={self.randomization}  "
            f"episodes={self.episodes} (seeds {self.seed}..{self.seed + self.episodes - 1})",
            f"  success        {self.successes}/{self.episodes} = {100 * self.success_rate:.1f} % "
            f"(95 % CI {100 * lo:.1f}–{100 * hi:.1f} %)",
            "  failures       " + (", ".join(f"{k} {v}" for k, v in self.failures.items()) or "none"),
            f"  landing spin   median {_fmt(self.landing_spin_median)}  "
            f"p90 {_fmt(self.landing_spin_p90)} rad/s",
            f"  peak force     median {_fmt(self.peak_force_median)}  p90 {_fmt(self.peak_force_p90)} N",
        ]
        if self.latency_median_ms is not None:
            lines.append(
                f"  act latency    median {self.latency_median_ms:.2f}  p99 {self.latency_p99_ms:.2f}  "
                f"max {self.latency_max_ms:.2f} ms (control period {self.control_period_ms:.0f} ms)"
            )
        if self.replans is not None:
            r = self.replans
            lines.append(
                f"  re-plans       {r['launched']} launched, {r['adopted']} adopted, "
                f"{r['not_converged']} not converged, {r['late']} slower than their "
                f"{r['latency_ms']:.0f} ms latency; solve median {_fmt(r['solve_median_ms'])} "
                f"p99 {_fmt(r['solve_p99_ms'])} ms"
            )
        lines.append(f"  wall time      {self.wall_time_s:.1f} s")
        return "\n".join(lines)


def _fmt(v: float | None) -> str:
    return "—" if v is None else f"{v:.2f}"


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate (scipy's ``binomtest``)."""
    if n == 0:
        return (0.0, 1.0)
    ci = binomtest(successes, n).proportion_ci(confidence_level=0.95, method="wilson")
    return (float(ci.low), float(ci.high))


def run_episode(
    env: gym.Env,
    policy: Policy,
    seed: int,
    record: Callable[[np.ndarray, np.ndarray, float, bool, bool, dict], None] | None = None,
    on_reset: Callable[[np.ndarray, dict], None] | None = None,
    render: Callable[[], None] | None = None,
) -> EpisodeResult:
    """One episode with ``reset(seed=seed)``; ``record`` sees every transition, ``render`` every step."""
    if isinstance(policy, SeededPolicy):
        policy.seed(seed)
    obs, info = env.reset(seed=seed)
    if on_reset is not None:
        on_reset(obs, info)
    policy.reset(obs, info)
    if render is not None:
        render()
    ret, steps, latency = 0.0, 0, []
    terminated = truncated = False
    while not (terminated or truncated):
        t0 = time.perf_counter()
        action = policy.act(obs, info)
        # a re-planning expert may wait for its worker thread where simulation outruns real time: not
        # part of the control step (expert.replan)
        latency.append(time.perf_counter() - t0 - getattr(policy, "last_replan_wait_s", 0.0))
        obs, reward, terminated, truncated, info = env.step(action)
        ret += float(reward)
        steps += 1
        if record is not None:
            record(obs, action, reward, terminated, truncated, info)
        if render is not None:
            render()
    return EpisodeResult(
        seed=seed,
        success=bool(info["is_success"]),
        failure=FAILURES[int(info["failure"])],
        steps=steps,
        episode_return=ret,
        landed=bool(info["landed"]),
        landing_spin=float(info["landing_spin"]) if info["landed"] else None,
        peak_contact_force=float(info["peak_contact_force"]),
        duration_s=float(info["time"]),
        act_latency_s=latency,
    )


def summarize(results: list[EpisodeResult], env_id: str, policy: str, randomization: str, seed: int,
              control_period_s: float, wall_time_s: float) -> RolloutSummary:
    """Success rate with its interval, failure modes counted, catch quality and latency percentiles."""
    n = len(results)
    k = sum(r.success for r in results)
    spins = [r.landing_spin for r in results if r.landing_spin is not None]
    forces = [r.peak_contact_force for r in results if r.landed]
    lat = np.concatenate([r.act_latency_s for r in results]) * 1e3 if results else np.zeros(0)

    def pct(v, q):
        return float(np.percentile(v, q)) if len(v) else None

    fails = Counter(r.failure for r in results if not r.success)
    return RolloutSummary(
        env_id=env_id, policy=policy, randomization=randomization, seed=seed, episodes=n, successes=k,
        success_rate=k / n if n else math.nan, success_ci95=wilson_interval(k, n),
        failures={name: fails[name] for name in FAILURES if fails[name]},
        landing_spin_median=pct(spins, 50), landing_spin_p90=pct(spins, 90),
        peak_force_median=pct(forces, 50), peak_force_p90=pct(forces, 90),
        mean_return=float(np.mean([r.episode_return for r in results])) if n else math.nan,
        latency_median_ms=pct(lat, 50), latency_p99_ms=pct(lat, 99),
        latency_max_ms=float(lat.max()) if len(lat) else None,
        control_period_ms=1e3 * control_period_s, wall_time_s=wall_time_s,
    )


def record_episode(env: gym.Env, policy: Any, seed: int) -> tuple[dict[str, Any], EpisodeResult]:
    """One episode and its transitions, as the arrays of a Minari ``EpisodeBuffer``."""
    obs_l: list[np.ndarray] = []
    act_l: list[np.ndarray] = []
    rew_l: list[float] = []
    term_l: list[bool] = []
    trunc_l: list[bool] = []
    infos: dict[str, list] = {}

    def on_reset(obs, info):
        obs_l.append(obs)
        for k, v in info.items():
            infos[k] = [v]

    def record(obs, action, reward, terminated, truncated, info):
        obs_l.append(obs)
        act_l.append(np.asarray(action, dtype=env.action_space.dtype))
        rew_l.append(float(reward))
        term_l.append(bool(terminated))
        trunc_l.append(bool(truncated))
        for k, v in info.items():
            infos[k].append(v)

    result = run_episode(env, policy, seed, record=record, on_reset=on_reset)
    episode = {
        "seed": seed,
        "observations": np.asarray(obs_l),
        "actions": np.asarray(act_l),
        "rewards": rew_l,
        "terminations": term_l,
        "truncations": trunc_l,
        "infos": {k: np.asarray(v) for k, v in infos.items()},
    }
    return episode, result
