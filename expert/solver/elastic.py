"""An elastic start: a problem whose initial state may lie outside its first knot's inequality rows.

A re-plan starts from a measured state that no control can bring inside a state-only row of the first
knot (e.g. a clearance the simulation has already closed): the problem as posed is infeasible at its
first knot, whatever follows. :func:`elastic_start` splits the first phase's first knot off as a one-knot
phase whose inequality rows ``h(x_0, u_0) ≤ 0`` become ``h(x_0, u_0) − e ≤ 0`` with the extra controls
``e ≥ 0`` and the exact L1 penalty ``w 1ᵀe`` in its cost; every later knot keeps its rows. For ``w`` above
the rows' multipliers the solution is the original one wherever that is feasible (an exact penalty), and
:func:`start_relaxation` says how much was relaxed where it is not.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .casadi_model import CasadiActionModel
from .problem import Phase, Problem


def elastic_start(problem: Problem, weight: float) -> Problem:
    """``problem`` with its first knot elastic (module docstring): phases ``[start (1 knot, fixed dt), rest
    of phase 0 (N − 1 knots; a free duration keeps its bounds less dt), later phases]``."""
    if not (np.isfinite(weight) and weight > 0):
        raise ValueError(f"elastic_start: weight must be a finite penalty > 0, got {weight!r}")
    ph = problem.phases[0]
    m = ph.model
    if not isinstance(m, CasadiActionModel):
        raise ValueError(f"elastic_start: phase 0 ('{ph.name}') model is not a CasadiActionModel")
    if ph.n_knots < 2:
        raise ValueError(f"elastic_start: phase 0 ('{ph.name}') needs >= 2 knots, has {ph.n_knots}")
    s, nh = m.sym, m.nh
    e = ca.SX.sym("e", nh)
    start = CasadiActionModel(
        x=s["x"], u=ca.vertcat(s["u"], e), dt=s["dt"], x_next=s["f"],
        running_cost=s["l"] + weight * ca.sum1(e), eq=s["g"] if m.ng else None,
        ineq=s["h"] - e if nh else None, name=f"{ph.name}_start",
    )
    start.prepare(1)
    dt = ph.duration / ph.n_knots
    first = Phase(start, 1, dt, u_lb=np.r_[ph.u_lb, np.zeros(nh)], u_ub=np.r_[ph.u_ub, np.full(nh, np.inf)],
                  name=start.name)
    bounds = (max(ph.t_min - dt, 1e-3), ph.t_max - dt) if ph.free else (None, None)
    rest = Phase(m, ph.n_knots - 1, ph.duration - dt, *bounds, u_lb=ph.u_lb, u_ub=ph.u_ub, name=ph.name)
    return Problem(problem.x0, [first, rest, *problem.phases[1:]], [None, *problem.resets])


def elastic_guess(problem: Problem, xs, us, e0: float = 1e-3) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """A guess ``(xs, us)`` for ``problem`` (per phase) split as :func:`elastic_start` splits the problem,
    the elastic controls at ``e0``."""
    nh = problem.phases[0].model.nh
    X0, U0 = np.asarray(xs[0], float), np.asarray(us[0], float)
    return ([X0[:2], X0[1:], *xs[1:]], [np.c_[U0[:1], np.full((1, nh), e0)], U0[1:], *us[1:]])


def start_relaxation(us, nu: int) -> float:
    """The largest elastic control of a solution of an :func:`elastic_start` problem (``nu``: the original
    control count): 0 where the start was feasible as given."""
    return float(np.max(np.asarray(us[0], float)[0, nu:], initial=0.0))


def merge_start(xs, us, durations, nu: int) -> tuple[list[np.ndarray], list[np.ndarray], list[float]]:
    """A solution of an :func:`elastic_start` problem as the original problem's phases (the start knot
    joined back onto phase 0, its elastic controls dropped)."""
    X = np.vstack([np.asarray(xs[0], float)[:1], np.asarray(xs[1], float)])
    U = np.vstack([np.asarray(us[0], float)[:, :nu], np.asarray(us[1], float)])
    T = [float(durations[0]) + float(durations[1]), *map(float, durations[2:])]
    return [X, *xs[2:]], [U, *us[2:]], T
