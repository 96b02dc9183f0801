"""Receding-horizon re-planning of the approach: warm FT-CDDP re-solves on a worker thread.

Every ``period`` s of the approach the tracker launches a re-solve of the task's OCP (Eq. 9) from the
state it predicts for ``latency`` s later; the re-solve runs on a worker thread while the control loop
keeps tracking the current plan, and its plan is adopted at exactly that later control step. Each
re-solve is the receding-horizon step of the paper's MPC use of FT-CDDP: the previous solution shifted
in time (:meth:`~expert.solver.result.SolverResult.shifted`, ``mode="time"``: the approach shrinks by
the elapsed plan time, later phases keep their durations), the new initial state by
:meth:`~expert.solver.problem.Problem.with_x0`, the approach's duration bounds moved by the elapsed time
(the impact keeps its place on the plan's clock), the warm start through the Newton-KKT polish
(``SolverOptions.polish_warm``). A re-solve that does not converge (or that the solver refuses, status
``error``) is not adopted: the current plan is kept and the failure counted.

Determinism: the adoption step is fixed by ``latency`` (a whole number of control periods), not by
when the thread finishes, so an episode is reproducible from its seed. In simulation the env steps
faster than real time; where a re-solve has not finished by its adoption step the control step waits
for it, and :attr:`Replan.late` records that it would have missed its slot on a real-time loop
(``solve_time_s > latency``). :attr:`ExpertPolicy.latencies_s` does not include that wait (it is kept
in :attr:`Replan.wait_s`): the control step itself never runs the solver.

The first warm start is an FT-CDDP solve from the plan's primal solution (IPOPT's by default), made once
per process and task; a task where that does not converge cannot be re-planned (``RuntimeError``).
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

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
        return {"launched_t": self.launched_t, "adopt_t": self.adopt_t, "tau0": self.tau0,
                "status": self.status, "cost": self.cost, "solve_time_s": self.solve_time_s,
                "wait_s": self.wait_s, "adopted": self.adopted, "late": self.late}


def _solver_problem(result: Any):
    """The FT-CDDP problem of a plan (its durations, clamped into the phases' bounds, as the guess)."""
    from .ocp import to_solver_problem

    ocp = result._ocp
    T = [min(max(float(d), ph.t_min), ph.t_max) for d, ph in zip(result.durations, ocp.phases, strict=True)]
    return to_solver_problem(ocp, durations=T)


def warm_start_for(result: Any, key: tuple, max_iterations: int = 1000) -> Any:
    """The FT-CDDP solution the re-solves start from: the plan's own if FT-CDDP made it, else an FT-CDDP
    solve from the plan's primal solution (cached per ``key``); raises if it does not converge."""
    with _WARM_LOCK:
        if key in _WARM_CACHE:
            return _WARM_CACHE[key]
        from .plan import ftcddp_options
        from .solver import FTCDDP

        r = getattr(result, "_solver_result", None)
        if r is None:
            prob = _solver_problem(result)
            r = FTCDDP(ftcddp_options(max_iterations)).solve(prob, init=(result.xs, result.us))
        if not r.converged:
            raise RuntimeError(
                f"re-planning {result.task!r}: no FT-CDDP warm start, the solve from the plan's primal "
                f"solution ended {r.status.value}: {r.message}"
            )
        _WARM_CACHE[key] = r
        return r


class RecedingHorizon:
    """Warm re-solves of one task's OCP on a worker thread (module doc).

    Args:
        result: the plan (:class:`~expert.plan.PlanResult`); its OCP is re-solved.
        key: cache key of the first warm start (task, object, solver).
        max_iterations: AL iterations of a re-solve whose polish fails (then it is simply late).
    """

    def __init__(self, result: Any, key: tuple, max_iterations: int = 200) -> None:
        from .plan import ftcddp_options
        from .solver import FTCDDP

        self.base = warm_start_for(result, key)
        self.problem = _solver_problem(result)
        self.max_iterations = int(max_iterations)
        self._solver = FTCDDP(ftcddp_options(self.max_iterations))
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="dyngrasp-replan")

    def knot_dt(self, prev: Any) -> float:
        """Plan time between the approach's knots of ``prev`` (a shift moves by whole knots)."""
        return float(prev.durations[0]) / prev.us[0].shape[0]

    def problem_after(self, elapsed: float, x0: np.ndarray):
        """The OCP from ``x0`` with the approach's duration bounds moved ``elapsed`` s of plan time on."""
        from .solver import Phase, Problem

        p0 = self.problem.phases[0]
        t_max = p0.t_max - elapsed
        t_min = max(p0.t_min - elapsed, 1e-3)
        if t_max <= t_min:
            raise ValueError(f"re-plan {elapsed:.4f} s into the approach: no approach duration left "
                             f"(bounds [{p0.t_min}, {p0.t_max}] s)")
        first = Phase(p0.model, n_knots=p0.n_knots, duration=min(max(p0.duration - elapsed, t_min), t_max),
                      t_min=t_min, t_max=t_max, u_lb=p0.u_lb, u_ub=p0.u_ub, name=p0.name)
        return Problem(np.asarray(x0, float), [first, *self.problem.phases[1:]], self.problem.resets)

    def launch(self, prev: Any, n: int, elapsed: float, x0: np.ndarray) -> Future:
        """Start the re-solve from ``x0``, warm from ``prev`` shifted by ``n`` approach knots."""
        init = prev.shifted(n, mode="time")
        prob = self.problem_after(elapsed, x0)

        def job():
            t = time.perf_counter()
            try:
                r, err = self._solver.solve(prob, init=init), None
            except (ValueError, FloatingPointError, np.linalg.LinAlgError) as e:
                r, err = None, f"{type(e).__name__}: {e}"
            return r, time.perf_counter() - t, err

        return self._pool.submit(job)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
