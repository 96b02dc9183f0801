"""Receding-horizon re-planning of the approach: warm FT-CDDP re-solves in a worker process.

Every ``period`` s of the approach the tracker launches a re-solve of the task's OCP (Eq. 9) from the
state it predicts for ``latency`` s later; the re-solve runs in a worker process while the control loop
keeps tracking the current plan, and its plan is adopted at exactly that later control step. Each
re-solve is the receding-horizon step of the paper's MPC use of FT-CDDP: the previous solution shifted
in time (:meth:`~expert.solver.result.SolverResult.shifted`, ``mode="time"``: the approach shrinks by
the elapsed plan time, later phases keep their durations), the new initial state by
:meth:`~expert.solver.problem.Problem.with_x0`, the approach's duration bounds moved by the elapsed time
(the impact keeps its place on the plan's clock), the warm start with the previous multipliers, slacks
and barrier parameter. A re-solve that does not converge (or that the solver refuses, status ``error``)
is not adopted: the current plan is kept and the failure counted.

A process, not a thread: the solver's casadi and numba calls hold the GIL for up to hundreds of
milliseconds, and a worker thread measured act() steps of 0.3-0.5 s behind it. The worker is forked
when the policy is built (it shares the compiled OCP; scripts need no ``__main__`` guard); a job sends
the previous solution and the new initial state, and gets the new solution back.

Determinism: the adoption step is fixed by ``latency`` (a whole number of control periods), not by
when the worker finishes, so an episode is reproducible from its seed. In simulation the env steps
faster than real time; where a re-solve has not finished by its adoption step the control step waits
for it, and :attr:`Replan.late` records that it would have missed its slot on a real-time loop
(``solve_time_s > latency``). :attr:`ExpertPolicy.latencies_s` does not include that wait (it is kept
in :attr:`Replan.wait_s`): the control step itself never runs the solver.

The first warm start is an FT-CDDP solve from the plan's primal solution (IPOPT's by default), made once
per process and task; a task where that does not converge cannot be re-planned (``RuntimeError``).
"""

from __future__ import annotations

import multiprocessing
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .ocp import to_solver_problem
from .plan import PlanResult, durations_in_bounds
from .solver import FTCDDP, Phase, Problem, SolverOptions

_WARM_CACHE: dict[tuple, Any] = {}
_WARM_LOCK = threading.Lock()


@dataclass
class Replan:
    """One re-solve: when it was launched and adopted (episode time, s), from where, and how it went."""

    launched_t: float
    adopt_t: float
    tau0: float  # plan time the new plan starts at (its first knot)
    x0: np.ndarray = field(repr=False)
    status: str = "pending"
    cost: float | None = None
    solve_time_s: float | None = None
    wait_s: float = 0.0
    adopted: bool = False
    message: str = ""

    @property
    def late(self) -> bool:
        """The solve took longer than the latency it was given (a real-time loop would have missed it)."""
        return self.solve_time_s is not None and self.solve_time_s > self.adopt_t - self.launched_t + 1e-12

    def to_json(self) -> dict[str, Any]:
        return {
            "launched_t": self.launched_t,
            "adopt_t": self.adopt_t,
            "tau0": self.tau0,
            "status": self.status,
            "cost": self.cost,
            "solve_time_s": self.solve_time_s,
            "wait_s": self.wait_s,
            "adopted": self.adopted,
            "late": self.late,
        }


def _solver_problem(result: PlanResult):
    """The FT-CDDP problem of a plan (its durations, clamped into the phases' bounds, as the guess)."""
    return to_solver_problem(result.ocp, durations=durations_in_bounds(result))


def warm_start_for(result: PlanResult, key: tuple, max_iterations: int = 1000) -> Any:
    """The FT-CDDP solution the re-solves start from: the plan's own if FT-CDDP made it, else an FT-CDDP
    solve from the plan's primal solution (cached per ``key``); raises if it does not converge."""
    with _WARM_LOCK:
        if key in _WARM_CACHE:
            return _WARM_CACHE[key]
        r = result.solver_result
        if r is None:
            prob = _solver_problem(result)
            r = FTCDDP(SolverOptions(max_iterations=max_iterations or 200)).solve(
                prob, init=(result.xs, result.us)
            )
        if not r.converged:
            raise RuntimeError(
                f"re-planning {result.task!r}: no FT-CDDP warm start, the solve from the plan's primal "
                f"solution ended {r.status.value}: {r.message}"
            )
        _WARM_CACHE[key] = r
        return r


def approach_bounds(p0: Any, elapsed: float) -> tuple[float, float]:
    """The approach phase's duration bounds ``elapsed`` s of plan time on; raises if none is left."""
    t_max = p0.t_max - elapsed
    t_min = max(p0.t_min - elapsed, 1e-3)
    if t_max <= t_min:
        raise ValueError(
            f"re-plan {elapsed:.4f} s into the approach: no approach duration left "
            f"(bounds [{p0.t_min}, {p0.t_max}] s)"
        )
    return t_min, t_max


def problem_after(problem: Any, elapsed: float, x0: np.ndarray):
    """``problem`` from ``x0`` with the approach's duration bounds moved ``elapsed`` s of plan time on."""
    p0 = problem.phases[0]
    t_min, t_max = approach_bounds(p0, elapsed)
    first = Phase(
        p0.model,
        n_knots=p0.n_knots,
        duration=min(max(p0.duration - elapsed, t_min), t_max),
        t_min=t_min,
        t_max=t_max,
        u_lb=p0.u_lb,
        u_ub=p0.u_ub,
        name=p0.name,
    )
    return Problem(np.asarray(x0, float), [first, *problem.phases[1:]], problem.resets)


_WORKER: dict[str, Any] = {}


def _init_worker(problem: Any, max_iterations: int) -> None:
    """Worker process (forked: ``problem`` is the parent's, not pickled): the OCP and a solver."""
    _WORKER["problem"] = problem
    _WORKER["solver"] = FTCDDP(SolverOptions(max_iterations=max_iterations or 200))


def _ready() -> bool:
    return "solver" in _WORKER


def _resolve(prev: Any, n: int, elapsed: float, x0: np.ndarray) -> tuple[Any, float, str | None]:
    """Worker process: one re-solve, warm from ``prev`` shifted ``n`` approach knots; (result, s, error)."""
    t = time.perf_counter()
    try:
        prob = problem_after(_WORKER["problem"], elapsed, x0)
        r, err = _WORKER["solver"].solve(prob, init=prev.shifted(n, mode="time")), None
    except (ValueError, FloatingPointError, np.linalg.LinAlgError) as e:
        r, err = None, f"{type(e).__name__}: {e}"
    return r, time.perf_counter() - t, err


class RecedingHorizon:
    """Warm re-solves of one task's OCP in a worker process (module doc).

    Args:
        result: the plan (:class:`~expert.plan.PlanResult`); its OCP is re-solved.
        key: ``(task, object_name, solver)`` of the plan: the cache key of the first warm start.
        max_iterations: Newton steps a re-solve may take (past them it is not adopted).
    """

    def __init__(self, result: PlanResult, key: tuple, max_iterations: int = 50) -> None:
        self.base = warm_start_for(result, key)
        self.problem = _solver_problem(result)
        self.max_iterations = int(max_iterations)
        # forked, so that user scripts need no ``if __name__ == "__main__"`` guard and the worker shares
        # the parent's compiled OCP; started here, not at the first act()
        self._pool = ProcessPoolExecutor(
            max_workers=1,
            mp_context=multiprocessing.get_context("fork"),
            initializer=_init_worker,
            initargs=(self.problem, self.max_iterations),
        )
        if not self._pool.submit(_ready).result():
            raise RuntimeError("re-planning worker process did not start")

    def knot_dt(self, prev: Any) -> float:
        """Plan time between the approach's knots of ``prev`` (a shift moves by whole knots)."""
        return float(prev.durations[0]) / prev.us[0].shape[0]

    def problem_after(self, elapsed: float, x0: np.ndarray):
        """This OCP from ``x0``, ``elapsed`` s of plan time into the approach (:func:`problem_after`)."""
        return problem_after(self.problem, elapsed, x0)

    def launch(self, prev: Any, n: int, elapsed: float, x0: np.ndarray) -> Future:
        """Start the re-solve from ``x0``, warm from ``prev`` shifted by ``n`` approach knots; the future's
        result is ``(SolverResult or None, solve seconds, error message or None)``."""
        approach_bounds(self.problem.phases[0], elapsed)  # no duration left: raises here, in the caller
        return self._pool.submit(_resolve, prev, n, elapsed, np.asarray(x0, float))

    def close(self) -> None:
        """Stop the worker (a re-solve in progress is abandoned)."""
        self._pool.shutdown(wait=False, cancel_futures=True)
