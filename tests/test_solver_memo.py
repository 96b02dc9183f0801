"""Derivative evaluations at an unchanged point are reused (``Fast(memo=True)``), with identical outputs."""

from __future__ import annotations

import casadi as ca
import numpy as np

from expert.solver import FTCDDP, SolverOptions
from expert.solver import examples as ex
from expert.solver._fast import Fast


def test_fast_memo_reuses_only_equal_arguments() -> None:
    x, w = ca.SX.sym("x", 3), ca.SX.sym("w")
    fun = ca.Function("f", [x, w], [ca.vertcat(ca.sin(x) * w, ca.sumsqr(x))])
    f = Fast(fun, memo=True)
    a = np.array([0.1, -0.2, 0.3])
    ref = np.array(fun(a, 2.0)).ravel()  # casadi's own evaluation (DM path)
    np.testing.assert_array_equal(f(a, 2.0)[0], ref)
    np.testing.assert_array_equal(f(a.copy(), 2.0)[0], ref)
    assert f.evaluations == 1  # same arguments: no second evaluation
    b = a.copy()
    b[2] += 1e-15
    np.testing.assert_array_equal(f(b, 2.0)[0], np.array(fun(b, 2.0)).ravel())
    np.testing.assert_array_equal(f(b, 3.0)[0], np.array(fun(b, 3.0)).ravel())
    assert f.evaluations == 3  # any changed argument evaluates again
    nan = np.array([np.nan, 0.0, 0.0])
    f(nan, 3.0)
    f(nan, 3.0)
    assert f.evaluations == 5  # NaN never compares equal
    g = Fast(fun)  # default: no memo
    g(a, 2.0)
    g(a, 2.0)
    assert g.evaluations == 2


def test_affine_constraints_make_the_derivatives_independent_of_the_weights() -> None:
    """With affine constraints the multiplier weights cannot change the derivative output, so the solver
    passes zeros (and an outer AL update hits the memo); the output equals the direct evaluation."""
    aff = ex.pendulum_problem(N=20, omega_max=4.0).phases[0].model  # h = +-omega - 4: affine
    curved = ex.pendulum_problem(N=20, power_eq=True).phases[0].model  # g = omega * tau - ...: bilinear
    assert not aff._w_matters and curved._w_matters
    rng = np.random.default_rng(0)
    X, U = rng.normal(size=(21, 2)), rng.normal(size=(20, aff.nu))
    wg, wh = np.zeros((20, aff.ng)), rng.normal(size=(20, aff.nh))
    raw, _ = aff.calc_diff_raw(X, U, 0.05, wg, wh, True)
    direct = np.array(aff._deriv2.map(20)(X[:20].T, U.T, 0.05, wg.T, wh.T)).T
    np.testing.assert_allclose(raw, direct, rtol=1e-13, atol=1e-13)


def test_solve_is_unchanged_by_the_memo() -> None:
    """The state-inequality pendulum (rejected steps and outer updates re-evaluate at the same point):
    the same iterates with and without the memo, and fewer derivative evaluations with it."""
    pr = ex.pendulum_problem(N=60, omega_max=4.0)
    opts = SolverOptions(max_iterations=300, tol_feasibility=1e-6, tol_stationarity=1e-6)
    maps = pr.phases[0].model._maps

    def derivative_evaluations() -> int:
        return sum(f.evaluations for (kind, _), f in maps.items() if kind in ("d1", "d2", "d1g", "d2g"))

    res = FTCDDP(opts).solve(pr)
    e0 = derivative_evaluations()
    res = FTCDDP(opts).solve(pr)
    with_memo = derivative_evaluations() - e0
    for f in maps.values():
        f.memo, f._valid = False, False
    e1 = derivative_evaluations()
    ref = FTCDDP(opts).solve(pr)
    without = derivative_evaluations() - e1
    assert res.converged and ref.converged
    assert res.iterations == ref.iterations and res.cost == ref.cost
    for a, b in zip(res.us + res.xs, ref.us + ref.xs, strict=True):
        np.testing.assert_array_equal(a, b)
    assert with_memo < without


def test_gauss_newton_redo_reads_the_second_order_evaluation() -> None:
    """The first-order kernel's outputs are the leading columns of the second-order ones: after a
    second-order evaluation at a point, a first-order request there (the Gauss-Newton redo of an
    iteration) is served from it, equal to its own evaluation."""
    m = ex.pendulum_problem(N=20, power_eq=True).phases[0].model
    rng = np.random.default_rng(1)
    X, U = rng.normal(size=(21, 2)), rng.normal(size=(20, m.nu))
    wg, wh = np.zeros((20, m.ng)), np.zeros((20, m.nh))
    raw2, off2 = m.calc_diff_raw(X, U, 0.05, wg, wh, True, True)
    raw1, off1 = m.calc_diff_raw(X, U, 0.05, wg, wh, False)
    assert ("d1", 20) not in m._maps  # no first-order evaluation was needed
    ref = np.array(m._deriv1.map(20)(X[:20].T, U.T, 0.05, wg.T, wh.T)).T
    np.testing.assert_array_equal(off1[:5], off2[:5])
    np.testing.assert_allclose(raw1[:, : ref.shape[1]], ref, rtol=1e-13, atol=1e-13)
    raw1b, _ = m.calc_diff_raw(X, U, 0.05, wg + 1.0, wh, False)  # other weights: evaluated itself
    assert ("d1", 20) in m._maps
    ref_b = np.array(m._deriv1.map(20)(X[:20].T, U.T, 0.05, (wg + 1.0).T, wh.T)).T
    np.testing.assert_allclose(raw1b, ref_b, rtol=1e-13, atol=1e-13)
