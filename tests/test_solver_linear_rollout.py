"""Linear rollout (``SolverOptions(rollout="linear")``, multiple-shooting SQP): the trial states are the
Riccati sweep's linear prediction, never a nonlinear rollout; from an inconsistent state guess the
defects close and the solver reaches the optimum IPOPT finds from the same guess."""

import numpy as np
import pytest

import expert.solver.ftcddp as ftcddp_module
from expert.solver import FTCDDP, SolverOptions, transcribe_ipopt
from expert.solver.examples import impact_problem, pendulum_problem
from expert.solver.forward import l1_gaps, merit
from expert.solver.ftcddp import _full_mu
from tests.test_solver_multiple_shooting import _gaps, _impact_guess, _pendulum_guess


def _no_rollout(*args, **kwargs):
    raise AssertionError("rollout='linear' must not roll the nonlinear dynamics out")


def test_linear_trial_is_the_linearised_step_and_its_slope_is_the_merit_derivative():
    problem = pendulum_problem(N=60, power_eq=True)
    X, U = _pendulum_guess(problem)
    s = FTCDDP(SolverOptions(rollout="linear", hessian="gauss_newton"))
    traj, mult, mu = s._initial(problem, (X, U))
    mus = _full_mu(mult, mu)
    bw = s._backward(problem, traj, mult, mus, 0.0, False)
    c0 = l1_gaps(traj)
    assert c0 > 1.0
    _, slope = s._linear_trial(problem, traj, bw, 1.0)
    a = 1e-6
    cand, slope_a = s._linear_trial(problem, traj, bw, a)
    assert slope_a == pytest.approx(a * slope, rel=1e-12)  # the trial is linear in alpha
    fd = (merit(cand, mult, mus) - merit(traj, mult, mus)) / a
    assert fd == pytest.approx(slope, rel=1e-4)
    # the linearised defects of the trial are (1 - alpha) gap: the l1 term falls at the rate sum|gap|
    assert (l1_gaps(cand) - c0) / a == pytest.approx(-c0, rel=1e-4)


@pytest.mark.parametrize(
    "name, problem, guess",
    [
        ("pendulum", pendulum_problem(N=60), _pendulum_guess),
        ("impact_2phase", impact_problem((30, 30)), _impact_guess),
    ],
)
def test_linear_rollout_from_an_infeasible_state_guess_reaches_ipopts_optimum(
    name, problem, guess, monkeypatch
):
    X, U = guess(problem)
    T = problem.durations()
    assert _gaps(problem, X, U, T) > 0.1  # the guess is not a trajectory of its controls
    ref = transcribe_ipopt(problem).solve(X, U, T)
    assert ref.success, ref.status
    monkeypatch.setattr(ftcddp_module, "rollout", _no_rollout)
    res = FTCDDP(SolverOptions(max_iterations=100, rollout="linear")).solve(problem, (X, U))
    assert res.converged, res.message
    assert res.history[0].feasibility > 0.1  # it started from the gapped guess
    assert max(h.gap for h in res.history) > 0.1
    assert _gaps(problem, res.xs, res.us, res.durations) <= 1e-8
    assert res.max_eq_violation <= 1e-6 and res.max_ineq_violation <= 1e-6
    assert abs(res.cost - ref.cost) <= 1e-6 * abs(ref.cost), (res.cost, ref.cost)
    np.testing.assert_allclose(res.durations, ref.durations, atol=1e-4)


def test_linear_rollout_option_is_checked():
    with pytest.raises(ValueError, match="rollout"):
        SolverOptions(rollout="affine")
    with pytest.raises(ValueError, match="multiple_shooting"):
        SolverOptions(rollout="linear", multiple_shooting=True)
