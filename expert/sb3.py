"""stable-baselines3 adapter: any dyngrasp policy (the expert, a baseline) as an SB3 ``BasePolicy``.

``SB3Policy(env, make_policy)`` keeps one policy per sub-environment of a VecEnv, resets it on
``episode_start`` and answers ``predict(obs, state, episode_start, deterministic)`` like an SB3 model,
so ``stable_baselines3.common.evaluation.evaluate_policy`` and the project's imitation code take it.
As in SB3, ``episode_start=None`` means "no episode starts now": a policy is reset on its first call
and where ``episode_start`` is true, never on every step.

SB3's ``predict`` has no ``info``: each policy is reset and acts with ``info={}``. The expert then acts on
the observation alone, with the task's nominal object where the env's ``info`` would give the episode's
true size (:data:`expert.policy.PRIVILEGED_INFO`); run it directly (``ExpertPolicy.reset(obs, info)``)
for the true one.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy

NO_INFO: dict[str, Any] = {}
"""What the wrapped policy gets as ``info`` at reset and every step: nothing (``predict`` has none)."""


class SB3Policy(BasePolicy):
    """A stateful per-episode policy behind SB3's ``BasePolicy`` interface (no trainable parameters); it
    passes the policy no ``info`` (:data:`NO_INFO`, see the module doc)."""

    def __init__(self, env: gym.Env, make_policy: Callable[[gym.Env], Any]) -> None:
        super().__init__(env.observation_space, env.action_space)
        self._env = env
        self._make = make_policy
        self._policies: list[Any] = []
        self._started: list[bool] = []

    def _ensure(self, n: int) -> None:
        while len(self._policies) < n:
            self._policies.append(self._make(self._env))
            self._started.append(False)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if batch.shape[1:] != self.observation_space.shape:
            raise ValueError(f"observation has shape {obs.shape}, expected {self.observation_space.shape} "
                             "or (n_envs, *shape)")
        self._ensure(len(batch))
        # SB3's convention: None is "not a start" (the first call of each sub-env resets it anyway)
        starts = np.zeros(len(batch), bool) if episode_start is None else np.asarray(episode_start, bool)
        if starts.shape != (len(batch),):
            raise ValueError(f"episode_start has shape {starts.shape}, expected ({len(batch)},)")
        actions = np.empty((len(batch), *self.action_space.shape), dtype=self.action_space.dtype)
        for i, o in enumerate(batch):
            if starts[i] or not self._started[i]:
                self._policies[i].reset(o, dict(NO_INFO))
                self._started[i] = True
            actions[i] = self._policies[i].act(o, dict(NO_INFO))
        return (actions[0] if single else actions), state

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        acts, _ = self.predict(observation.detach().cpu().numpy(), episode_start=None)
        return th.as_tensor(acts)
