"""Policies by name: the one registry that the CLI, the demos and training build policies from (worker
processes rebuild a policy from its name)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from dyngrasp_eval.policy import Policy
from expert.baselines import RandomPolicy, SlideUnderPolicy, SpinMatchPolicy, ZeroPolicy
from expert.policy import ExpertPolicy


def _expert(env: gym.Env, **kwargs: Any) -> ExpertPolicy:
    return ExpertPolicy(env, **kwargs)


def _open_loop(env: gym.Env, **kwargs: Any) -> ExpertPolicy:
    return ExpertPolicy(env, feedback=False, replan=False, **kwargs)


def _zero(env: gym.Env, **kwargs: Any) -> ZeroPolicy:
    return ZeroPolicy(env.action_space, **kwargs)


POLICIES: dict[str, Callable[..., Policy]] = {
    "expert": _expert,
    "open-loop": _open_loop,
    "slide-under": SlideUnderPolicy,
    "random": RandomPolicy,
    "spin-match": SpinMatchPolicy,
    "zero": _zero,
}
"""``expert``: the plan's approach tracked, then the feedback laws of the contact phases
(:class:`expert.policy.ExpertPolicy`; ``replan=True`` re-plans the approach in a receding horizon);
``open-loop``: the same plan replayed without feedback or re-planning; the baselines of
:mod:`expert.baselines`: ``slide-under`` (the naive strike), ``random``, ``spin-match`` (a scripted
feedback law) and ``zero``. Each factory is called as ``factory(env, **kwargs)``."""

ALIASES: dict[str, str] = {"slide_under": "slide-under", "spin_match": "spin-match"}
"""Underscore spellings accepted for the hyphenated names: training's runs (``run.json``'s ``base``),
its tests and ``benchmarks/residual_vs_baselines.py --base spin_match`` use them."""


def policy_names(aliases: bool = False) -> list[str]:
    """The registered names, optionally followed by their :data:`ALIASES`."""
    return [*POLICIES, *(ALIASES if aliases else ())]


def make_policy(name: str, env: gym.Env, **kwargs: Any) -> Policy:
    """Build the policy called ``name`` (or an alias of it) for ``env``."""
    key = ALIASES.get(name, name)
    if key not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; valid policies: {', '.join(POLICIES)}")
    return POLICIES[key](env, **kwargs)
