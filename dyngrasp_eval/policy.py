"""The policy protocol: what a rollout, a dataset writer and residual learning need of a controller."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """A (possibly stateful) controller in the env's own action space: the expert, a baseline, a residual
    RL policy.

    Optional hooks (their protocols below), called where a policy has them: ``seed(episode_seed)`` before
    ``reset`` (:func:`~dyngrasp_eval.episodes.run_episode`), so that a stochastic policy's episode does not
    depend on which episodes ran before it (workers, ordering); ``observe_applied_action(action)`` after every
    step (the residual wrapper and DAgger tell a stateful base the action the env actually executed: the
    expert dead-reckons its servo reference from it); ``close()`` when a run ends.
    """

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        """New episode: plan from the observed start."""
        ...

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The action for ``obs`` (the env's raw observation) and the env's ``info``."""
        ...


@runtime_checkable
class SeededPolicy(Protocol):
    """A stochastic policy: seeded per episode before ``reset`` (``isinstance(policy, SeededPolicy)``)."""

    def seed(self, episode_seed: int) -> None: ...


@runtime_checkable
class ObservesAppliedAction(Protocol):
    """A stateful base told, after every step, the action the env actually executed."""

    def observe_applied_action(self, action: np.ndarray) -> None: ...


@runtime_checkable
class ClosablePolicy(Protocol):
    """A policy holding resources (a re-planning worker) to release when its run ends."""

    def close(self) -> None: ...
