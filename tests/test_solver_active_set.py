"""``SolverOptions(inner_model="active_set")``: primal-dual active set on the LQ subproblem of each step."""

import numpy as np
import pytest

from expert.solver import FTCDDP, SolverOptions, transcribe_ipopt
from expert.solver.examples import pendulum_problem
from expert.solver.ftcddp import _full_mu

N = 300  # the benchmark's size (benchmarks/ddp_vs_ipopt.py), where the arc has to migrate far
TOL = 1e-6
# measured iteration counts (deterministic): (active_set cold, default cold, active_set warm, default warm)
CASES = {
    "state_ineq": (dict(omega_max=4.0), 27, 62, 5, 6),
    "bounds+state": (dict(tau_max=4.0, omega_max=3.0), 37, 46, 14, 16),
}


def _opts(**kw) -> SolverOptions:
    kw = {"max_iterations": 500, "tol_cost": 1e-9, "tol_feasibility": TOL, "tol_stationarity": TOL, **kw}
    return SolverOptions(**kw)


@pytest.mark.parametrize("case", list(CASES))
def test_active_set_reaches_ipopt_optimum_in_fewer_iterations(case):
    kw, it_as, it_al, warm_as, warm_al = CASES[case]
    problem = pendulum_problem(N=N, **kw)
    default = FTCDDP(_opts())
    solver = FTCDDP(_opts(inner_model="active_set"))
    res, ref_ddp = solver.solve(problem), default.solve(problem)
    guess = default._initial(problem, None)[0]
    ref = transcribe_ipopt(problem, tol=TOL, constr_viol_tol=TOL).solve(guess.X, guess.U, problem.durations())
    assert ref.success, ref.status
    assert res.converged and ref_ddp.converged, res.message
    assert res.max_eq_violation <= TOL and res.max_ineq_violation <= TOL
    assert abs(res.cost - ref.cost) <= 1e-6 * abs(ref.cost)
    assert res.iterations <= it_as < ref_ddp.iterations == it_al
    # receding horizon: one knot later, warm start from the shifted result
    new = problem.with_x0(res.xs[0][1])
    warm = solver.solve(new, init=res.shifted(1, mode="knots"))
    warm_ref = default.solve(new, init=ref_ddp.shifted(1, mode="knots"))
    assert warm.converged and warm_ref.converged, warm.message
    assert warm.max_ineq_violation <= TOL
    assert abs(warm.cost - warm_ref.cost) <= 1e-6 * abs(warm_ref.cost)
    assert warm.iterations <= warm_as < warm_ref.iterations == warm_al


def test_first_sweep_is_the_default_model_and_the_loop_ends_on_its_own_piece():
    """On the current piece the sweep is the default one (same gains, same model change); from the initial
    guess the loop ends on the piece its own linear prediction activates (a fixed point of the active-set
    map, 12 sweeps here; from later iterates full-step PDAS can cycle, hence active_set_max and the
    fallback to the plain step)."""
    problem = pendulum_problem(N=N, omega_max=4.0)
    solver = FTCDDP(_opts(inner_model="active_set", active_set_max=100))
    # a point with an active arc: one default step from the initial guess
    res = FTCDDP(_opts(max_iterations=1)).solve(problem)
    traj, mult, mu = solver._initial(problem, (None, res.us))
    mus = _full_mu(mult, mu)
    assert np.any(traj.h[0] > 0.0)
    plain = solver._backward(problem, traj, mult, mus, 0.0, True)
    act = solver._piece(traj, mult, mus, traj.h)
    first = solver._backward(problem, traj, mult, mus, 0.0, True, act)
    np.testing.assert_allclose(first.gains.k[0], plain.gains.k[0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(first.gains.K[0], plain.gains.K[0], rtol=1e-12, atol=1e-14)
    assert first.dV1 == pytest.approx(plain.dV1, rel=1e-12)
    last = solver._active_set_step(problem, traj, mult, mus, 0.0, True, first)
    assert last.grad_max == plain.grad_max  # stopping measures stay those of the current point
    # from the initial guess (nothing active): the unconstrained step overshoots, the loop finds the arc
    traj, mult, mu = solver._initial(problem, None)
    mus = _full_mu(mult, mu)
    act = solver._piece(traj, mult, mus, traj.h)
    assert not act[0].any()
    first = solver._backward(problem, traj, mult, mus, 0.0, True, act)
    last = solver._active_set_step(problem, traj, mult, mus, 0.0, True, first)
    assert last.act[0].sum() > 10  # the step's own arc
    pred = solver._piece(traj, mult, mus, solver._predict_h(problem, traj, last))
    np.testing.assert_array_equal(pred[0], last.act[0])
    assert last.dV1 + last.dV2 < 0.0  # a descent step on the piecewise-quadratic model


def test_active_set_changes_nothing_without_inequality_rows():
    problem = pendulum_problem(N=60, power_eq=True)
    a = FTCDDP(_opts()).solve(problem)
    b = FTCDDP(_opts(inner_model="active_set")).solve(problem)
    assert a.iterations == b.iterations and a.cost == b.cost


def test_inner_model_is_validated():
    with pytest.raises(ValueError, match="inner_model"):
        SolverOptions(inner_model="nope")
