"""The residual formulation (Silver et al. 2018, *Residual Policy Learning*; Johannink et al. 2019,
*Residual Reinforcement Learning for Robot Control*)::

    a = clip(a_base(obs) + scale · a_residual(obs'),  env.action_space)
    obs' = [obs, a_base(obs)]            (include_base_action=True, the default)  or  obs
    r' = r − action_penalty · |a_residual|²                   (action_penalty = 0, the default)
    a_residual ≡ 0 outside ``phases``; obs' += [gate]         (phases = None, the default: always on)

:class:`ResidualActionWrapper` runs the base policy inside the env: the learner sees obs' and acts in a
residual space ``Box(-1, 1)`` of the env's action shape; the wrapper adds the base action it computed
from the raw observation and ``info`` of the previous step. With a residual policy whose output layer
is zero (:func:`training.algos.zero_init_action_layer`) the applied action *is* the base action, bit
for bit. Observation normalisation (VecNormalize) sits outside this wrapper, so the base policy always
sees raw observations. ``action_penalty`` > 0 is a control-effort cost on the residual (the learner's
raw action in [-1, 1]): a critic learns it exactly, so the actor leaves the base action only where the
task return pays for it (``info["residual_penalty"]`` is what was subtracted).

``phases`` (a set of the env's ``info["phase"]``, :class:`~dyngrasp_env.vocabulary.Phase` values: 0 approach,
1 collide, 2 roll, 3 catch/hold)
gates the residual: in any other phase the base action is applied unchanged, obs' ends with the gate
(1.0 on, 0.0 off) so a critic can tell inert steps apart, and no penalty is charged. Collide and roll
only, because the expert's successes do not survive action noise in the approach (a 1 mm skim over the
table) or the hold (the env's at-rest test): ``benchmarks/results/expert_noise_sensitivity.txt``,
docs/notes/2026-12-13-residual-rl-phase-gate.md.

A base policy with ``observe_applied_action(action)`` (the expert, :class:`expert.ExpertPolicy`) is told
the action actually executed after each step: its dead-reckoned servo reference then integrates the
composed action, not its own, so a residual offset is corrected by the base in the next step instead of
accumulating as a drift of the palm (the env's servos integrate the commanded velocity).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from dyngrasp_eval.policy import ObservesAppliedAction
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
        phases: list[int] | tuple[int, ...] | None = None,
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
        if phases is not None:
            phases = list(phases)
            if not phases or not all(isinstance(p, int | np.integer) and not isinstance(p, bool)
                                     for p in phases):
                raise ValueError(f"residual phases must be a non-empty list of integers, got {phases!r}")
        self.phases = None if phases is None else frozenset(int(p) for p in phases)
        self._active = True
        self.base_policy = base_policy
        self._observe_applied = (base_policy.observe_applied_action
                                 if isinstance(base_policy, ObservesAppliedAction) else None)
        self.scale = scale_a
        self.include_base_action = bool(include_base_action)
        self._low, self._high = space.low.astype(np.float64), space.high.astype(np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=space.shape, dtype=np.float32)
        obs_space = env.observation_space
        low, high = [obs_space.low], [obs_space.high]
        if self.include_base_action:
            low.append(space.low.astype(obs_space.dtype))
            high.append(space.high.astype(obs_space.dtype))
        if self.phases is not None:
            low.append(np.zeros(1, obs_space.dtype))
            high.append(np.ones(1, obs_space.dtype))
        if len(low) > 1:
            self.observation_space = gym.spaces.Box(np.concatenate(low), np.concatenate(high),
                                                    dtype=obs_space.dtype)
        self._base_action = np.zeros(space.shape, space.dtype)

    def _base(self, obs: np.ndarray, info: dict) -> np.ndarray:
        a = np.asarray(self.base_policy.act(obs, info), dtype=self.env.action_space.dtype)
        if a.shape != self.env.action_space.shape or not np.all(np.isfinite(a)):
            raise ValueError(
                f"base policy returned {a!r}; expected finite values of shape {self.env.action_space.shape}"
            )
        return a

    def _gate(self, info: dict) -> bool:
        """Is the residual applied in the phase ``info`` reports (the phase the next action acts in)?"""
        if self.phases is None:
            return True
        if "phase" not in info:
            raise KeyError("residual phases need the env's info['phase']; this env does not report it")
        return int(info["phase"]) in self.phases

    def _augment(self, obs: np.ndarray) -> np.ndarray:
        parts = [obs]
        if self.include_base_action:
            parts.append(self._base_action.astype(obs.dtype))
        if self.phases is not None:
            parts.append(np.array([float(self._active)], obs.dtype))
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    @property
    def residual_active(self) -> bool:
        """Whether the next :meth:`step` applies the residual (``phases`` gate)."""
        return self._active

    @property
    def base_action(self) -> np.ndarray:
        """The base action that the next :meth:`step` will add the residual to."""
        return self._base_action.copy()

    def compose(self, residual: np.ndarray) -> np.ndarray:
        """``clip(a_base + scale · residual)`` in the env's action dtype (the base action alone while
        the ``phases`` gate is off)."""
        r = np.asarray(residual, dtype=np.float64).reshape(self._base_action.shape)
        if not self._active:
            return self._base_action.copy()
        a = np.clip(self._base_action.astype(np.float64) + self.scale * r, self._low, self._high)
        return a.astype(self.env.action_space.dtype)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.base_policy.reset(obs, info)
        self._base_action = self._base(obs, info)
        self._active = self._gate(info)
        return self._augment(obs), info

    def step(self, action: np.ndarray):
        residual = np.asarray(action, dtype=np.float64).reshape(self._base_action.shape)
        if not np.all(np.isfinite(residual)):
            raise ValueError(f"residual action contains non-finite values: {residual}")
        residual = np.clip(residual, -1.0, 1.0)
        applied = self.compose(residual)
        base, active = self._base_action, self._active
        obs, reward, terminated, truncated, info = self.env.step(applied)
        if self._observe_applied is not None:  # a stateful base (the expert) integrates what was executed
            self._observe_applied(applied)
        penalty = self.action_penalty * float(residual @ residual) if active else 0.0
        info = dict(
            info,
            base_action=base,
            residual_action=residual.astype(np.float32),
            applied_action=applied,
            residual_penalty=penalty,
            residual_active=active,
        )
        # the base action for the next step (also on the terminal obs, for the critic's bootstrap)
        self._base_action = self._base(obs, info)
        self._active = self._gate(info)
        return self._augment(obs), float(reward) - penalty, terminated, truncated, info
