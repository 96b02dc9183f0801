"""Policies by name, for the CLI and for worker processes (which rebuild them from a name)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from expert.baselines import RandomPolicy, SlideUnderPolicy


def _expert(env: gym.Env, **kwargs: Any):
    from expert.policy import ExpertPolicy

    return ExpertPolicy(env, **kwargs)


def _open_loop(env: gym.Env, **kwargs: Any):
    from expert.policy import ExpertPolicy

    return ExpertPolicy(env, feedback=False, replan=False, **kwargs)


POLICIES = {
    "expert": _expert,
    "open-loop": _open_loop,
    "slide-under": lambda env, **kw: SlideUnderPolicy(env, **kw),
    "random": lambda env, **kw: RandomPolicy(env, **kw),
}
"""``expert``: the plan's approach tracked, then the feedback laws of the contact phases
(:class:`expert.policy.ExpertPolicy`; ``replan=True`` re-plans the approach in a receding horizon);
``open-loop``: the same plan replayed without feedback or re-planning; ``slide-under``: the naive strike;
``random``."""


def make_policy(name: str, env: gym.Env, **kwargs: Any):
    """Build the policy called ``name`` for ``env``."""
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; valid policies: {', '.join(POLICIES)}")
    return POLICIES[name](env, **kwargs)
