"""Newton-KKT polish (``expert.solver.polish``): a KKT point of the very OCP FT-CDDP solves, checked
against IPOPT's optimum (an independent NLP solver) and by the solver's own adjoint."""

import casadi as ca
import numpy as np
import pytest

from dyngrasp_env.tasks import get_task
from expert.ocp import build_ocp, initial_guess, solve_ipopt, to_solver_problem
from expert.plan import plan
from expert.solver import FTCDDP, CasadiActionModel, Phase, Problem, SolverOptions, transcribe_ipopt
from expert.solver.forward import Multipliers
from expert.solver.polish import newton_polish


def _twin_bound_problem(N: int = 20, free_time: bool = True) -> Problem:
    """A double integrator that wants u = 3 under the same bound written twice, ``u <= 1`` and
    ``2u <= 2``; ``free_time``: a terminal cost on the position and a free duration in [0.5, 2]."""
    x, u, dt = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("dt")
    model = CasadiActionModel(
        x,
        u,
        dt,
        x_next=ca.vertcat(x[0] + dt * x[1], x[1] + dt * u[0]),
        running_cost=dt * 0.5 * ((u[0] - 3.0) ** 2 + x[1] ** 2),
        ineq=ca.vertcat(u[0] - 1.0, 2.0 * u[0] - 2.0),
        terminal_cost=10.0 * (x[0] - 0.3) ** 2 if free_time else None,
        name="twin_bound",
    )
    bounds = {"t_min": 0.5, "t_max": 2.0} if free_time else {}
    return Problem([0.0, 0.0], [Phase(model, n_knots=N, duration=1.0, **bounds)])


def test_warm_start_goes_through_the_polish_first():
    """A converged result shifted one knot (receding horizon) is re-solved by the Newton-KKT polish alone
    (no AL iteration), to the optimum IPOPT finds from the same guess and to the one the AL loop finds
    with ``polish_warm=False``; the result carries feedback gains of the polished point."""
    prob = _twin_bound_problem()
    opts = SolverOptions(polish=True, tol_feasibility=1e-8, tol_stationarity=1e-8)
    res = FTCDDP(opts).solve(prob)
    assert res.converged, res.message
    x0 = res.xs[0][1] + np.array([1e-3, 0.0])
    init = res.shifted(1, mode="time")
    warm = FTCDDP(opts).solve(prob.with_x0(x0), init=init)
    assert warm.converged, warm.message
    assert warm.iterations == 0 and warm.message.startswith("warm start: Newton-KKT polish")
    al = FTCDDP(SolverOptions(polish=True, polish_warm=False, tol_feasibility=1e-8, tol_stationarity=1e-8))
    ref_al = al.solve(prob.with_x0(x0), init=init)
    assert ref_al.converged and ref_al.iterations > 0
    ref = transcribe_ipopt(prob.with_x0(x0)).solve(init.xs, init.us, init.durations)
    assert ref.success
    assert warm.cost == pytest.approx(ref.cost, rel=1e-7)
    assert warm.cost == pytest.approx(ref_al.cost, rel=1e-7)
    np.testing.assert_allclose(warm.durations, ref.durations, atol=1e-6)
    assert np.isfinite(warm.K[0]).all() and np.abs(warm.K[0]).max() > 0


def test_ratio_test_and_dependent_rows_on_a_degenerate_bound():
    """A double integrator that wants u = 3 under the same bound written twice, ``u <= 1`` and
    ``2u <= 2`` (LICQ fails on the whole arc: with both rows the KKT matrix is singular).  From u = 0,
    where no row is active, the polish must find the arc and the multipliers: IPOPT's optimum (u = 1
    everywhere), signed multipliers that satisfy the adjoint's stationarity.  (The polish before the ratio
    test and the dependent-row release passes this too -- exact twins are solvable with its 1e-14 dual
    block; the Table I tests below are the ones it fails.)"""
    N = 20
    prob = _twin_bound_problem(N, free_time=False)
    X, U = [np.zeros((N + 1, 2))], [np.zeros((N, 1))]
    mult = Multipliers([np.zeros((N, 0))], [np.zeros((N, 2))], [np.zeros(0)])
    p = newton_polish(prob, X, U, np.array([1.0]), mult)
    assert p.converged, p.message
    ref = transcribe_ipopt(prob).solve(X, U)
    assert ref.success
    np.testing.assert_allclose(p.U[0], 1.0, atol=1e-9)
    np.testing.assert_allclose(p.U[0], ref.us[0], atol=1e-6)
    assert p.traj.cost() == pytest.approx(ref.cost, rel=1e-7)
    assert p.feasibility <= 1e-10 and p.stationarity <= 1e-8
    lam = p.mult.ineq[0]
    assert lam.min() >= 0.0
    # one row of each twin pair carries the multiplier: lam_1 + 2 lam_2 > 0 at every knot
    assert (lam[:, 0] + 2 * lam[:, 1]).min() > 0.0


def test_polish_started_at_ipopts_optimum_certifies_it():
    """catch-exp: IPOPT's point (violations <= 1e-9, its interior-point duals) polished on its active set
    becomes an exact KKT point with IPOPT's cost and durations."""
    ocp = build_ocp(get_task("catch-exp"))
    Xs, Us, Ts = initial_guess(ocp)
    prob = to_solver_problem(ocp, durations=Ts)
    ri = solve_ipopt(ocp, init=(Xs, Us, Ts))
    assert ri.success
    d = ri.multipliers
    shape = [p.n_knots for p in prob.phases]
    mult = Multipliers(
        [np.asarray(a).reshape(n, -1) for a, n in zip(d["eq"], shape, strict=True)],
        [np.asarray(a).reshape(n, -1) for a, n in zip(d["ineq"], shape, strict=True)],
        [np.asarray(a) for a in d["te"]],
    )
    p = newton_polish(prob, ri.xs, ri.us, np.array(ri.durations), mult)
    assert p.converged, p.message
    assert p.feasibility <= 1e-10
    assert p.stationarity <= 1e-8  # the solver's adjoint, with the polish's multipliers
    assert p.traj.cost() == pytest.approx(ri.cost, rel=1e-6)
    np.testing.assert_allclose(p.T, ri.durations, atol=1e-6)
    # inequality multipliers are signed (h <= 0 rows: lam >= 0) and vanish off the active rows
    for i, ph in enumerate(prob.phases):
        lam = p.mult.ineq[i]
        assert lam.min() >= -1e-6
        h = ph.model.evaluate(p.X[i], p.U[i], p.T[i] / ph.n_knots)[3]
        assert np.abs(lam * h).max() <= 1e-8


@pytest.mark.parametrize("task", ["grasp-high", "catch-high", "catch-exp"])
def test_ftcddp_cold_start_converges_through_the_polish(task):
    """The AL loop of FT-CDDP ends 4e-7 - 1e-6 feasible but not stationary (on catch-high and catch-exp
    not even near a KKT point: least-squares multipliers leave |dL| 0.2-0.5); the polish turns that end
    point into the optimum IPOPT finds: same switching times, cost up to 5.5e-6 above IPOPT's, which
    relaxes its inequality bounds by 1e-9 (grasp-high: the corner row's multiplier 5e4 times 1e-9)."""
    rd = plan(task, solver="ftcddp")
    ri = plan(task, solver="ipopt")
    assert rd.status == "converged", rd.message
    assert "Newton-KKT polish" in rd.message and rd.extras["polish_newton_steps"] > 0
    # plan's own constraint report (dynamics defects, linkage, cones, bounds, terminal rows)
    assert max(rd.max_eq_violation, rd.max_ineq_violation) <= 1e-9
    np.testing.assert_allclose(rd.phase_end_times, ri.phase_end_times, atol=1e-6)
    assert rd.cost == pytest.approx(ri.cost, rel=1e-5)
    assert rd.cost >= ri.cost - 1e-9  # exactly feasible cannot beat the relaxed optimum


def test_polish_starts_from_the_last_nearly_feasible_iterate_when_the_al_drifts_away():
    """catch-exp with 1100 AL iterations: the AL's violation climbs back from 4e-7 (iteration ~1000) to
    7e-5 at its end, above polish_feasibility; the polish then starts from the last AL iterate within it
    and still reaches IPOPT's optimum."""
    rd = plan("catch-exp", solver="ftcddp", max_iterations=1100)
    ri = plan("catch-exp", solver="ipopt")
    assert rd.status == "converged", rd.message
    assert "Newton-KKT polish (from iteration" in rd.message
    assert max(rd.max_eq_violation, rd.max_ineq_violation) <= 1e-9
    np.testing.assert_allclose(rd.phase_end_times, ri.phase_end_times, atol=1e-6)
    assert rd.cost == pytest.approx(ri.cost, rel=1e-6)


def test_condensed_dependency_check_releases_what_a_dense_qr_of_the_whole_jacobian_releases():
    """The polish tests the working set for linearly dependent rows on the rows condensed onto controls and
    durations (dynamics and links eliminated).  Reference: the unpivoted dense QR of the whole Jacobian in
    the same row order (equalities, then inequalities by decreasing multiplier), on catch-exp at IPOPT's
    optimum with IPOPT's active set (zero contact forces: both cone sides and the normal-force bound)."""
    import scipy.linalg as sl

    from expert.solver.polish import _KKT, _Active, _drop_dependent, _initial_duals, _Layout

    ocp = build_ocp(get_task("catch-exp"))
    Xs, Us, Ts = initial_guess(ocp)
    prob = to_solver_problem(ocp, durations=Ts)
    ri = solve_ipopt(ocp, init=(Xs, Us, Ts))
    assert ri.success
    T = np.array(ri.durations)
    act = _Active([], [], [], [])
    for i, ph in enumerate(prob.phases):
        h = ph.model.evaluate(ri.xs[i], ri.us[i], T[i] / ph.n_knots)[3]
        act.h.append(h > -1e-7)
        act.ub.append(np.isfinite(ph.u_ub)[None, :] & (ri.us[i] >= ph.u_ub[None, :] - 1e-7))
        act.lb.append(np.isfinite(ph.u_lb)[None, :] & (ri.us[i] <= ph.u_lb[None, :] + 1e-7))
        act.T.append(1 if T[i] >= ph.t_max - 1e-7 else -1 if T[i] <= ph.t_min + 1e-7 else 0)
    lay = _Layout(prob)
    K = _KKT(prob, lay, lay.pack(ri.xs, ri.us, T), T, act, None, False)
    y = _initial_duals(K)
    kinds = np.empty(K.m, object)
    for _, kind, s in K.blocks:
        kinds[s] = kind
    isin = np.isin(kinds, ["h", "ub", "lb", "Tb"])
    ineq = np.nonzero(isin)[0]
    order = np.concatenate([np.nonzero(~isin)[0], ineq[np.argsort(-y[ineq], kind="stable")]])
    R = sl.qr(K.A[order].toarray().T, mode="r")[0]
    dg = np.abs(np.diag(R))
    expected = sorted(K.keys[j] for j in order[dg < 1e-8 * dg.max()] if isin[j])
    assert len(expected) >= 2  # the degenerate vertices are there
    before = {K.keys[j] for j in ineq}
    assert _drop_dependent(K, y, act) == len(expected)
    after = set(_KKT(prob, lay, lay.pack(ri.xs, ri.us, T), T, act, None, False).keys)
    assert sorted(before - after) == expected
