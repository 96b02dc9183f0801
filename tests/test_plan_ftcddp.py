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
