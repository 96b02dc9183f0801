"""Newton-KKT polish (``expert.solver.polish``): a KKT point of the very OCP FT-CDDP solves, checked
against IPOPT's optimum (an independent NLP solver) and by the solver's own adjoint."""

import numpy as np
import pytest

from dyngrasp_env.tasks import get_task
from expert.ocp import build_ocp, initial_guess, solve_ipopt, to_solver_problem
from expert.plan import plan
from expert.solver.forward import Multipliers
from expert.solver.polish import newton_polish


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


def test_ftcddp_cold_start_converges_on_grasp_high_through_the_polish():
    """The AL loop of FT-CDDP ends 7e-7 feasible but not stationary; the polish turns that end point into
    the optimum IPOPT finds: same switching times, cost 5.5e-6 above IPOPT's, which relaxes its inequality
    bounds by 1e-9 (the corner row's multiplier 5e4 times 1e-9 is that difference)."""
    rd = plan("grasp-high", solver="ftcddp")
    ri = plan("grasp-high", solver="ipopt")
    assert rd.status == "converged", rd.message
    assert "Newton-KKT polish" in rd.message
    # plan's own constraint report (dynamics defects, linkage, cones, bounds, terminal rows)
    assert max(rd.max_eq_violation, rd.max_ineq_violation) <= 1e-9
    np.testing.assert_allclose(rd.phase_end_times, ri.phase_end_times, atol=1e-6)
    assert rd.cost == pytest.approx(ri.cost, rel=1e-5)
    assert rd.cost >= ri.cost - 1e-9  # exactly feasible cannot beat the relaxed optimum
