"""AL merit round-off and the optional AL settings (near-active Hessian rows, Hestenes-Powell schedule)."""

from fractions import Fraction

import numpy as np
import pytest

from expert.solver import FTCDDP, SolverOptions
from expert.solver.examples import pendulum_problem
from expert.solver.forward import Multipliers, Trajectory, merit


def _traj(g, h):
    return Trajectory(
        X=[np.zeros((2, 1))],
        U=[np.zeros((1, 1))],
        T=np.ones(1),
        l=[np.array([22.0])],
        g=[np.array([[g]])],
        h=[np.array([[h]])],
        lf=np.zeros(1),
        te=[np.zeros(0)],
        bviol=[0.0],
    )


def test_merit_has_no_cancellation_with_large_multipliers():
    lam, mu, c = 6e5, 1e-4, 1e-9  # the size of the catch-low multipliers: mu lam^2 / 2 = 1.8e7
    tr = _traj(c, c)
    mult = Multipliers([np.array([[lam]])], [np.array([[lam]])], [np.zeros(0)])
    F = Fraction
    exact = 22 + 2 * (F(lam) * F(c) + F(c) * F(c) / (2 * F(mu)))
    assert merit(tr, mult, mu) == pytest.approx(float(exact), rel=1e-15, abs=0)
    # an inactive inequality row contributes -mu lam^2 / 2 exactly
    tr = _traj(0.0, -1.0)
    mult = Multipliers([np.zeros((1, 1))], [np.array([[1e-6]])], [np.zeros(0)])
    assert merit(tr, mult, 1e-2) == pytest.approx(22 - 0.5 * 1e-2 * 1e-12, rel=1e-15)


@pytest.mark.parametrize(
    "opts",
    [
        dict(active_margin=1.0),
        dict(al_schedule="powell"),
        dict(al_schedule="powell", active_margin=1.0, max_inner_iterations=50, outer_reset_reg=True),
    ],
)
@pytest.mark.parametrize("case", [dict(omega_max=4.0), dict(power_eq=True), dict(tau_max=4.0, omega_max=3.0)])
def test_al_options_reach_the_default_optimum(opts, case):
    problem = pendulum_problem(N=60, **case)
    ref = FTCDDP(SolverOptions(max_iterations=500)).solve(problem)
    res = FTCDDP(SolverOptions(max_iterations=500, **opts)).solve(problem)
    assert ref.converged and res.converged, res.message
    assert res.feasibility <= 1e-6
    assert abs(res.cost - ref.cost) <= 1e-6 * abs(ref.cost)


def test_al_schedule_is_validated():
    with pytest.raises(ValueError, match="al_schedule"):
        SolverOptions(al_schedule="nope")


def test_lagrangian_gradient_with_the_returned_multipliers_vanishes_at_the_solution():
    from expert.solver.forward import Gains, lagrangian_gradient, rollout

    problem = pendulum_problem(N=60, power_eq=True, tau_max=4.0, omega_max=3.0)
    res = FTCDDP(SolverOptions(max_iterations=500)).solve(problem)
    assert res.converged
    p = problem.phases[0]
    zero = Gains(
        [np.zeros((p.n_knots, p.nu))], [np.zeros((p.n_knots, p.nu, p.nx + 1))], np.zeros(1), [np.zeros(p.nx)]
    )
    traj = rollout(problem, res.xs, res.us, res.durations, zero, 0.0, True)
    mult = Multipliers(res.eq_multipliers, res.ineq_multipliers, res.terminal_multipliers)
    assert lagrangian_gradient(problem, traj, mult) < 1e-5
    # and it measures something: without the multipliers the constrained optimum is not stationary
    none = Multipliers([np.zeros_like(a) for a in mult.eq], [np.zeros_like(a) for a in mult.ineq], mult.te)
    assert lagrangian_gradient(problem, traj, none) > 1e-2
