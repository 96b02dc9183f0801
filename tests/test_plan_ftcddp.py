"""FT-CDDP on the Table I OCPs: the problem it is handed is the one IPOPT solves, infeasibility is named."""

import numpy as np
import pytest

from expert.ocp import build_ocp, solve_ipopt, to_solver_problem
from expert.plan import plan, required_sticking_friction
from expert.solver.forward import Gains, rollout


def test_grasp_exp_is_infeasible_for_ftcddp_with_the_impact_named():
    r = plan("grasp-exp")  # default solver: FT-CDDP
    assert r.status == "infeasible"
    assert "impact: sticking impulse" in r.violated_constraint
    assert r.xs == [] and r.us == []


def test_sticking_friction_needed_by_the_impact_is_below_mu_on_the_feasible_tasks():
    for name in ("catch-low", "catch-high", "grasp-low", "grasp-high", "catch-exp"):
        ocp = build_ocp(name)
        assert required_sticking_friction(ocp) < ocp.body.obj.friction
    ocp = build_ocp("grasp-exp")
    need = required_sticking_friction(ocp)
    assert need == pytest.approx(0.6335, abs=1e-3)
    assert need > ocp.body.obj.friction


def _lagrangian_gradient(prob, traj, M):
    """Gradient of ``J + λᵀc`` w.r.t. every control (projected on active bounds) and free duration,
    by the adjoint recursion of the single-shooting problem FT-CDDP sees, with IPOPT's duals ``M``."""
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
    Lagrangian of FT-CDDP's (single-shooting) problem stationary; FT-CDDP's failures are its own."""
    ocp = build_ocp("catch-low")
    ri = solve_ipopt(ocp)
    assert ri.success
    T = np.array([min(max(d, p.t_min), p.t_max) for d, p in zip(ri.durations, ocp.phases, strict=True)])
    prob = to_solver_problem(ocp, T)
    zero = Gains(
        [np.zeros((p.n_knots, p.nu)) for p in prob.phases],
        [np.zeros((p.n_knots, p.nu, p.nx + 1)) for p in prob.phases],
        np.zeros(prob.n_phases),
        [np.zeros(p.nx) for p in prob.phases],
    )
    traj = rollout(prob, ri.xs, ri.us, T, zero, 0.0, True)
    for a, b in zip(traj.X, ri.xs, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)  # the rollout reproduces IPOPT's states
    assert _lagrangian_gradient(prob, traj, ri.multipliers) < 1e-5  # IPOPT stops at ~3e-6 (dJ/dT)
    # without the duals the same point is far from stationary: the multipliers carry the problem
    M0 = {k: [np.zeros_like(a) for a in v] for k, v in ri.multipliers.items()}
    assert _lagrangian_gradient(prob, traj, M0) > 1.0


def test_ftcddp_started_at_ipopts_kkt_pair_keeps_it():
    """Local consistency on a Table I OCP (grasp-high): started at IPOPT's optimum with IPOPT's duals and a
    moderate penalty, full DDP keeps the point (feasible to 1e-6, IPOPT's cost to 1e-7 relative).  It does
    not certify it: its KKT measure stalls at ~5e-5 (README, "What blocks it"), so no status is asserted."""
    from expert.solver import FTCDDP, SolverOptions
    from expert.solver.result import SolverResult, SolverStatus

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
        penalty=1e-4,
        duration_gains=[np.zeros(p.nx) for p in ph],
    )
    opts = SolverOptions(max_iterations=20, hessian="exact", al_schedule="powell", active_margin=1.0)
    r = FTCDDP(opts).solve(prob, init=init)
    # the single-shooting rollout of IPOPT's controls alone is off by ~9e-6 (the held object is unstable
    # open loop: ~1.6x per knot over the 25 grasp knots); the feedback law brings it back
    assert r.feasibility <= 1e-6
    assert abs(r.cost - ri.cost) <= 1e-7 * abs(ri.cost)
    assert r.stationarity < 1e-3
