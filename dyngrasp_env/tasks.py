"""Table I of the paper and the bodies it names, defined once for the environment and the expert.

Conventions (shared by ``dyngrasp_env`` and ``expert``):

* The task is planar in MuJoCo's x–z plane; the paper's *y* is MuJoCo's *z*. Angles are
  counter-clockwise positive seen with x to the right and z up (hinges about −y).
* Generalised coordinates of Section VI: ``x̄ = [x_r, y_r, γ_r, γ_o]``. ``(x_r, y_r)`` is the palm
  frame's origin, which sits on the palm's *leading bottom edge* (the edge that strikes the object);
  the palm plate extends from there towards +x. ``γ_r`` is the palm's tilt, ``γ_o`` the object's
  angle: the object's long axis is its body x-axis, so ``γ_o = π/2`` is upright and ``γ_o = 0`` is
  lying flat along +x.
* World origin: on the table surface (z = 0), with the object standing so that its struck face
  (the +x face) is at ``x = IMPACT_X = −0.1``, the palm frame's x at impact in every column of
  Table I. The palm approaches from +x moving towards −x and strikes the object's bottom, so the
  object tips towards +x onto the palm (γ̇_o < 0 after impact, as in Table I).
* Table I's ``•`` (no change from the previous stage) is :data:`UNCHANGED`; ``◇`` (free terminal)
  is ``None``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

UNCHANGED = "unchanged"
"""Table I's ``•``: the boundary value equals the previous stage's."""

IMPACT_X = -0.1
"""x of the object's struck face, = Table I's x_r at the end of approach, in metres."""

PHASES_CATCH = ("approach", "collide", "roll", "catch")
PHASES_GRASP = ("approach", "collide", "roll", "grasp")

BoundaryValue = float | None | str


@dataclass(frozen=True)
class ObjectSpec:
    """A rigid object as the planar model sees it: a box in the x–z plane.

    ``length`` is along the body x-axis (vertical when upright), ``thickness`` along body z (the
    struck face's normal when upright), ``depth`` out of the plane (MuJoCo's y). The centroid is the
    geometric centre (as the paper assumes). ``friction`` is the palm–object Coulomb coefficient.
    """

    name: str
    mass: float
    length: float
    thickness: float
    depth: float
    friction: float
    note: str = ""

    @property
    def inertia(self) -> float:
        """Planar moment of inertia about the out-of-plane axis through the centroid (kg m²)."""
        return self.mass * (self.length**2 + self.thickness**2) / 12.0


@dataclass(frozen=True)
class PalmSpec:
    """The palm plate of strategy I (and the base of the strategy-II hand). Measured: docs/environments.md."""

    length: float = 0.20
    width: float = 0.08
    thickness: float = 0.01
    mass: float = 0.5
    clearance: float = 0.001
    """Height of the palm's bottom face above the table at the start (skimming)."""

    @property
    def inertia(self) -> float:
        return self.mass * (self.length**2 + self.thickness**2) / 12.0


@dataclass(frozen=True)
class FingerSpec:
    """The strategy-II finger: an L-shaped link hinged on the palm's top face near its rear end.

    Open, it points up and back, out of the object's way; closed (angle ``closed_angle``), its
    horizontal bar lies over the object's top face, holding it against the palm. The bar's height
    above the palm is set from the object's thickness when the scene is built.
    """

    hinge_x: float = 0.17
    bar_length: float = 0.09
    width: float = 0.02
    thickness: float = 0.008
    mass: float = 0.05
    open_angle: float = -1.4
    closed_angle: float = 0.0


@dataclass(frozen=True)
class BoundaryCondition:
    """Desired state at the end of one phase (a row pair of Table I) in ``x̄ = [x_r, y_r, γ_r, γ_o]``."""

    pose: tuple[BoundaryValue, BoundaryValue, BoundaryValue, BoundaryValue]
    velocity: tuple[BoundaryValue, BoundaryValue, BoundaryValue, BoundaryValue]


CUBOID = ObjectSpec("cuboid", mass=0.3, length=0.12, thickness=0.025, depth=0.05, friction=0.55)
SHAKER = ObjectSpec(
    "shaker", mass=0.5, length=0.15, thickness=0.065, depth=0.065, friction=0.45,
    note="The paper gives mass and friction only; the size is our assumption of a large shaker, "
    "modelled by its planar cross-section (a box).",
)
BOTTLE = ObjectSpec(
    "bottle", mass=0.3, length=0.18, thickness=0.06, depth=0.06, friction=0.5,
    note="The paper gives mass and friction only; the size is our assumption of a small bottle, "
    "modelled by its planar cross-section (a box).",
)


@dataclass(frozen=True)
class TaskSpec:
    """One column of Table I: strategy, objects, boundary conditions and the paper's switching times."""

    name: str
    env_id: str
    column: str
    strategy: Literal["catch", "grasp"]
    objects: dict[str, ObjectSpec]
    default_object: str
    boundary: tuple[BoundaryCondition, BoundaryCondition, BoundaryCondition, BoundaryCondition]
    paper_switching_times: tuple[float, float, float, float]
    """``t_f`` of the four phases as the paper reports them (s)."""
    palm: PalmSpec = field(default_factory=PalmSpec)
    finger: FingerSpec | None = None

    @property
    def phases(self) -> tuple[str, str, str, str]:
        return PHASES_CATCH if self.strategy == "catch" else PHASES_GRASP

    @property
    def impact_speed(self) -> float:
        """|ẋ_r| at the end of approach (Table I row ẋ̄^[1])."""
        return abs(float(self.boundary[0].velocity[0]))

    @property
    def palm_start(self) -> tuple[float, float, float]:
        """Palm pose ``(x_r, z_r, γ_r)`` at t = 0, at rest.

        Placed so that a constant acceleration reaches the impact speed exactly at the impact point
        at the paper's approach time: distance ``v · t_f^[1] / 2`` in front of the object.
        """
        d = self.impact_speed * self.paper_switching_times[0] / 2.0
        return (IMPACT_X + d, self.palm.clearance, 0.0)

    def resolved_boundary(self) -> list[tuple[list[float | None], list[float | None]]]:
        """Table I with ``•`` replaced by the previous stage's values (``◇`` stays ``None``)."""
        out: list[tuple[list[float | None], list[float | None]]] = []
        for i, bc in enumerate(self.boundary):
            pose: list[float | None] = []
            vel: list[float | None] = []
            for j in range(4):
                p, v = bc.pose[j], bc.velocity[j]
                pose.append(out[i - 1][0][j] if p == UNCHANGED else p)  # type: ignore[arg-type]
                vel.append(out[i - 1][1][j] if v == UNCHANGED else v)  # type: ignore[arg-type]
            out.append((pose, vel))
        return out


_U = UNCHANGED


def _bc(pose, vel) -> BoundaryCondition:
    return BoundaryCondition(tuple(pose), tuple(vel))  # type: ignore[arg-type]


def _table_column(p1, v1, v2, p3, v3, p4) -> tuple[BoundaryCondition, ...]:
    """Build a column from the rows of Table I: x̄^[1], ẋ̄^[1], ẋ̄^[2], x̄^[3], ẋ̄^[3], x̄^[4] (ẋ̄^[4] = 0)."""
    return (
        _bc(p1, v1),
        _bc([_U] * 4, v2),
        _bc(p3, v3),
        _bc(p4, [0.0, 0.0, 0.0, 0.0]),
    )


TASKS: dict[str, TaskSpec] = {
    t.name: t
    for t in (
        TaskSpec(
            "catch-low", "dyngrasp/CatchLow-v0", "Simulation I (low)", "catch",
            {"cuboid": CUBOID}, "cuboid",
            _table_column([-0.1, 0, -0.15, 1.57], [-0.5, 0, 0, 0], [-0.5, 0, 0, -3],
                          [None, None, 0.7, 0.7], [-0.8, 0.1, -5.5, -5.5], [None, None, 0, 0]),
            (0.2, 0.2, 0.32, 0.6),
        ),
        TaskSpec(
            "catch-high", "dyngrasp/CatchHigh-v0", "Simulation I (high)", "catch",
            {"cuboid": CUBOID}, "cuboid",
            _table_column([-0.1, 0, -0.15, 1.57], [-1, 0, 0, 0], [-1, 0, 0, -5],
                          [None, None, -0.17, -0.17], [-1.4, 0.4, -8, -8], [None, None, 0, 0]),
            (0.1, 0.1, 0.22, 0.57),
        ),
        TaskSpec(
            "grasp-low", "dyngrasp/GraspLow-v0", "Simulation II (low)", "grasp",
            {"cuboid": CUBOID}, "cuboid",
            _table_column([-0.1, 0, 0.785, 1.57], [-0.5, 0, 0, 0], [-0.5, 0, 0, -3],
                          [None, None, 1.05, 1.05], [-0.8, -0.05, -5, -5], [None, None, 1.57, 1.57]),
            (0.2, 0.2, 0.33, 0.55), finger=FingerSpec(),
        ),
        TaskSpec(
            "grasp-high", "dyngrasp/GraspHigh-v0", "Simulation II (high)", "grasp",
            {"cuboid": CUBOID}, "cuboid",
            _table_column([-0.1, 0, 0.87, 1.57], [-1, 0, 0, 0], [-1, 0, 0, -5],
                          [None, None, 0.28, 0.28], [-1.4, 0.2, -7, -7], [None, None, 1.57, 1.57]),
            (0.08, 0.08, 0.16, 0.39), finger=FingerSpec(),
        ),
        TaskSpec(
            "catch-exp", "dyngrasp/CatchExp-v0", "Experiment I", "catch",
            {"cuboid": CUBOID}, "cuboid",
            _table_column([-0.1, 0, -0.35, 1.57], [-0.6, 0, 0, 0], [-0.6, 0, 0, -3.6],
                          [None, None, -0.35, -0.35], [-0.8, 0.22, -5.6, -5.6], [None, None, 0, 0]),
            (0.15, 0.15, 0.3, 0.5),
        ),
        TaskSpec(
            "grasp-exp", "dyngrasp/GraspExp-v0", "Experiment II", "grasp",
            {"shaker": SHAKER, "bottle": BOTTLE}, "shaker",
            _table_column([-0.1, 0, 1.13, 1.57], [-0.8, 0, 0, 0], [-0.8, 0, 0, -4.8],
                          [None, None, 0.7, 0.7], [-1.3, 0.2, -6.8, -6.8], [None, None, 1.57, 1.57]),
            (0.2, 0.2, 0.35, 0.52), finger=FingerSpec(),
        ),
    )
}
"""The six columns of Table I, keyed by task name (``dyngrasp plan --task <name>``)."""


def get_task(name: str) -> TaskSpec:
    """Look up a task by name (``catch-low``) or env id (``dyngrasp/CatchLow-v0``)."""
    if name in TASKS:
        return TASKS[name]
    for t in TASKS.values():
        if t.env_id == name:
            return t
    raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(TASKS)}")


def resolve_env_id(name: str) -> str:
    """The registered env id of a task name or env id (``catch-low`` → ``dyngrasp/CatchLow-v0``): what every
    ``--env`` flag and the training API accept."""
    try:
        return get_task(name).env_id
    except ValueError:
        raise ValueError(
            f"unknown env {name!r}; valid tasks: {', '.join(TASKS)}; "
            f"env ids: {', '.join(t.env_id for t in TASKS.values())}"
        ) from None


def get_object(task: TaskSpec, name: str | None) -> ObjectSpec:
    """The object of ``task`` called ``name`` (``None``: the task's default)."""
    key = task.default_object if name is None else name
    if key not in task.objects:
        raise ValueError(
            f"unknown object {name!r} for task {task.name!r}; valid objects: {', '.join(task.objects)}"
        )
    return task.objects[key]


def upright_object_pose(obj: ObjectSpec) -> tuple[float, float, float]:
    """Object centroid ``(x, z, γ)`` standing upright with its struck face at :data:`IMPACT_X`."""
    return (IMPACT_X - obj.thickness / 2.0, obj.length / 2.0, math.pi / 2.0)
