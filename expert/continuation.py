"""Continuation (homotopy) in Table I's values: solve a task FT-CDDP does not converge on from a cold
start by warm starts along a path of tasks from one it does converge on.

The path ``task(s)``, ``s ∈ [0, 1]``, blends every number of two Table I columns linearly — boundary values
of Eq. 9's terminal costs and constraints, impact speed, the paper's switching times (which place the palm at
t = 0) — so it needs the same strategy, object and palm on both ends, and the same ``◇``/``•`` pattern.
Each step is an FT-CDDP solve warm-started from the previous converged step (``init=SolverResult``: the
Newton-KKT polish first, then the AL loop, ``SolverOptions.polish_warm``).  The step length adapts: a
converged step grows it by ``grow``, a failed one halves it and retries from the last converged step.
Nothing is accepted that the solver did not converge on, so the end point is certified by the same KKT
test as a cold solve; it is *a* local optimum, the one the path leads to (README "Planning").
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

from tqdm.auto import tqdm

from dyngrasp_env.tasks import BoundaryCondition, TaskSpec, get_task

from .ocp import build_ocp, initial_guess, to_solver_problem
from .solver import FTCDDP, SolverOptions, SolverResult

CONTINUATION_SOURCE: dict[str, str] = {
    "grasp-low": "grasp-high",
    "catch-low": "catch-exp",
}
"""Per task that FT-CDDP does not converge on cold, the converging task its path starts from (same
strategy and object; measured, README "Planning")."""

STEP_CHANGES: dict = {"max_iterations": 0, "polish_warm_max_iterations": 60, "polish_max_iterations": 60}
"""What the warm solves along the path change in the cold solve's options: no AL iteration, the Newton-KKT
polish alone (``SolverOptions.polish_warm``), at most 60 Newton steps."""


def _blend(a, b, s: float, what: str):
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return (1.0 - s) * a + s * b
    if a != b:
        raise ValueError(
            f"blend_tasks: {what} is {a!r} on one end and {b!r} on the other; only numbers blend"
        )
    return a


def blend_tasks(a: TaskSpec, b: TaskSpec, s: float) -> TaskSpec:
    """``task(s)``: ``a`` at ``s = 0``, ``b`` at ``s = 1``, every Table I number linear in between."""
    if not 0.0 <= s <= 1.0:
        raise ValueError(f"blend_tasks: s must lie in [0, 1], got {s}")
    for what in ("strategy", "objects", "default_object", "palm", "finger"):
        if getattr(a, what) != getattr(b, what):
            raise ValueError(
                f"blend_tasks: {a.name} and {b.name} differ in {what} ({getattr(a, what)!r} vs "
                f"{getattr(b, what)!r}); a continuation path needs the same bodies and phases on both ends"
            )
    bcs = tuple(
        BoundaryCondition(
            tuple(
                _blend(p, q, s, f"{a.name}/{b.name} boundary {i} pose")
                for p, q in zip(ba.pose, bb.pose, strict=True)
            ),
            tuple(
                _blend(p, q, s, f"{a.name}/{b.name} boundary {i} velocity")
                for p, q in zip(ba.velocity, bb.velocity, strict=True)
            ),
        )
        for i, (ba, bb) in enumerate(zip(a.boundary, b.boundary, strict=True))
    )
    times = tuple(
        float(_blend(p, q, s, "switching time"))
        for p, q in zip(a.paper_switching_times, b.paper_switching_times, strict=True)
    )
    base = b if s >= 1.0 else a
    return dataclasses.replace(base, boundary=bcs, paper_switching_times=times)  # type: ignore[arg-type]


@dataclass
class ContinuationStep:
    s: float
    accepted: bool
    status: str
    cost: float
    durations: list[float]
    al_iterations: int
    newton_steps: int
    time_s: float


@dataclass
class ContinuationResult:
    """The last converged solve (at ``s = reached``) and every step tried on the way."""

    source: str
    target: str
    converged: bool
    """``True`` when the path reached ``s = 1`` (the target task) with a converged solve."""
    reached: float
    result: SolverResult
    source_result: SolverResult
    steps: list[ContinuationStep] = field(default_factory=list)
    message: str = ""
    time_s: float = 0.0

    @property
    def al_iterations(self) -> int:
        return self.source_result.iterations + sum(st.al_iterations for st in self.steps)

    @property
    def newton_steps(self) -> int:
        return self.source_result.polish_iterations + sum(st.newton_steps for st in self.steps)


def solve_by_continuation(
    target: TaskSpec | str,
    source: TaskSpec | str | None = None,
    options: SolverOptions | None = None,
    step_options: SolverOptions | None = None,
    *,
    first_step: float = 0.1,
    max_step: float = 0.25,
    min_step: float = 1e-3,
    grow: float = 1.5,
    progress: bool = False,
) -> ContinuationResult:
    """Solve ``target`` by continuation from ``source`` (default :data:`CONTINUATION_SOURCE`).

    ``options``: the cold solve of ``source`` (default ``plan()``'s); ``step_options``: the warm solves
    along the path, default :data:`STEP_CHANGES` applied to ``options`` (the polish alone, at most 60
    Newton steps: a step it cannot certify is halved rather than handed to the AL loop, which took 2.5×
    as long on catch-low for the same end point, README "Planning").  Gives up when the step falls below
    ``min_step`` (``converged=False``, ``reached`` < 1, the message says where).
    """
    from .plan import ftcddp_options

    tgt = get_task(target) if isinstance(target, str) else target
    if source is None:
        if tgt.name not in CONTINUATION_SOURCE:
            raise ValueError(
                f"solve_by_continuation: no continuation source for task {tgt.name!r}; known: "
                f"{', '.join(sorted(CONTINUATION_SOURCE))} (or pass source=)"
            )
        source = CONTINUATION_SOURCE[tgt.name]
    src = get_task(source) if isinstance(source, str) else source
    blend_tasks(src, tgt, 0.5)  # raises early on incompatible ends
    for name, val in (("first_step", first_step), ("max_step", max_step), ("min_step", min_step)):
        if not 0.0 < val <= 1.0:
            raise ValueError(f"solve_by_continuation: {name} must lie in (0, 1], got {val}")
    if grow < 1.0:
        raise ValueError(f"solve_by_continuation: grow must be >= 1, got {grow}")
    options = options or ftcddp_options()
    step_options = step_options or dataclasses.replace(options, **STEP_CHANGES)
    t0 = time.perf_counter()
    ocp = build_ocp(src)
    Xs, Us, Ts = initial_guess(ocp)
    first = FTCDDP(options).solve(to_solver_problem(ocp, durations=Ts), init=(Xs, Us))
    out = ContinuationResult(src.name, tgt.name, False, 0.0, first, first)
    if not first.converged:
        out.message = f"the cold solve of the source {src.name} did not converge ({first.status.value})"
        out.time_s = time.perf_counter() - t0
        return out
    solver = FTCDDP(step_options)
    s, h, prev = 0.0, min(first_step, max_step), first
    bar = tqdm(
        total=1.0,
        desc=f"continuation {src.name} → {tgt.name}",
        unit="s",
        disable=not progress,
        bar_format="{l_bar}{bar}| s={n:.3f} [{elapsed}]",
    )
    while s < 1.0 and h >= min_step:
        s1 = 1.0 if s + h > 1.0 - 1e-9 else s + h
        prob = to_solver_problem(build_ocp(blend_tasks(src, tgt, s1)), durations=list(prev.durations))
        r = solver.solve(prob, init=prev)
        out.steps.append(
            ContinuationStep(
                s1,
                r.converged,
                r.status.value,
                float(r.cost),
                [float(d) for d in r.durations],
                r.iterations,
                r.polish_iterations,
                r.solve_time_s,
            )
        )
        if r.converged:
            bar.update(s1 - s)
            s, prev = s1, r
            h = min(max_step, h * grow)
        else:
            h /= 2.0
    bar.close()
    out.reached, out.result, out.converged = s, prev, s >= 1.0
    n_ok = sum(st.accepted for st in out.steps)
    out.message = f"continuation from {src.name}: {n_ok} steps accepted, {len(out.steps) - n_ok} halved" + (
        "" if out.converged else f"; stopped at s = {s:.4f} (step below min_step={min_step})"
    )
    out.time_s = time.perf_counter() - t0
    return out
