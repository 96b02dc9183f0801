"""Env construction for training and evaluation on the seed scheme of :mod:`dyngrasp_eval.seeds`
(train, validation and test seeds, disjoint)."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import load_env_creator
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

import dyngrasp_env  # noqa: F401  (registers the ids)
from dyngrasp_eval.seeds import (  # noqa: F401 - the seed scheme, re-exported for the training modules
    TEST_SEED0,
    VALIDATION_SEED0,
    eval_test_seed,
    train_seed,
    validation_seed,
)
from training.base_policy import make_base_policy
from training.residual import ResidualActionWrapper


class EpisodeSeedWrapper(gym.Wrapper):
    """Reset every episode with ``seed_fn(episode)``, counting episodes (``episode`` is restorable);
    ``info["episode_seed"]`` names the episode's seed.

    A seed passed to ``reset`` is ignored: SB3 seeds its VecEnv with the run seed (``env.seed(seed)``
    before the first reset), which would otherwise replace the first episode's seed of the scheme.
    """

    def __init__(self, env: gym.Env, seed_fn: Callable[[int], int], episode: int = 0) -> None:
        super().__init__(env)
        self.seed_fn = seed_fn
        self.episode = episode
        self.last_seed: int | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        seed = self.seed_fn(self.episode)
        self.episode += 1
        self.last_seed = seed
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["episode_seed"] = self.last_seed
        return obs, reward, terminated, truncated, info


def check_env_kwargs(env_id: str, env_kwargs: dict[str, Any] | None, randomization: Any = "none") -> None:
    """Refuse ``gym.make`` kwargs the env does not take (naming them and listing the valid ones), and
    values its constructor rejects, by building one env: before any training env, plan or model."""
    if not env_kwargs:
        return
    creator = load_env_creator(gym.spec(env_id).entry_point)
    params = inspect.signature(creator).parameters
    managed = {"randomization": "--randomization", "render_mode": "no rendering in training",
               "task": "--env"}
    for key in env_kwargs:
        if key in managed:
            raise ValueError(f"env kwarg {key!r}: set by the run itself ({managed[key]})")
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        bad = sorted(set(env_kwargs) - set(params))
        if bad:
            valid = sorted(set(params) - set(managed) - {"self"})
            raise ValueError(f"{env_id} takes no env kwarg {', '.join(map(repr, bad))}; valid: "
                             f"{', '.join(valid)}")
    try:
        gym.make(env_id, randomization=randomization, **env_kwargs).close()
    except (TypeError, ValueError) as e:
        raise ValueError(f"env kwargs {env_kwargs} of {env_id}: {e}") from None


def make_env(
    env_id: str,
    seed_fn: Callable[[int], int],
    *,
    randomization: Any = "hard",
    residual: dict[str, Any] | None = None,
    base: str = "expert",
    base_kwargs: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    episode: int = 0,
) -> gym.Env:
    """``gym.make`` → (ResidualActionWrapper) → EpisodeSeedWrapper → Monitor (logs ``is_success``).

    ``residual`` (``{"scale": ..., "include_base_action": ..., "action_penalty": ..., "phases": ...}``)
    turns the residual wrapper on, with the base policy ``base``; ``None`` gives the plain env (from
    scratch).
    """
    env = gym.make(env_id, randomization=randomization, **(env_kwargs or {}))
    if residual is not None:
        policy = make_base_policy(base, env, **(base_kwargs or {}))
        env = ResidualActionWrapper(
            env,
            policy,
            scale=residual.get("scale", 0.3),
            include_base_action=residual.get("include_base_action", True),
            action_penalty=residual.get("action_penalty", 0.0),
            phases=residual.get("phases"),
        )
    env = EpisodeSeedWrapper(env, seed_fn, episode=episode)
    return Monitor(env, info_keywords=("is_success",))


def make_vec_env(
    env_id: str, seed_fns: list[Callable[[int], int]], episodes: list[int] | None = None, **kwargs: Any
) -> DummyVecEnv:
    """A DummyVecEnv of :func:`make_env`, one per seed function (sync: the machine has 2 cores)."""
    episodes = episodes or [0] * len(seed_fns)

    def thunk(fn: Callable[[int], int], ep: int) -> Callable[[], gym.Env]:
        return lambda: make_env(env_id, fn, episode=ep, **kwargs)

    return DummyVecEnv([thunk(fn, ep) for fn, ep in zip(seed_fns, episodes, strict=True)])


def train_seed_fns(run_seed: int, n_envs: int) -> list[Callable[[int], int]]:
    return [lambda k, j=j: train_seed(run_seed, j, k) for j in range(n_envs)]


def find_wrapper(env: gym.Env, cls: type) -> Any:
    """The first wrapper of type ``cls`` in ``env``'s wrapper chain (``None`` if absent)."""
    e: Any = env
    while e is not None:
        if isinstance(e, cls):
            return e
        e = getattr(e, "env", None)
    return None


def inner_envs(venv: VecEnv) -> list[gym.Env]:
    """The gym envs inside a (VecNormalize-wrapped) DummyVecEnv."""
    while isinstance(venv, VecNormalize) or not hasattr(venv, "envs"):
        venv = venv.venv
    return list(venv.envs)


def episode_counters(venv: VecEnv) -> list[int]:
    return [find_wrapper(e, EpisodeSeedWrapper).episode for e in inner_envs(venv)]


def set_episode_counters(venv: VecEnv, counters: list[int]) -> None:
    for e, k in zip(inner_envs(venv), counters, strict=True):
        find_wrapper(e, EpisodeSeedWrapper).episode = int(k)
