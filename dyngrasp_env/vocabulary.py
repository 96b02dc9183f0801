"""The words every layer shares: the task's phases, an episode's outcome, a plan's status, gravity and the
angle wrap.

The environments are the lowest layer (``dyngrasp_env`` ← ``expert`` ← ``training``), so what the env
reports (``info["phase"]``, ``info["failure"]``) and what the model, the planner and the expert reason
about are named here once (docs/architecture.md, "The vocabulary").
"""

from __future__ import annotations

import enum
import math
from typing import TypeVar

import numpy as np


class Phase(enum.IntEnum):
    """The four phases of Table I, in order (``info["phase"]``, the plan's knots, the OCP's stages).

    The env detects them from contacts (:meth:`~dyngrasp_env.envs.base.DynGraspEnv._update_phase`); the
    task names the last one ``catch`` or ``grasp`` (:attr:`~dyngrasp_env.tasks.TaskSpec.phases`), here
    :attr:`HOLD`. Integer-valued: ``Phase(info["phase"])`` and ``phase >= Phase.ROLL`` work on stored data.
    """

    APPROACH = 0
    """The palm moves to the strike; the object stands on the table."""
    COLLIDE = 1
    """From the first palm–object contact for the task's collide duration."""
    ROLL = 2
    """The object rolls (or flies) onto the palm."""
    HOLD = 3
    """Landed: the palm catches or grasps it and holds it."""


class Failure(enum.IntEnum):
    """Why an episode ended badly (``info["failure"]``; :attr:`NONE` while nothing went wrong)."""

    NONE = 0
    HARD_LANDING = 1
    FELL_ON_TABLE = 2
    FELL_OFF_PALM = 3
    PALM_HIT_TABLE = 4
    TIMEOUT = 5
    OBJECT_LOST = 6

    @property
    def label(self) -> str:
        """The name reports and summaries use (``"hard_landing"``)."""
        return self.name.lower()


class PlanStatus(str, enum.Enum):
    """How a plan ended (:attr:`expert.plan.PlanResult.status`); equal to its value, ``PlanStatus.CONVERGED ==
    "converged"``, and printed as it."""

    CONVERGED = "converged"
    """Solved, every constraint within :data:`expert.plan.FEAS_TOL`: the plan's trajectory is usable."""
    INFEASIBLE = "infeasible"
    """A boundary condition or constraint cannot be met (``violated_constraint`` says which)."""
    NOT_CONVERGED = "not_converged"
    """The solver stopped early."""

    def __str__(self) -> str:
        return self.value


FAILURES: tuple[str, ...] = tuple(f.label for f in Failure)
""":class:`Failure` labels by code: ``FAILURES[info["failure"]]``."""

GRAVITY = 9.81
"""Gravity (m/s²), the scene's (``assets/scene.xml``) and the model's."""

A = TypeVar("A", float, np.ndarray)


def wrap_angle(a: A) -> A:
    """Wrap an angle (a float or an array of them) to [-π, π)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
