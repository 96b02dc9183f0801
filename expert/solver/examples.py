"""Small reference problems for the solver's tests and benchmark (no palm, no task knowledge).

* :func:`lq_problem`: linear dynamics, quadratic cost (discrete Riccati is the reference).
* :func:`pendulum_problem`: nonlinear swing-up, optionally with control bounds, a velocity limit
  (state inequality) and a "power" equality ``v - tau * omega = 0`` on an auxiliary control ``v``.
* :func:`double_integrator_free_time`: rest-to-rest over ``d`` with cost ``sum (c + u^2/2) dt``; exact
  zero-order-hold discretisation, so the discrete optimum is ``T_N* = (18 d^2 / (c (1 - 1/N^2)))^(1/4)``.
* :func:`impact_problem`: a cart with drag hits a wall (free duration, guard as terminal equality),
  bounces through a reset map (restitution ``e``, the state grows by the impact velocity) and comes
  back to rest; optionally a third, fixed-duration holding phase.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .casadi_model import CasadiActionModel
from .problem import Phase, Problem, ResetMap

JIT = (
    False  # build the example models with casadi jit (see CasadiActionModel(jit=...)); the benchmark sets it
)


def _model(*args, **kwargs) -> CasadiActionModel:
    return CasadiActionModel(*args, jit=JIT, **kwargs)


GRAV = 9.81
DAMP = 0.1


def lq_problem(N: int = 40, seed: int = 0):
    """Random stable-ish LQ problem; returns ``(problem, A, B, Q, R, Qf, dt)``."""
    rng = np.random.default_rng(seed)
    nx, nu, dt = 4, 2, 0.05
    A = np.eye(nx) + dt * rng.normal(size=(nx, nx))
    B = dt * rng.normal(size=(nx, nu))
    M = rng.normal(size=(nx, nx))
    Q = M @ M.T * 0.1 + np.eye(nx) * 0.1
    R = np.eye(nu) * 0.5
    Qf = np.eye(nx) * 10.0
    x, u, h = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("dt")
    model = _model(
        x,
        u,
        h,
        x_next=ca.DM(A) @ x + ca.DM(B) @ u,
        running_cost=0.5 * ca.bilin(ca.DM(Q), x, x) + 0.5 * ca.bilin(ca.DM(R), u, u),
        terminal_cost=0.5 * ca.bilin(ca.DM(Qf), x, x),
        name="lq",
    )
    x0 = rng.normal(size=nx)
    return Problem(x0, [Phase(model, N, N * dt)]), A, B, Q, R, Qf, dt


def _pendulum_accel(th, om, tau):
    return tau - GRAV * ca.sin(th) - DAMP * om


def pendulum_model(
    omega_max: float | None = None, power_eq: bool = False, name: str = "pendulum", w_terminal: float = 100.0
) -> CasadiActionModel:
    x = ca.SX.sym("x", 2)
    nu = 2 if power_eq else 1
    u = ca.SX.sym("u", nu)
    dt = ca.SX.sym("dt")
    th, om, tau = x[0], x[1], u[0]
    om_n = om + dt * _pendulum_accel(th, om, tau)
    x_next = ca.vertcat(th + dt * om_n, om_n)  # semi-implicit Euler
    lc = dt * (0.5 * tau**2 + 0.05 * om**2)
    eq = None
    if power_eq:
        v = u[1]
        lc += dt * 0.5 * v**2
        eq = v - tau * om
    ineq = None if omega_max is None else ca.vertcat(om - omega_max, -om - omega_max)
    lf = 0.5 * w_terminal * ((th - np.pi) ** 2 + om**2)
    return _model(x, u, dt, x_next=x_next, running_cost=lc, terminal_cost=lf, eq=eq, ineq=ineq, name=name)


def pendulum_problem(
    N: int = 60,
    T: float = 3.0,
    tau_max: float | None = None,
    omega_max: float | None = None,
    power_eq: bool = False,
) -> Problem:
    model = pendulum_model(omega_max=omega_max, power_eq=power_eq)
    nu = model.nu
    lb = ub = None
    if tau_max is not None:
        lb = np.full(nu, -np.inf)
        ub = np.full(nu, np.inf)
        lb[0], ub[0] = -tau_max, tau_max
    return Problem(np.zeros(2), [Phase(model, N, T, u_lb=lb, u_ub=ub)])


def double_integrator_free_time(
    N: int = 40, d: float = 1.0, c: float = 1.0, T0: float = 1.0, t_min: float = 0.2, t_max: float = 10.0
) -> Problem:
    x, u, dt = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("dt")
    x_next = ca.vertcat(x[0] + dt * x[1] + 0.5 * dt**2 * u[0], x[1] + dt * u[0])  # exact ZOH
    model = _model(
        x,
        u,
        dt,
        x_next=x_next,
        running_cost=dt * (c + 0.5 * u[0] ** 2),
        terminal_eq=ca.vertcat(x[0] - d, x[1]),
        name="double_integrator",
    )
    return Problem(np.zeros(2), [Phase(model, N, T0, t_min=t_min, t_max=t_max)])


def double_integrator_T_star(d: float, c: float, N: int | None = None) -> float:
    """Continuous optimum ``(18 d^2 / c)^(1/4)``; with ``N`` the exact optimum of the ZOH discretisation."""
    corr = 1.0 if N is None else 1.0 - 1.0 / N**2
    return (18.0 * d**2 / (c * corr)) ** 0.25


WALL = 1.0  # wall position [m]
RESTITUTION = 0.5
DRAG = 0.3


def _cart_step(x, u, dt):
    p, v = x[0], x[1]
    v_n = v + dt * (u[0] - DRAG * v * ca.sqrt(v**2 + 0.01))  # smooth quadratic drag
    return p + dt * v_n, v_n


def impact_problem(
    n_knots=(40, 40), three_phases: bool = False, u_max: float = 6.0, T_guess=(1.0, 1.0)
) -> Problem:
    """A cart hits a wall and rebounds: two (or three) phases joined by an impact reset map.

    Phase 1 (free ``T1``): from rest at 0 to the wall (guard ``p = WALL`` as terminal equality).
    Reset: ``(p, v) -> (p, -e v, v)`` -- the state grows by the impact velocity (nx 2 -> 3), which
    phase 2 pays for (``0.5 v_imp^2`` per second).  Phase 2 (free ``T2``): back to rest at 0.4 (terminal
    equality) without crossing the wall (``p <= WALL``).  Optional phase 3 (fixed 1 s): hold 0.4.
    """
    x, u, dt = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("dt")
    p_n, v_n = _cart_step(x, u, dt)
    m1 = _model(
        x,
        u,
        dt,
        x_next=ca.vertcat(p_n, v_n),
        running_cost=dt * (0.5 * u[0] ** 2 + 1.0),
        terminal_cost=2.0 * (x[1] - 2.0) ** 2,
        terminal_eq=x[0] - WALL,
        name="approach",
    )
    x3 = ca.SX.sym("x3", 3)
    p3_n, v3_n = _cart_step(x3, u, dt)
    f3 = ca.vertcat(p3_n, v3_n, x3[2])
    m2 = _model(
        x3,
        u,
        dt,
        x_next=f3,
        running_cost=dt * (0.5 * u[0] ** 2 + 1.0 + 0.5 * x3[2] ** 2),
        ineq=x3[0] - WALL,
        terminal_eq=ca.vertcat(x3[0] - 0.4, x3[1]),
        name="rebound",
    )
    reset = ResetMap(x=x, x_plus=ca.vertcat(x[0], -RESTITUTION * x[1], x[1]), name="wall_impact")
    phases = [
        Phase(m1, n_knots[0], T_guess[0], t_min=0.3, t_max=4.0, u_lb=-u_max, u_ub=u_max),
        Phase(m2, n_knots[1], T_guess[1], t_min=0.3, t_max=4.0, u_lb=-u_max, u_ub=u_max),
    ]
    resets: list = [reset]
    if three_phases:
        m3 = _model(
            x3,
            u,
            dt,
            x_next=f3,
            running_cost=dt * (0.5 * u[0] ** 2 + 20.0 * (x3[0] - 0.4) ** 2 + x3[1] ** 2),
            terminal_cost=10.0 * ((x3[0] - 0.4) ** 2 + x3[1] ** 2),
            name="hold",
        )
        phases.append(Phase(m3, n_knots[2], 1.0, u_lb=-u_max, u_ub=u_max))
        resets.append(None)
    return Problem(np.zeros(2), phases, resets)


def toy_model(nx: int = 2, nu: int = 1, name: str = "toy") -> CasadiActionModel:
    """Chain of integrators with quadratic cost (used by the API tests)."""
    x, u, dt = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("dt")
    rate = ca.vertcat(x[1], u[0], ca.SX.zeros(nx - 2))
    return _model(x, u, dt, x + dt * rate, dt * ca.sumsqr(u) + dt * ca.sumsqr(x), name=name)


def sine_models() -> tuple[CasadiActionModel, CasadiActionModel]:
    """Pendulum-like running model and the same with a terminal cost (phase-splitting test)."""
    x, u, dt = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("dt")
    f = ca.vertcat(x[0] + dt * x[1], x[1] + dt * (u[0] - ca.sin(x[0])))
    lc = dt * (0.5 * u[0] ** 2 + x[0] ** 2)
    run = _model(x, u, dt, f, lc, name="run")
    end = _model(x, u, dt, f, lc, terminal_cost=10 * ((x[0] - 1) ** 2 + x[1] ** 2), name="end")
    return run, end


def infeasible_problem() -> Problem:
    """x must reach 1 in 1 s with |u| <= 0.1: no feasible point."""
    x, u, dt = ca.SX.sym("x", 1), ca.SX.sym("u", 1), ca.SX.sym("dt")
    m = _model(x, u, dt, x + dt * u, dt * u[0] ** 2, terminal_eq=x - 1.0, name="infeasible")
    return Problem([0.0], [Phase(m, 10, 1.0, u_lb=-0.1, u_ub=0.1)])
