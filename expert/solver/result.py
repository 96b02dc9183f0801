"""Result object of FT-CDDP (Aligator-like): trajectories, gains, multipliers, status and history."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class SolverStatus(str, enum.Enum):
    CONVERGED = "converged"
    MAX_ITERATIONS = "max_iterations"
    INFEASIBLE = "infeasible"
    DIVERGED = "diverged"


@dataclass
class IterationRecord:
    iteration: int
    cost: float
    merit: float
    feasibility: float
    stationarity: float
    step: float
    penalty: float
    regularization: float
    second_order: bool
    durations: np.ndarray
    time_s: float


@dataclass
class SolverResult:
    """Everything the solver knows at exit.  Lists are per phase.

    ``xs[i]`` (N_i+1, nx_i), ``us[i]`` (N_i, nu_i), ``k[i]`` (N_i, nu_i), ``K[i]`` (N_i, nu_i, nx_i + 1)
    (last column: gain on the duration change of the phase), ``durations`` (n_phases,),
    ``eq_multipliers[i]`` (N_i, ng_i), ``ineq_multipliers[i]`` (N_i, nh_i + nb_i) (model inequalities
    first, then control upper bounds, then lower bounds), ``terminal_multipliers[i]`` (nte_i,).
    """

    status: SolverStatus
    message: str
    xs: list[np.ndarray]
    us: list[np.ndarray]
    k: list[np.ndarray]
    K: list[np.ndarray]
    durations: np.ndarray
    eq_multipliers: list[np.ndarray]
    ineq_multipliers: list[np.ndarray]
    terminal_multipliers: list[np.ndarray]
    cost: float
    max_eq_violation: float
    max_ineq_violation: float
    stationarity: float
    iterations: int
    solve_time_s: float
    penalty: float
    history: list[IterationRecord] = field(default_factory=list)

    @property
    def converged(self) -> bool:
        return self.status == SolverStatus.CONVERGED

    @property
    def feasibility(self) -> float:
        return max(self.max_eq_violation, self.max_ineq_violation)

    def shifted(self, n: int = 1) -> SolverResult:
        """Warm start for receding horizon: every per-knot array moved ``n`` knots earlier.

        Knots leave the front of each phase and the last knot is repeated at its end, so knot counts
        and durations are kept; multipliers and the penalty carry over.  Pass the new measured state as
        the new problem's ``x0`` (``problem.with_x0``) and this object as ``init``.
        """
        if n < 0:
            raise ValueError("SolverResult.shifted: n must be >= 0")

        def sh(a: np.ndarray) -> np.ndarray:
            if n == 0 or a.shape[0] == 0:
                return a.copy()
            m = min(n, a.shape[0])
            return np.concatenate([a[m:], np.repeat(a[-1:], m, axis=0)], axis=0)

        return SolverResult(
            status=self.status,
            message=f"shifted by {n}",
            xs=[sh(x) for x in self.xs],
            us=[sh(u) for u in self.us],
            k=[sh(v) for v in self.k],
            K=[sh(v) for v in self.K],
            durations=self.durations.copy(),
            eq_multipliers=[sh(v) for v in self.eq_multipliers],
            ineq_multipliers=[sh(v) for v in self.ineq_multipliers],
            terminal_multipliers=[v.copy() for v in self.terminal_multipliers],
            cost=self.cost,
            max_eq_violation=self.max_eq_violation,
            max_ineq_violation=self.max_ineq_violation,
            stationarity=self.stationarity,
            iterations=0,
            solve_time_s=0.0,
            penalty=self.penalty,
            history=[],
        )
