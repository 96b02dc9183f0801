"""Multiple shooting (FDDP-style gaps): started from an inconsistent state guess, the gaps close and the
solver reaches the optimum IPOPT finds from the same guess; the FDDP merit model is exact on an LQ."""

import numpy as np
import pytest

from expert.solver import FTCDDP, SolverOptions, transcribe_ipopt
from expert.solver.examples import impact_problem, lq_problem, pendulum_problem
from expert.solver.forward import merit, rollout
from expert.solver.ftcddp import _expected_change, _full_mu


def _gaps(problem, xs, us, T):
    """Largest defect of a result: dynamics inside the phases, x0 and the reset maps between them."""
    worst = float(np.abs(xs[0][0] - problem.x0).max())
    for i, ph in enumerate(problem.phases):
        f = ph.model.evaluate(xs[i], us[i], T[i] / ph.n_knots)[0]
        worst = max(worst, float(np.abs(f - xs[i][1:]).max()))
        if i:
            r = problem.resets[i - 1]
            start = xs[i - 1][-1] if r is None else r(xs[i - 1][-1])
            worst = max(worst, float(np.abs(start - xs[i][0]).max()))
    return worst


def _pendulum_guess(problem):
    """A swing-up ramp in theta at constant speed, zero torque: far from any rollout of its controls."""
    ph = problem.phases[0]
    s = np.linspace(0.0, 1.0, ph.n_knots + 1)
    X = np.stack([np.pi * s, np.full_like(s, np.pi / ph.duration)], axis=1)
    return [X], [np.zeros((ph.n_knots, ph.nu))]


def _impact_guess(problem):
    """Straight lines to the wall and back, ignoring the reset map (a gap at the impact too)."""
    Xs, Us = [], []
    for i, ph in enumerate(problem.phases):
        s = np.linspace(0.0, 1.0, ph.n_knots + 1)
        if i == 0:
            X = np.stack([s, np.ones_like(s)], axis=1)
        else:
            X = np.stack([1.0 - 0.6 * s, np.full_like(s, -0.6), np.ones_like(s)], axis=1)
        Xs.append(X)
        Us.append(np.zeros((ph.n_knots, ph.nu)))
    return Xs, Us


def test_fddp_merit_model_is_exact_on_an_lq_problem_for_every_step():
    problem = lq_problem(20)[0]
    rng = np.random.default_rng(3)
    X, U = [rng.normal(size=(21, 4))], [rng.normal(size=(20, 2))]
    s = FTCDDP(SolverOptions(multiple_shooting=True))
    traj, mult, mu = s._initial(problem, (X, U))
    assert traj.max_gap() > 1.0
    mus = _full_mu(mult, mu)
    bw = s._backward(problem, traj, mult, mus, 0.0, True)
    phi = merit(traj, mult, mus)
    for alpha in (1.0, 0.5, 0.25, 0.1, 0.01):
        cand = rollout(problem, traj.X, traj.U, traj.T, bw.gains, alpha, True, traj.gaps)
        assert cand.max_gap() == pytest.approx((1.0 - alpha) * traj.max_gap(), rel=1e-12)
        actual = merit(cand, mult, mus) - phi
        assert _expected_change(bw, traj, cand, alpha) == pytest.approx(actual, rel=1e-9, abs=1e-9)
    res = s.solve(problem, (X, U))
    ref = FTCDDP().solve(problem)
    assert res.converged and res.iterations <= 3
    assert res.cost == pytest.approx(ref.cost, rel=1e-10)


@pytest.mark.parametrize(
    "name, problem, guess",
    [
        ("pendulum", pendulum_problem(N=60), _pendulum_guess),
        ("pendulum+equality", pendulum_problem(N=60, power_eq=True), _pendulum_guess),
        ("impact_2phase", impact_problem((30, 30)), _impact_guess),
        ("impact_3phase", impact_problem((30, 30, 30), three_phases=True), _impact_guess),
    ],
)
def test_multiple_shooting_from_an_infeasible_state_guess_reaches_ipopts_optimum(name, problem, guess):
    X, U = guess(problem)
    T = problem.durations()
    assert _gaps(problem, X, U, T) > 0.1  # the guess is not a trajectory of its controls
    ref = transcribe_ipopt(problem).solve(X, U, T)  # IPOPT from the same states and controls
    assert ref.success, ref.status
    res = FTCDDP(SolverOptions(max_iterations=500, multiple_shooting=True)).solve(problem, (X, U))
    assert res.converged, res.message
    assert res.history[0].feasibility > 0.1  # it started from the gapped guess, not from a rollout
    assert _gaps(problem, res.xs, res.us, res.durations) <= 1e-8
    assert res.max_eq_violation <= 1e-6 and res.max_ineq_violation <= 1e-6
    assert abs(res.cost - ref.cost) <= 1e-6 * abs(ref.cost), (res.cost, ref.cost)
    np.testing.assert_allclose(res.durations, ref.durations, atol=1e-4)
