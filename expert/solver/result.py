"""Result object of FT-CDDP (Aligator-like): trajectories, gains, multipliers, status and history."""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, field

import numpy as np


class SolverStatus(str, enum.Enum):
    """How an FT-CDDP solve ended (:attr:`SolverResult.status`; a plan's own status is
    :class:`dyngrasp_env.vocabulary.PlanStatus`)."""

    CONVERGED = "converged"
    MAX_ITERATIONS = "max_iterations"
    INFEASIBLE = "infeasible"
    DIVERGED = "diverged"


@dataclass
class IterationRecord:
    """One iterate of :meth:`FTCDDP.solve` (what a callback receives)."""

    iteration: int
    cost: float
    merit: float  # the barrier objective phi_mu
    feasibility: float
    stationarity: float
    step: float  # the primal step length that led here
    penalty: float  # the barrier parameter mu of that step
    regularization: float  # the trust region's rho for the next step
    second_order: bool  # exact Hessian (False: Gauss-Newton)
    durations: np.ndarray
    time_s: float
    gap: float = 0.0  # largest defect at a phase start (initial state or reset)
    factorizations: int = 0  # of the KKT matrix so far in this solve (wrong inertia and rejected steps too)


@dataclass
class SolverResult:
    """Everything the solver knows at exit.  Lists are per phase.

    ``xs[i]`` (N_i+1, nx_i), ``us[i]`` (N_i, nu_i), ``k[i]`` (N_i, nu_i), ``K[i]`` (N_i, nu_i, nx_i + 1)
    (last column: gain on the duration change of the phase), ``durations`` (n_phases,),
    ``eq_multipliers[i]`` (N_i, ng_i), ``ineq_multipliers[i]`` (N_i, nh_i), ``bound_multipliers[i]``
    (N_i, nb_i) (the finite upper, then lower control bounds), ``terminal_multipliers[i]`` (nte_i,),
    ``costates[i]`` (N_i+1, nx_i), ``duration_gains[i]`` (nx_i,): Eq. (17)'s feedback
    ``dT_i = duration_gains[i] @ (x_0^i - xs[i][0])`` of a free duration on the state entering the phase
    (zero for fixed or clamped durations).  ``k``, ``K`` are the Newton step's feedforward and feedback at
    the final iterate.  ``iterations`` counts Newton steps; ``history`` has one record per iterate.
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
    penalty: float  # the barrier parameter mu at exit (a warm start resumes from it)
    history: list[IterationRecord] = field(default_factory=list)
    duration_gains: list[np.ndarray] = field(default_factory=list)
    bound_multipliers: list[np.ndarray] = field(default_factory=list)  # (N_i, nb_i): upper then lower
    costates: list[np.ndarray] = field(default_factory=list)  # (N_i+1, nx_i): dynamics/start multipliers
    slacks: list[np.ndarray] = field(default_factory=list)  # (N_i, nh_i + nb_i) of the inequality rows
    duration_slacks: list[np.ndarray] = field(default_factory=list)  # (2,) of [T - t_max, t_min - T], free
    duration_multipliers: list[np.ndarray] = field(default_factory=list)
    factorizations: int = 0  # of the KKT matrix in the solve, the gains' at the end included

    @property
    def converged(self) -> bool:
        return self.status == SolverStatus.CONVERGED

    @property
    def feasibility(self) -> float:
        return max(self.max_eq_violation, self.max_ineq_violation)

    def shifted(self, n: int = 1, mode: str = "knots") -> SolverResult:
        """Warm start for receding horizon (pass the new state via ``problem.with_x0``, this as ``init``).

        ``mode="knots"``: every per-knot array of every phase moves ``n`` knots earlier, the last knot is
        repeated; knot counts and durations are kept (a horizon sliding at constant phase lengths).
        ``mode="time"``: time advances by ``n dt_0``: the first phase is resampled (linear interpolation
        of states, controls, multipliers; nearest gains) onto its ``N_0`` knots over the remaining
        ``T_0 - n dt_0``, its duration shrinks accordingly and later phases are unchanged (an event,
        e.g. an impact, keeps its absolute time).  Multipliers, slacks and mu carry over in both modes.
        """
        if n < 0:
            raise ValueError("SolverResult.shifted: n must be >= 0")
        if mode not in ("knots", "time"):
            raise ValueError(f"SolverResult.shifted: mode must be 'knots' or 'time', got {mode!r}")
        if mode == "time":
            return self._time_shifted(n)

        def sh(a: np.ndarray) -> np.ndarray:
            if n == 0 or a.shape[0] == 0:
                return a.copy()
            m = min(n, a.shape[0])
            return np.concatenate([a[m:], np.repeat(a[-1:], m, axis=0)], axis=0)

        return self._warm_start(
            message=f"shifted by {n}",
            xs=[sh(x) for x in self.xs],
            us=[sh(u) for u in self.us],
            k=[sh(v) for v in self.k],
            K=[sh(v) for v in self.K],
            durations=self.durations.copy(),
            eq_multipliers=[sh(v) for v in self.eq_multipliers],
            ineq_multipliers=[sh(v) for v in self.ineq_multipliers],
            bound_multipliers=[sh(v) for v in self.bound_multipliers],
            costates=[sh(v) for v in self.costates],
            slacks=[sh(v) for v in self.slacks],
        )

    def _drop(self, phase: int) -> SolverResult:
        """The result of the phases from ``phase`` on."""
        per_phase = (
            "xs",
            "us",
            "k",
            "K",
            "eq_multipliers",
            "ineq_multipliers",
            "terminal_multipliers",
            "duration_gains",
            "bound_multipliers",
            "costates",
            "slacks",
            "duration_slacks",
            "duration_multipliers",
        )
        changed = {f: [v.copy() for v in getattr(self, f)[phase:]] for f in per_phase}
        return self._warm_start(
            message=f"phases {phase}..", durations=self.durations[phase:].copy(), **changed
        )

    def _warm_start(self, **changed) -> SolverResult:
        """A copy of this result as a warm start: ``changed`` fields replaced, no iterations or history."""
        fields = {
            "duration_gains": [v.copy() for v in self.duration_gains],
            "terminal_multipliers": [v.copy() for v in self.terminal_multipliers],
            "iterations": 0,
            "solve_time_s": 0.0,
            "history": [],
        }
        return dataclasses.replace(self, **{**fields, **changed})

    def _time_shifted(self, n: int) -> SolverResult:
        return self.remaining(n * float(self.durations[0]) / self.us[0].shape[0])

    def tail(
        self, phase: int, knots: int, free_current: bool = False, free_later: bool = False
    ) -> SolverResult:
        """Warm start for :meth:`Problem.tail` (the same flags): the phases before ``phase`` dropped, its
        first ``knots`` knots dropped (no resampling: the same grid); a fixed duration has no duration
        slack or multiplier, a free one keeps them (the solver recomputes the slacks)."""
        if not 0 <= phase < len(self.us):
            raise ValueError(f"SolverResult.tail: phase must be in [0, {len(self.us) - 1}], got {phase}")
        N = self.us[phase].shape[0]
        if int(knots) != knots or not 0 <= knots < N:
            raise ValueError(f"SolverResult.tail: knots must be an integer in [0, {N - 1}], got {knots}")
        r, m = self._drop(phase), int(knots)
        per_knot = (
            "xs",
            "us",
            "k",
            "K",
            "eq_multipliers",
            "ineq_multipliers",
            "bound_multipliers",
            "costates",
            "slacks",
        )
        changed = {f: [getattr(r, f)[0][m:].copy(), *getattr(r, f)[1:]] for f in per_knot if getattr(r, f)}
        durations = r.durations.copy()
        durations[0] *= (N - m) / N
        fixed = [not free_current] + [not free_later] * (len(durations) - 1)
        empty = np.zeros(0)
        if r.duration_slacks:
            changed["duration_slacks"] = [
                empty if f else v for f, v in zip(fixed, r.duration_slacks, strict=True)
            ]
        if r.duration_multipliers:
            changed["duration_multipliers"] = [
                empty if f else v for f, v in zip(fixed, r.duration_multipliers, strict=True)
            ]
        if r.duration_gains:
            changed["duration_gains"] = [
                v * 0.0 if f else v for f, v in zip(fixed, r.duration_gains, strict=True)
            ]
        return r._warm_start(message=f"{m} knots into phase {phase}", durations=durations, **changed)

    def remaining(self, elapsed: float, phase: int = 0) -> SolverResult:
        """Warm start for :meth:`Problem.remaining` (``elapsed`` seconds into phase ``phase``): the phases
        before it dropped, its states, controls, multipliers and slacks resampled (linear interpolation;
        nearest gains) onto its knots over what is left of it; the later phases unchanged."""
        if not 0 <= phase < len(self.us):
            raise ValueError(f"SolverResult.remaining: phase must be in [0, {len(self.us) - 1}], got {phase}")
        if phase:
            return self._drop(phase).remaining(elapsed)
        N = self.us[0].shape[0]
        T0 = float(self.durations[0])
        dt = T0 / N
        T_new = T0 - elapsed
        if T_new <= 0:
            raise ValueError(f"SolverResult.remaining: {elapsed} s consume the whole first phase ({T0} s)")
        t_old_x = np.arange(N + 1) * dt
        t_new_x = elapsed + np.arange(N + 1) * (T_new / N)
        t_old_u, t_new_u = t_old_x[:-1], t_new_x[:-1]

        def interp(a: np.ndarray, t_old: np.ndarray, t_new: np.ndarray) -> np.ndarray:
            if a.size == 0:
                return a.copy()
            flat = a.reshape(a.shape[0], -1)
            out = np.stack([np.interp(t_new, t_old, flat[:, j]) for j in range(flat.shape[1])], axis=1)
            return out.reshape((len(t_new),) + a.shape[1:])

        nearest = np.clip(np.rint(t_new_u / dt).astype(int), 0, N - 1)
        xs = [interp(self.xs[0], t_old_x, t_new_x)] + [x.copy() for x in self.xs[1:]]
        us = [interp(self.us[0], t_old_u, t_new_u)] + [u.copy() for u in self.us[1:]]
        durations = self.durations.copy()
        durations[0] = T_new
        return self._warm_start(
            message=f"{elapsed:.4g} s into the first phase",
            xs=xs,
            us=us,
            k=[np.zeros_like(v) for v in self.k],
            K=[self.K[0][nearest]] + [v.copy() for v in self.K[1:]],
            durations=durations,
            eq_multipliers=[interp(self.eq_multipliers[0], t_old_u, t_new_u)]
            + [v.copy() for v in self.eq_multipliers[1:]],
            ineq_multipliers=[interp(self.ineq_multipliers[0], t_old_u, t_new_u)]
            + [v.copy() for v in self.ineq_multipliers[1:]],
            bound_multipliers=[interp(v, t_old_u, t_new_u) for v in self.bound_multipliers[:1]]
            + [v.copy() for v in self.bound_multipliers[1:]],
            costates=[interp(v, t_old_x, t_new_x) for v in self.costates[:1]]
            + [v.copy() for v in self.costates[1:]],
            slacks=[interp(v, t_old_u, t_new_u) for v in self.slacks[:1]]
            + [v.copy() for v in self.slacks[1:]],
        )
