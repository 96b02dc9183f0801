"""FT-CDDP on the Table I OCPs: the problem it is handed is the one IPOPT solves, infeasibility is named,
every feasible task converges cold from its default guess, and warm shrinking-horizon re-solves start
where they should."""

from types import SimpleNamespace

import numpy as np
import pytest

from expert.ocp import build_ocp, initial_guess, solve_ipopt, to_solver_problem
from expert.plan import constraint_report, plan, required_sticking_friction
from expert.solver import FTCDDP, SolverOptions
from expert.solver.result import SolverResult, SolverStatus

FEASIBLE = ("catch-low", "catch-high", "grasp-low", "grasp-high", "catch-exp")


@pytest.fixture(scope="module")
def catch_high():
    """catch-high's problem, a solver with default options and its cold solution, shared by the warm tests
    (none of them changes either: ``remaining``/``tail`` return new problems and results)."""
    ocp = build_ocp("catch-high")
    X, U, T = initial_guess(ocp)
    prob = to_solver_problem(ocp, durations=T, jit="auto")
    solver = FTCDDP()
    res = solver.solve(prob, init=(X, U))
    assert res.converged
    return prob, solver, res


def test_grasp_exp_is_infeasible_for_ftcddp_with_the_impact_named():
    r = plan("grasp-exp")  # default solver: FT-CDDP
    assert r.status == "infeasible"
    assert "impact: sticking impulse" in r.violated_constraint
    assert r.xs == [] and r.us == []


def test_sticking_friction_needed_by_the_impact_is_below_mu_on_the_feasible_tasks():
    for name in FEASIBLE:
        ocp = build_ocp(name)
        assert required_sticking_friction(ocp) < ocp.body.obj.friction
    ocp = build_ocp("grasp-exp")
    need = required_sticking_friction(ocp)
    assert need == pytest.approx(0.6335, abs=1e-3)
    assert need > ocp.body.obj.friction


@pytest.mark.parametrize("task", FEASIBLE)
def test_every_feasible_task_converges_cold_from_its_default_guess(task):
    """Default options, no continuation, no polish: at most 150 Newton steps (a count, not a time), feasible
    by the plan's own constraint report, stationary by the solver's own KKT test."""
    r = plan(task, jit="auto")
    assert r.status == "converged", r.summary()
    assert r.iterations <= 150, r.iterations
    assert max(v for _, v in constraint_report(r.ocp, r.xs, r.us, r.durations)) <= 1e-6
    assert r.solver_result.stationarity <= 1e-6
    assert r.solver_result.converged


def _lagrangian_gradient(prob, traj, M):
    """Gradient of ``J + λᵀc`` w.r.t. every control (projected on active bounds) and free duration,
    by the adjoint recursion of the single-shooting problem, with IPOPT's duals ``M``."""
    worst, p_next = 0.0, None
    for i in range(prob.n_phases - 1, -1, -1):
        ph = prob.phases[i]
        m, N, nx = ph.model, ph.n_knots, ph.nx
        dt = traj.T[i] / N
        d = m.calc_diff(traj.X[i], traj.U[i], dt, np.zeros((N, m.ng)), np.zeros((N, m.nh)), False)
        td = m.terminal_diff(traj.X[i][-1], dt, np.zeros(m.nte))
        le = M["eq"][i].reshape(N, m.ng)
        li = M["ineq"][i].reshape(N, m.nh)
        p = td.lfy[:nx] + td.tey[:, :nx].T @ M["te"][i]
        gT = td.lfy[nx] + td.tey[:, nx] @ M["te"][i]
        if p_next is not None:
            r = prob.resets[i]
            J = np.eye(nx) if r is None else r.diff(traj.X[i][-1], False)[1]
            p = p + J.T @ p_next
        for n in range(N - 1, -1, -1):
            gz = d.lz[n] + d.gz[n].T @ le[n] + d.hz[n].T @ li[n] + d.fz[n].T @ p
            gu, u = gz[nx + 1 :], traj.U[i][n]
            gu = np.where((u >= ph.u_ub - 1e-7) & (gu < 0) | (u <= ph.u_lb + 1e-7) & (gu > 0), 0.0, gu)
            worst = max(worst, float(np.abs(gu).max()))
            gT += gz[nx]
            p = gz[:nx]
        gT /= N
        at_bound = (traj.T[i] <= ph.t_min + 1e-7 and gT > 0) or (traj.T[i] >= ph.t_max - 1e-7 and gT < 0)
        if ph.free and not at_bound:
            worst = max(worst, abs(gT))
        p_next = p
    return worst


def test_ipopt_optimum_is_a_kkt_point_of_the_problem_ftcddp_is_given():
    """Same dynamics, costs, constraints, resets and durations: IPOPT's solution and duals make the
    Lagrangian of FT-CDDP's problem stationary."""
    ocp = build_ocp("catch-low")
    ri = solve_ipopt(ocp)
    assert ri.success
    T = np.array([min(max(d, p.t_min), p.t_max) for d, p in zip(ri.durations, ocp.phases, strict=True)])
    prob = to_solver_problem(ocp, T)
    traj = SimpleNamespace(X=ri.xs, U=ri.us, T=T)
    assert _lagrangian_gradient(prob, traj, ri.multipliers) < 1e-5  # IPOPT stops at ~3e-6 (dJ/dT)
    # without the duals the same point is far from stationary: the multipliers carry the problem
    M0 = {k: [np.zeros_like(a) for a in v] for k, v in ri.multipliers.items()}
    assert _lagrangian_gradient(prob, traj, M0) > 1.0


def test_ftcddp_started_at_ipopts_optimum_certifies_it():
    """Started at IPOPT's primal point and duals (grasp-high), FT-CDDP certifies a KKT point at IPOPT's cost
    (IPOPT relaxes its bounds by 1e-9; the multipliers times that relaxation are what separates the costs)."""
    ocp = build_ocp("grasp-high")
    ri = solve_ipopt(ocp)
    assert ri.success
    T = np.array([min(max(d, p.t_min), p.t_max) for d, p in zip(ri.durations, ocp.phases, strict=True)])
    prob = to_solver_problem(ocp, T)
    M, ph = ri.multipliers, prob.phases
    init = SolverResult(
        status=SolverStatus.CONVERGED,
        message="IPOPT",
        xs=ri.xs,
        us=ri.us,
        k=[np.zeros((p.n_knots, p.nu)) for p in ph],
        K=[np.zeros((p.n_knots, p.nu, p.nx + 1)) for p in ph],
        durations=T,
        eq_multipliers=[M["eq"][i].reshape(p.n_knots, -1) for i, p in enumerate(ph)],
        ineq_multipliers=[np.maximum(M["ineq"][i].reshape(p.n_knots, -1), 0.0) for i, p in enumerate(ph)],
        terminal_multipliers=[np.asarray(M["te"][i]) for i in range(len(ph))],
        cost=ri.cost,
        max_eq_violation=0.0,
        max_ineq_violation=0.0,
        stationarity=0.0,
        iterations=0,
        solve_time_s=0.0,
        penalty=1e-7,
    )
    r = FTCDDP(SolverOptions(max_iterations=30)).solve(prob, init=init)
    assert r.converged, r.message
    assert r.iterations <= 10
    assert abs(r.cost - ri.cost) <= 1e-5 * abs(ri.cost)


def test_warm_shrinking_horizon_resolve_at_the_optimum_returns_it(catch_high):
    """The remaining horizon 30 ms into the approach, solved once; re-solved from its own solution it is
    certified again within two iterations and does not move."""
    prob, solver, res = catch_high
    t = 0.03
    sub = prob.remaining(t, res.remaining(t).xs[0][0])
    first = solver.solve(sub, init=res.remaining(t))
    assert first.converged, first.message
    again = solver.solve(sub, init=first)
    assert again.converged and again.iterations <= 2
    assert abs(again.cost - first.cost) <= 1e-9 * abs(first.cost)
    # within the tolerance both solves were certified to (tol_feasibility = tol_stationarity = 1e-6)
    np.testing.assert_allclose(again.durations, first.durations, rtol=0, atol=1e-6)


def test_shrinking_horizon_enters_the_next_phase_after_its_reset(catch_high):
    """10 ms into the rolling phase (the approach and its impact behind): the warm start keeps the later
    phases' plan and the re-solve from the planned state converges near it (not in one iteration: with
    ``dt = T / N`` the remaining duration's optimality condition is not the tail of the full plan's)."""
    prob, solver, res = catch_high
    init = res.remaining(0.01, phase=1)
    assert len(init.us) == len(init.durations) == 2
    np.testing.assert_allclose(init.durations, [res.durations[1] - 0.01, res.durations[2]])
    np.testing.assert_array_equal(init.us[1], res.us[2])
    sub = prob.remaining(0.01, init.xs[0][0], phase=1)
    r = solver.solve(sub, init=init)
    assert r.converged, r.message
    assert abs(r.durations[0] - (res.durations[1] - 0.01)) <= 1e-3
    assert abs(r.durations[1] - res.durations[2]) <= 5e-3


def test_the_plans_tails_are_re_certified_at_once(catch_high):
    """On the plan's own grid with its durations committed (``Problem.tail``), what is left of a Table I
    plan anywhere in any phase is already optimal: one iteration (the free-duration shrinking horizon of
    :meth:`Problem.remaining` is not, see the solver notes)."""
    prob, solver, res = catch_high
    for phase, knots in ((0, 3), (0, 15), (1, 0), (1, 10), (2, 5), (2, 20)):
        init = res.tail(phase, knots)
        r = solver.solve(prob.tail(phase, knots, init.xs[0][0], res.durations), init=init)
        assert r.converged and r.iterations <= 1, (phase, knots, r.message)
        np.testing.assert_allclose(r.xs[-1][-1], res.xs[-1][-1], atol=1e-6)  # the same end state
