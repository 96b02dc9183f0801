"""The residual formulation (Silver et al. 2018, *Residual Policy Learning*; Johannink et al. 2019,
*Residual Reinforcement Learning for Robot Control*)::

    a = clip(a_base(obs) + scale · a_residual(obs'),  env.action_space)
    obs' = [obs, a_base(obs)]            (include_base_action=True, the default)  or  obs
    r' = r − action_penalty · |a_residual|²                   (action_penalty = 0, the default)

:class:`ResidualActionWrapper` runs the base policy inside the env: the learner sees obs' and acts in a
residual space ``Box(-1, 1)`` of the env's action shape; the wrapper adds the base action it computed
from the raw observation and ``info`` of the previous step. With a residual policy whose output layer
is zero (:func:`training.algos.zero_init_action_layer`) the applied action *is* the base action, bit
for bit. Observation normalisation (VecNormalize) sits outside this wrapper, so the base policy always
sees raw observations. ``action_penalty`` > 0 is a control-effort cost on the residual (the learner's
raw action in [-1, 1]): a critic learns it exactly, so the actor leaves the base action only where the
task return pays for it (``info["residual_penalty"]`` is what was subtracted).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from training.base_policy import BasePolicy


class ResidualActionWrapper(gym.Wrapper):
    """Add a base policy's action to the learner's scaled residual; expose the base action in obs'.

    ``info`` gains ``base_action`` (the base action applied this step), ``residual_action`` (the
    learner's raw residual), ``applied_action`` (what the env received) and ``residual_penalty``.
    """

    def __init__(
        self,
        env: gym.Env,
        base_policy: BasePolicy,
        scale: float | list[float] = 0.3,
        include_base_action: bool = True,
        action_penalty: float = 0.0,
    ) -> None:
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, gym.spaces.Box) or not isinstance(env.observation_space, gym.spaces.Box):
            raise TypeError("ResidualActionWrapper needs Box observation and action spaces")
        scale_a = np.broadcast_to(np.asarray(scale, dtype=np.float64), space.shape).copy()
        if not np.all(np.isfinite(scale_a)) or np.any(scale_a < 0):
            raise ValueError(f"residual scale must be finite and non-negative, got {scale!r}")
        if not (math.isfinite(action_penalty) and action_penalty >= 0):
            raise ValueError(
                f"residual action_penalty must be finite and non-negative, got {action_penalty!r}"
            )
        self.action_penalty = float(action_penalty)
        self.base_policy = base_policy
        self.scale = scale_a
        self.include_base_action = bool(include_base_action)
        self._low, self._high = space.low.astype(np.float64), space.high.astype(np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=space.shape, dtype=np.float32)
        obs_space = env.observation_space
        if self.include_base_action:
            self.observation_space = gym.spaces.Box(
                np.concatenate([obs_space.low, space.low.astype(obs_space.dtype)]),
                np.concatenate([obs_space.high, space.high.astype(obs_space.dtype)]),
                dtype=obs_space.dtype,
            )
        self._base_action = np.zeros(space.shape, space.dtype)

    def _base(self, obs: np.ndarray, info: dict) -> np.ndarray:
        a = np.asarray(self.base_policy.act(obs, info), dtype=self.env.action_space.dtype)
        if a.shape != self.env.action_space.shape or not np.all(np.isfinite(a)):
            raise ValueError(
                f"base policy returned {a!r}; expected finite values of shape {self.env.action_space.shape}"
            )
        return a

    def _augment(self, obs: np.ndarray) -> np.ndarray:
        if not self.include_base_action:
            return obs
        return np.concatenate([obs, self._base_action.astype(obs.dtype)])

    @property
    def base_action(self) -> np.ndarray:
        """The base action that the next :meth:`step` will add the residual to."""
        return self._base_action.copy()

    def compose(self, residual: np.ndarray) -> np.ndarray:
        """``clip(a_base + scale · residual)`` in the env's action dtype."""
        r = np.asarray(residual, dtype=np.float64).reshape(self._base_action.shape)
        a = np.clip(self._base_action.astype(np.float64) + self.scale * r, self._low, self._high)
        return a.astype(self.env.action_space.dtype)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.base_policy.reset(obs, info)
        self._base_action = self._base(obs, info)
        return self._augment(obs), info

    def step(self, action: np.ndarray):
        residual = np.asarray(action, dtype=np.float64).reshape(self._base_action.shape)
        if not np.all(np.isfinite(residual)):
            raise ValueError(f"residual action contains non-finite values: {residual}")
        residual = np.clip(residual, -1.0, 1.0)
        applied = self.compose(residual)
        base = self._base_action
        obs, reward, terminated, truncated, info = self.env.step(applied)
        penalty = self.action_penalty * float(residual @ residual)
        info = dict(
            info,
            base_action=base,
            residual_action=residual.astype(np.float32),
            applied_action=applied,
            residual_penalty=penalty,
        )
        # the base action for the next step (also on the terminal obs, for the critic's bootstrap)
        self._base_action = self._base(obs, info)
        return self._augment(obs), float(reward) - penalty, terminated, truncated, info
