"""Solve the OCP of one Table I column and summarise it (``dyngrasp plan``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import NamedTuple

import casadi as ca
import numpy as np

from dyngrasp_env.tasks import TaskSpec, get_task
from dyngrasp_env.vocabulary import PlanStatus
from dyngrasp_eval.interrupts import sigint_noted

from .model.dynamics import G_O, G_R, NQ, X_R, Z_R, TwoBody
from .model.impact import impulse
from .model.strike import StrikeMap
from .ocp import (
    ConstraintKind,
    FlightSettings,
    Margins,
    TaskOCP,
    build_ocp,
    initial_guess,
    solve_ipopt,
    to_solver_problem,
)
from .solver import FTCDDP, SolverOptions, SolverResult, SolverStatus
from .strike_calibration import measure_plan_strike

FEAS_TOL = 1e-6


@dataclass
class PlanResult:
    task: str
    solver: str
    status: PlanStatus
    iterations: int
    cost: float
    durations: list[float]
    phase_end_times: list[float]
    """Table I's switching times ``t_f = [t^[1], t^[2], t^[3], t^[4]]`` (colliding takes no time): the end of
    each :class:`~dyngrasp_env.vocabulary.Phase`, ``phase_end_times[Phase.ROLL]`` the landing."""
    max_eq_violation: float
    max_ineq_violation: float
    solve_time_s: float
    message: str
    violated_constraint: str | None
    paper_switching_times: list[float]
    xs: list[np.ndarray] = field(repr=False, default_factory=list)
    us: list[np.ndarray] = field(repr=False, default_factory=list)
    """The trajectory per phase when ``status`` is ``converged``, else empty (see ``xs_any``)."""
    extras: dict = field(default_factory=dict)
    ocp: TaskOCP | None = field(default=None, repr=False, compare=False)
    """The OCP that was solved: its bodies, phases and bounds (plots, the tracker, re-plans read it)."""
    solver_result: SolverResult | None = field(default=None, repr=False, compare=False)
    """FT-CDDP's own result (multipliers, gains: the warm start of re-plans); ``None`` for IPOPT."""
    xs_any: list[np.ndarray] = field(repr=False, compare=False, default_factory=list)
    us_any: list[np.ndarray] = field(repr=False, compare=False, default_factory=list)
    """The solver's last iterate whatever the status (empty when no iteration ran)."""

    def to_json(self) -> dict:
        d = {
            k: getattr(self, k)
            for k in (
                "task",
                "solver",
                "status",
                "iterations",
                "cost",
                "durations",
                "phase_end_times",
                "max_eq_violation",
                "max_ineq_violation",
                "solve_time_s",
                "message",
                "violated_constraint",
                "paper_switching_times",
            )
        }
        d.update(self.extras)
        return d

    def summary(self) -> str:
        t = ", ".join(f"{v:.3f}" for v in self.phase_end_times)
        p = ", ".join(f"{v:.2f}" for v in self.paper_switching_times)
        lines = [
            f"task {self.task}: {self.status} ({self.solver}, {self.iterations} iterations, "
            f"{self.solve_time_s:.2f} s)",
            f"  cost {self.cost:.6g}; max |g| {self.max_eq_violation:.1e}, "
            f"max h+ {self.max_ineq_violation:.1e}",
            f"  switching times t_f = [{t}] s  (paper [{p}])",
        ]
        for k, v in self.extras.items():
            lines.append(f"  {k}: {v}")
        if self.violated_constraint:
            lines.append(f"  violated: {self.violated_constraint}")
        if self.status != PlanStatus.CONVERGED:
            lines.append(f"  solver message: {self.message}")
        return "\n".join(lines)


class Violation(NamedTuple):
    """The worst violation of one constraint block of a plan (:func:`constraint_violations`)."""

    label: str
    """``"<phase>: <block>"`` (``"<phase> end: <block>"`` for a terminal one)."""
    value: float
    """Largest ``|g|`` of an equality, largest ``max(h, 0)`` of an inequality or bound."""
    kind: ConstraintKind


def constraint_violations(ocp: TaskOCP, xs, us, durations) -> list[Violation]:
    """Worst violation of every named constraint block (dynamics defects and resets included), typed by
    the block's :class:`~expert.ocp.ConstraintKind`."""
    out = []
    for i, ph in enumerate(ocp.phases):
        dt = durations[i] / ph.n_knots
        fn = ca.Function(
            "c",
            [ph.x, ph.u, ph.dt],
            [
                ph.x_next,
                ph.eq if ph.eq is not None else ca.SX(0, 1),
                ph.ineq if ph.ineq is not None else ca.SX(0, 1),
            ],
        )
        ft = ca.Function("t", [ph.x, ph.dt], [ph.terminal_eq if ph.terminal_eq is not None else ca.SX(0, 1)])
        defect, G, H = 0.0, [], []
        for k in range(ph.n_knots):
            xn, g, h = (np.asarray(a).ravel() for a in fn(xs[i][k], us[i][k], dt))
            defect = max(defect, float(np.max(np.abs(xn - xs[i][k + 1]))))
            G.append(g)
            H.append(h)
        out.append(Violation(f"{ph.name}: dynamics", defect, ConstraintKind.DYNAMICS))
        rows = {ConstraintKind.EQUALITY: np.array(G), ConstraintKind.INEQUALITY: np.array(H),
                ConstraintKind.TERMINAL: np.asarray(ft(xs[i][-1], dt)).ravel()}
        offset = dict.fromkeys(rows, 0)
        for c in ph.constraints:
            off = offset[c.kind]
            blk = rows[c.kind][..., off : off + c.size]
            viol = np.maximum(blk, 0.0) if c.kind.is_inequality else np.abs(blk)
            end = " end" if c.kind is ConstraintKind.TERMINAL else ""
            out.append(Violation(f"{ph.name}{end}: {c.name}", float(viol.max()), c.kind))
            offset[c.kind] = off + c.size
        lo = np.maximum(ph.u_lb - us[i], 0).max() if len(us[i]) else 0.0
        hi = np.maximum(us[i] - ph.u_ub, 0).max() if len(us[i]) else 0.0
        out.append(Violation(f"{ph.name}: control bounds", float(max(lo, hi)), ConstraintKind.BOUNDS))
    return out


def constraint_report(ocp: TaskOCP, xs, us, durations) -> list[tuple[str, float]]:
    """Worst violation of every named constraint block (dynamics defects and resets included)."""
    return [(v.label, v.value) for v in constraint_violations(ocp, xs, us, durations)]


def plan(
    task: TaskSpec | str,
    solver: str = "ftcddp",
    object_name: str | None = None,
    impact_speed: float | None = None,
    max_iterations: int | None = None,
    ocp: TaskOCP | None = None,
    jit: bool | str = "auto",
    options: SolverOptions | None = None,
    contact_model: str = "pinned",
    margins: Margins | None = None,
    strike_map: StrikeMap | None = None,
    refine_strike: int = 2,
) -> PlanResult:
    """Solve one task with FT-CDDP (``solver="ftcddp"``, cold from :func:`~expert.ocp.initial_guess`) or
    the IPOPT transcription (``"ipopt"``, from the same guess).

    ``jit`` (FT-CDDP): evaluate the OCP's compiled code (``True``: compile it now if the disk cache does not
    hold it, once per machine; ``"auto"``: if it does; ``False``: casadi's virtual machine, 2-3x slower; the
    two agree to the last bit in nearly every operation, not in all, and a cold path can follow that).
    ``options``: the solver's settings (default ``SolverOptions()``, ``max_iterations`` overrides its field).
    """
    task = get_task(task) if isinstance(task, str) else task
    if max_iterations is not None and (int(max_iterations) != max_iterations or max_iterations < 1):
        raise ValueError(f"plan: max_iterations must be a positive integer, got {max_iterations!r}")
    if impact_speed is not None and not (np.isfinite(impact_speed) and impact_speed > 0):
        raise ValueError(f"plan: impact_speed must be a finite speed > 0 (m/s), got {impact_speed!r}")
    ocp = ocp or build_ocp(
        task, object_name=object_name, impact_speed=impact_speed, contact_model=contact_model,
        margins=margins, strike_map=strike_map,
    )
    pinned = ocp.contact_model == "pinned"
    if not pinned and solver == "ftcddp":
        raise ValueError(
            "plan: the flight model is solved by IPOPT's continuation over its landing funnel "
            "(solver='ipopt'); FT-CDDP does not converge on it cold (200 iterations, feasibility 3.5e-4 on "
            "catch-low)"
        )
    Xs, Us, Ts = initial_guess(ocp)
    if solver == "ftcddp" and pinned:
        need = required_sticking_friction(ocp)
        if need > ocp.body.obj.friction:
            # decided by the task data before any iteration: no trajectory can start the rolling phase
            return _impact_infeasible(task, ocp, need, Ts)
    r = None
    if solver == "ipopt":
        with sigint_noted() as interrupted:  # casadi swallows the KeyboardInterrupt of a Ctrl-C in IPOPT
            if pinned:
                ri = solve_ipopt(ocp, init=(Xs, Us, Ts),
                                 max_iter=1000 if max_iterations is None else max_iterations)
            else:
                ocp, ri = _solve_flight(ocp, (Xs, Us, Ts), 3000 if max_iterations is None else max_iterations,
                                        refine_strike)
        if interrupted():
            raise KeyboardInterrupt
        xs, us, T = ri.xs, ri.us, ri.durations
        ok = ri.success
        solver_infeasible = "Infeasible" in ri.status
        it, cost, st, msg = ri.iterations, ri.cost, ri.solve_time_s, ri.status
    elif solver == "ftcddp":
        opts = options or SolverOptions()
        if max_iterations is not None:
            opts = dataclasses.replace(opts, max_iterations=int(max_iterations))
        r = FTCDDP(opts).solve(to_solver_problem(ocp, durations=Ts, jit=jit), init=(Xs, Us))
        xs, us, T = [np.asarray(a) for a in r.xs], [np.asarray(a) for a in r.us], list(r.durations)
        ok = r.status == SolverStatus.CONVERGED
        # the solver's INFEASIBLE (no step lowers the violation: a local infeasibility) is reported as such
        solver_infeasible = r.status == SolverStatus.INFEASIBLE
        it, cost, st, msg = r.iterations, r.cost, r.solve_time_s, f"{r.status.value}: {r.message}"
    else:
        raise ValueError(f"unknown solver {solver!r}; valid: ftcddp, ipopt")
    report = constraint_violations(ocp, xs, us, T)
    eqv = max(v.value for v in report if not v.kind.is_inequality)
    inv = max([v.value for v in report if v.kind.is_inequality] or [0.0])
    worst = max(report, key=lambda v: v.value)[:2]
    feasible = max(eqv, inv) <= FEAS_TOL
    # A sliding impact leaves the struck point moving relative to the palm's edge: the pin of the rolling
    # phase (Eq. 5) cannot start from it, whatever the solver reports (the flight model has no pin).
    (rx, rz), _, stick = (impulse(ocp.body, np.asarray(xs[0][-1], float)) if pinned
                          else ((0.0, 0.0), None, True))
    if not stick and (ok or solver_infeasible or solver == "ipopt"):
        n = np.array([-np.sin(xs[0][-1][G_O]), np.cos(xs[0][-1][G_O])])
        rho = np.array([rx, rz])
        ratio = abs(rho @ np.array([n[1], -n[0]])) / max(rho @ n, 1e-12)
        worst = (
            f"impact: sticking impulse |ρ_t| ≤ μ ρ_n (the sticking impulse would need μ ≥ "
            f"{_sticking_ratio(ocp, xs[0][-1]):.3f}, object μ = {ocp.body.obj.friction}; the impact slides "
            "and the rolling pin of Eq. 5 cannot start)",
            float(ratio),
        )
        ok, feasible, solver_infeasible = False, False, True
    if ok and feasible:
        status, violated = PlanStatus.CONVERGED, None
    elif solver_infeasible or (ok and not feasible):
        status, violated = PlanStatus.INFEASIBLE, f"{worst[0]} (by {worst[1]:.3g})"
    else:
        status = PlanStatus.NOT_CONVERGED
        violated = f"{worst[0]} (by {worst[1]:.3g})" if not feasible else None
    cum = np.cumsum(T)
    extras = {}
    k_imp = next(i for i, r in enumerate(ocp.resets) if r is not None)
    if r is not None:
        extras["stationarity"] = float(r.stationarity)  # the KKT residual the solver certified
    if status == PlanStatus.CONVERGED:
        extras["post_impact_object_spin"] = round(float(xs[k_imp][-1 if k_imp > 1 else 0, NQ + G_O]), 4)
        extras["landing_spin"] = round(float(xs[-2][-1, NQ + G_O]), 4)
    return PlanResult(
        task.name,
        solver,
        status,
        int(it),
        float(cost),
        [float(t) for t in T],
        switching_times(ocp, cum),
        float(eqv),
        float(inv),
        float(st),
        msg,
        violated,
        list(task.paper_switching_times),
        xs if status == PlanStatus.CONVERGED else [],
        us if status == PlanStatus.CONVERGED else [],
        extras,
        ocp=ocp,
        solver_result=r,
        xs_any=xs,
        us_any=us,
    )


def flight_ocp(ocp: TaskOCP, **changes) -> TaskOCP:
    """``ocp`` rebuilt with its margins or strike map changed."""
    margins = dataclasses.replace(ocp.margins, **changes.pop("margins", {}))
    return build_ocp(ocp.task, ocp.object_name, ocp.weights, impact_speed=ocp.impact_speed,
                     contact_model="flight", margins=margins,
                     strike_map=changes.pop("strike_map", ocp.strike_map))


def _solve_flight(ocp: TaskOCP, init, max_iter: int, refine_strike: int):
    """IPOPT on the flight model: a continuation over the landing funnel (``funnel_schedule`` of
    ``expert/configs/flight.yaml``, loosest first, each solve warm-started from the last, the OCP's own
    funnel last), then ``refine_strike`` times: measure the plan's own strike in MuJoCo
    (:func:`expert.strike_calibration.measure_plan_strike`), shift the strike map by the difference there
    and solve again from the plan. Returns the OCP finally solved and IPOPT's result (iterations and time
    summed over the solves)."""
    its, secs = 0, 0.0
    for spin0, slope, curv in FlightSettings.load().funnel_schedule:
        o = flight_ocp(ocp, margins={"landing_spin": spin0, "landing_slope": slope,
                                      "landing_curvature": curv})
        r = solve_ipopt(o, init=init, max_iter=max_iter)
        its, secs = its + r.iterations, secs + r.solve_time_s
        if r.success:
            init = (r.xs, r.us, r.durations)
    r = solve_ipopt(ocp, init=init, max_iter=max_iter)
    its, secs = its + r.iterations, secs + r.solve_time_s
    for _ in range(refine_strike if r.success else 0):
        x = r.xs[1][-1]  # the end of the coast: the strike's speed, lift and tilt
        s, w, g = -x[NQ + X_R], x[NQ + Z_R], x[G_R]
        offset = measure_plan_strike(ocp, r.xs, r.us, r.durations) - ocp.strike_map.predict(s, w, g)
        ocp = flight_ocp(ocp, strike_map=ocp.strike_map.shifted(offset))
        r2 = solve_ipopt(ocp, init=(r.xs, r.us, r.durations), max_iter=max_iter)
        its, secs = its + r2.iterations, secs + r2.solve_time_s
        if not r2.success:
            r = r2
            break
        r = r2
    r.iterations, r.solve_time_s = its, secs
    return ocp, r


def durations_in_bounds(result: PlanResult) -> list[float]:
    """A plan's phase durations clamped into the phases' bounds (IPOPT's bound relaxation leaves them up to
    1e-8 relative outside), as a solver :class:`~expert.solver.Problem` accepts them."""
    return [min(max(float(d), ph.t_min), ph.t_max) for d, ph in zip(result.durations, result.ocp.phases,
                                                                    strict=True)]


def switching_times(ocp: TaskOCP, cum) -> list[float]:
    """Table I's four switching times ``t_f`` from the phases' cumulative durations: the pinned model's
    colliding phase takes no time; the flight model's approach is its ``approach`` and ``coast``, its
    rolling phase the ``flight``."""
    c = [float(t) for t in cum]
    return [c[0], c[0], c[1], c[2]] if len(c) == 3 else c[1:]


def required_sticking_friction(ocp: TaskOCP, n_angles: int = 13) -> float:
    """Smallest friction coefficient for which the impact can stick, over every pre-impact state the
    hard terminal equalities of the approach allow.

    Those fix the struck point (``C_r`` at the impact point), the palm's velocity ``[−v, 0, 0]`` and the
    object (at rest, standing); the palm's tilt ``γ_r`` is the only freedom left. The palm does not spin,
    so the velocity of ``C_r`` (and with it the impulse of Eq. 3–4 on the object) does not depend on
    ``γ_r``; the minimum over a grid of tilts is taken all the same, so the result does not rest on that
    argument. If it exceeds the object's ``μ`` every impact slides and the OCP is infeasible.
    """
    body = ocp.body
    lo, hi = -np.pi / 2 + 0.1, np.pi / 2 - 0.1
    need = np.inf
    for g in np.linspace(lo, hi, n_angles):
        x = np.array(ocp.x0, float).copy()
        x[X_R], x[Z_R] = body.impact_palm_pose(float(g))
        x[G_R] = g
        x[NQ:] = 0.0
        x[NQ + X_R] = -(ocp.impact_speed if ocp.impact_speed is not None else ocp.task.impact_speed)
        need = min(need, _sticking_ratio(ocp, x))
    return float(need)


def _impact_infeasible(task: TaskSpec, ocp: TaskOCP, need: float, Ts) -> PlanResult:
    mu = ocp.body.obj.friction
    name = (
        f"impact: sticking impulse |ρ_t| ≤ μ ρ_n (the sticking impulse would need μ ≥ {need:.3f} for every "
        f"admissible impact, object μ = {mu}; the impact slides and the rolling pin of Eq. 5 cannot start)"
    )
    cum = np.cumsum(Ts)
    return PlanResult(
        task.name,
        "ftcddp",
        PlanStatus.INFEASIBLE,
        0,
        float("nan"),
        [float(t) for t in Ts],
        [float(cum[0]), float(cum[0]), float(cum[1]), float(cum[2])],
        float("nan"),
        float("nan"),
        0.0,
        "infeasible before the first iteration: the hard impact conditions admit no sticking impact",
        f"{name} (by {need / mu:.3g})",
        list(task.paper_switching_times),
        ocp=ocp,
    )


def _sticking_ratio(ocp: TaskOCP, x) -> float:
    """``|ρ_t| / ρ_n`` of the sticking (plastic) impulse at pre-impact state ``x``."""
    b = TwoBody(ocp.body.palm, dataclasses.replace(ocp.body.obj, friction=1e6))
    (rx, rz), _, _ = impulse(b, np.asarray(x, float))
    n = np.array([-np.sin(x[G_O]), np.cos(x[G_O])])
    rho = np.array([rx, rz])
    return float(abs(rho @ np.array([n[1], -n[0]])) / (rho @ n))
