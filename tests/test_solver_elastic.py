"""The elastic start (:mod:`expert.solver.elastic`): a start outside the first knot's rows is relaxed by
exactly its violation there and nowhere else, and the rest is the optimum of the problem without that
row; a feasible start is the original optimum; FT-CDDP and IPOPT agree on the elastic problem."""

import casadi as ca
import numpy as np
import pytest

from expert.solver import FTCDDP, CasadiActionModel, IpoptTranscription, Phase, Problem
from expert.solver.elastic import elastic_guess, elastic_start, merge_start, start_relaxation

N, T, P_MAX = 20, 1.0, 1.0


def _model(rows: bool) -> CasadiActionModel:
    """A point mass ``x = (p, v)``, ``u = a``, semi-implicit Euler, cost ``dt (a² + 10 (p − 0.3)²)``, the
    state-only row ``p ≤ P_MAX`` (``rows``)."""
    x, u, dt = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("dt")
    v = x[1] + dt * u[0]
    return CasadiActionModel(x=x, u=u, dt=dt, x_next=ca.vertcat(x[0] + dt * v, v),
                             running_cost=dt * (u[0] ** 2 + 10 * (x[0] - 0.3) ** 2),
                             terminal_cost=10 * (x[0] - 0.3) ** 2, ineq=x[0] - P_MAX if rows else None,
                             name="mass")


def _problem(x0, n_first: int = N) -> Problem:
    return Problem(np.asarray(x0, float), [Phase(_model(True), n_first, T * n_first / N, u_lb=[-200.0],
                                                 u_ub=[200.0])])


def _ipopt(problem, xs, us, durations, x0):
    return IpoptTranscription.of_problem(problem, tol=1e-12).solve(xs, us, durations, x0=x0)


def _guess(x0):
    return [np.tile(x0, (N + 1, 1))], [np.zeros((N, 1))]


def test_an_infeasible_start_is_relaxed_by_its_violation_and_the_rest_is_the_optimum_without_that_row():
    x0 = np.array([1.2, 0.5])  # p_0 = 1.2 > P_MAX: no control moves it
    elastic = elastic_start(_problem(x0), weight=1e3)
    durations = [T / N, T * (N - 1) / N]
    r = _ipopt(elastic, *elastic_guess(_problem(x0), *_guess(x0)), durations, x0)
    assert r.success, r.status
    assert start_relaxation(r.us, 1) == pytest.approx(1.2 - P_MAX, abs=1e-7)
    # the reference: knot 0 without the row (a one-knot phase of its own), every later knot with it
    free0 = Phase(_model(False), 1, T / N, u_lb=[-200.0], u_ub=[200.0])
    rest = Phase(_model(True), N - 1, T * (N - 1) / N, u_lb=[-200.0], u_ub=[200.0])
    (X0,), (U0,) = _guess(x0)
    ref = _ipopt(Problem(x0, [free0, rest], [None]), [X0[:2], X0[1:]], [U0[:1], U0[1:]], durations, x0)
    assert ref.success
    xs, us, Ts = merge_start(r.xs, r.us, r.durations, 1)
    np.testing.assert_allclose(np.vstack([ref.us[0], ref.us[1]]), us[0], atol=1e-6)
    np.testing.assert_allclose(np.vstack([ref.xs[0][:1], ref.xs[1]]), xs[0], atol=1e-7)
    assert Ts == pytest.approx([T])
    assert np.max(xs[0][1:, 0]) <= P_MAX + 1e-8  # the later knots keep the row


def test_a_feasible_start_gives_the_original_optimum():
    x0 = np.array([0.8, 0.5])
    original = _ipopt(_problem(x0), *_guess(x0), [T], x0)
    r = _ipopt(elastic_start(_problem(x0), 1e3), *elastic_guess(_problem(x0), *_guess(x0)),
               [T / N, T * (N - 1) / N], x0)
    assert original.success and r.success
    assert start_relaxation(r.us, 1) == pytest.approx(0.0, abs=1e-7)
    np.testing.assert_allclose(merge_start(r.xs, r.us, r.durations, 1)[1][0], original.us[0], atol=1e-6)


def test_ftcddp_and_ipopt_agree_on_the_elastic_problem():
    x0 = np.array([1.2, 0.5])
    elastic = elastic_start(_problem(x0), 1e3)
    guess = elastic_guess(_problem(x0), *_guess(x0))
    r = FTCDDP().solve(elastic, init=guess)
    ref = _ipopt(elastic, *guess, [T / N, T * (N - 1) / N], x0)
    assert r.converged, r.message
    assert start_relaxation(r.us, 1) == pytest.approx(start_relaxation(ref.us, 1), abs=1e-6)
    np.testing.assert_allclose(r.us[1], ref.us[1], atol=1e-5)


def test_bad_input_is_refused_before_any_work():
    with pytest.raises(ValueError, match="weight"):
        elastic_start(_problem([0.0, 0.0]), 0.0)
    with pytest.raises(ValueError, match="needs >= 2 knots"):
        elastic_start(_problem([0.0, 0.0], n_first=1), 1e3)
