"""The plan's tail on its own grid (``Problem.tail`` / ``SolverResult.tail``): the principle of optimality
holds there, so a converged plan's tail is re-certified at once; a shorter horizon is evaluated on the
compiled map of a longer one."""

import casadi as ca
import numpy as np
import pytest

from expert.solver import FTCDDP, CasadiActionModel, Phase, Problem
from expert.solver.examples import impact_problem


@pytest.mark.parametrize("phase, knots", [(0, 5), (1, 0), (1, 12), (2, 20)])
def test_the_tail_of_an_optimum_is_optimal_on_its_grid(phase, knots):
    problem = impact_problem((30, 30, 30), three_phases=True)
    solver = FTCDDP()
    res = solver.solve(problem)
    assert res.converged
    init = res.tail(phase, knots)
    sub = problem.tail(phase, knots, init.xs[0][0], res.durations)
    assert sub.n_phases == problem.n_phases - phase
    assert sub.phases[0].n_knots == problem.phases[phase].n_knots - knots
    assert not any(p.free for p in sub.phases)  # a committed schedule
    N = problem.phases[phase].n_knots
    assert sub.phases[0].duration == pytest.approx(res.durations[phase] * (N - knots) / N)
    np.testing.assert_array_equal(init.us[0], res.us[phase][knots:])
    r = solver.solve(sub, init=init)
    assert r.converged and r.iterations <= 1, r.message
    np.testing.assert_allclose(r.us[0], res.us[phase][knots:], atol=1e-6)
    # its cost is the plan's cost-to-go from that knot (Bellman), summed on the plan's own trajectory
    to_go = 0.0
    for i in range(phase, problem.n_phases):
        p, dt = problem.phases[i], res.durations[i] / problem.phases[i].n_knots
        m = knots if i == phase else 0
        to_go += float(np.sum(p.model.evaluate(res.xs[i][m:], res.us[i][m:], dt)[1]))
        to_go += p.model.terminal_value(res.xs[i][-1], dt)[0]
    assert r.cost == pytest.approx(to_go, rel=1e-9)


def test_the_current_and_later_phases_may_stay_free():
    problem = impact_problem((30, 30), three_phases=False)
    res = FTCDDP().solve(problem)
    sub = problem.tail(0, 10, res.xs[0][10], res.durations, free_later=True)
    assert not sub.phases[0].free and sub.phases[1].free
    assert (sub.phases[1].t_min, sub.phases[1].t_max) == (problem.phases[1].t_min, problem.phases[1].t_max)
    r = FTCDDP().solve(sub, init=res.tail(0, 10, free_later=True))
    assert r.converged, r.message
    # the current phase free: its bounds shrink by the 10 knots' time, its knots keep the plan's step
    sub = problem.tail(0, 10, res.xs[0][10], res.durations, free_current=True)
    elapsed = res.durations[0] / 3
    assert sub.phases[0].free and not sub.phases[1].free
    assert sub.phases[0].t_max == pytest.approx(problem.phases[0].t_max - elapsed)
    assert sub.phases[0].duration == pytest.approx(res.durations[0] - elapsed)
    r = FTCDDP().solve(sub, init=res.tail(0, 10, free_current=True))
    assert r.converged, r.message


def test_bad_tails_are_named():
    problem = impact_problem((30, 30))
    res = FTCDDP().solve(problem)
    with pytest.raises(ValueError, match="knots"):
        problem.tail(0, 30, res.xs[0][0], res.durations)
    with pytest.raises(ValueError, match="phase"):
        problem.tail(2, 0, res.xs[0][0], res.durations)
    with pytest.raises(ValueError, match="durations"):
        problem.tail(0, 1, res.xs[0][0], [1.0])
    with pytest.raises(ValueError, match="knots"):
        res.tail(0, -1)


def test_a_shorter_horizon_runs_on_the_compiled_map_of_a_longer_one(tmp_path, monkeypatch):
    """Compiled code for 12 knots serves a 7-knot tail (padded with its last knot): the same values as
    casadi's virtual machine on 7 knots, and no 7-knot code compiled."""
    monkeypatch.setenv("DYNGRASP_CACHE_DIR", str(tmp_path))
    x, u, dt = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("dt")
    kw = dict(
        x_next=ca.vertcat(x[0] + dt * x[1], x[1] + dt * ca.sin(u[0])),
        running_cost=dt * (u[0] ** 2 + x[0] ** 4),
        ineq=ca.vertcat(x[1] - 2.0, u[0] * x[0] - 1.0),
        eq=x[0] * x[1] - 0.1,
    )
    fast = CasadiActionModel(x, u, dt, **kw, jit=True, name="padded")
    vm = CasadiActionModel(x, u, dt, **kw, jit=False, name="padded")
    rng = np.random.default_rng(0)
    X, U = rng.normal(size=(13, 2)), rng.normal(size=(12, 1))
    fast.stage_derivatives(X, U, 0.01, rng.normal(size=(12, 3)), rng.normal(size=(12, 2)))  # compiles 12
    fast.evaluate(X, U, 0.01)  # (each kind of map on its own)
    n_compiled = len(list(tmp_path.glob("*.so")))
    w_rows, w_dyn = rng.normal(size=(7, 3)), rng.normal(size=(7, 2))
    a = fast.stage_derivatives(X[:8], U[:7], 0.01, w_rows, w_dyn)
    b = vm.stage_derivatives(X[:8], U[:7], 0.01, w_rows, w_dyn)
    for name in ("f", "fz", "l", "lz", "lzz", "c", "cz"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    va, vb = fast.evaluate(X[:8], U[:7], 0.01), vm.evaluate(X[:8], U[:7], 0.01)
    for p, q in zip(va, vb, strict=True):
        np.testing.assert_array_equal(p, q)
    assert len(list(tmp_path.glob("*.so"))) == n_compiled
    # and the solver runs a tail problem on it
    phase = Phase(fast, 12, 1.0)
    assert Problem([0.0, 0.0], [phase]).tail(0, 5, [0.0, 0.0], [1.0]).phases[0].n_knots == 7
