"""The base-policy interface that residual learning corrects; its implementations are the expert's policy
registry (:mod:`expert.policies`: the FT-CDDP expert and the baselines of :mod:`expert.baselines`)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from dyngrasp_eval.policy import Policy
from expert.policies import make_policy, policy_names

BasePolicy = Policy
"""A (possibly stateful) controller in the env's own action space: the evaluation layer's
:class:`~dyngrasp_eval.policy.Policy` (its optional ``observe_applied_action(action)`` is what the residual
wrapper and DAgger call after every step)."""


BASE_POLICIES = tuple(policy_names(aliases=True))
"""Names :func:`make_base_policy` resolves: :data:`expert.policies.POLICIES` and their aliases."""


def make_base_policy(name: str, env: gym.Env, **kwargs: Any) -> BasePolicy:
    """Build the base policy ``name`` for ``env`` (a ``gym.make`` env of a dyngrasp id) from the expert's
    registry (:func:`expert.policies.make_policy`, ``kwargs`` passed on: ``"expert"`` takes
    :class:`~expert.policy.ExpertPolicy`'s)."""
    if name not in BASE_POLICIES:
        raise ValueError(f"unknown base policy {name!r}; valid: {', '.join(BASE_POLICIES)}")
    policy = make_policy(name, env, **kwargs)
    if not isinstance(policy, BasePolicy):
        raise TypeError(
            f"{type(policy).__name__} does not implement BasePolicy (reset(obs, info), act(obs, info))"
        )
    return policy
