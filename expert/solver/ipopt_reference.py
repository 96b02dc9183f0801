"""Independent reference: a multi-phase problem transcribed for IPOPT (casadi ``nlpsol``), the one
transcription the project has (the solver's :class:`~expert.solver.problem.Problem` and the task OCPs of
:func:`expert.ocp.solve_ipopt` both go through :class:`IpoptTranscription`).

Multiple shooting with exactly the discrete dynamics, costs, constraints, bounds and reset maps of the
phases: per phase the duration ``T_i`` (bounds ``[t_min, t_max]``, equal for a fixed phase: IPOPT treats it
as a parameter), the states ``X_0..X_N`` and the controls ``U_0..U_{N-1}`` are variables, ``dt_i = T_i /
N_i``; the rows are the phase start (``X_0 = x0`` or the reset map of the previous end), then per knot the
dynamics defect, ``g = 0`` and ``h <= 0``, then the terminal equality.  ``x0`` is a parameter, so one
transcription serves re-solves from other initial states.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .casadi_model import CasadiActionModel
from .problem import Problem


@dataclass
class IpoptResult:
    """IPOPT's answer (:meth:`IpoptTranscription.solve`, :func:`expert.ocp.solve_ipopt`)."""

    success: bool
    status: str
    xs: list[np.ndarray]
    us: list[np.ndarray]
    durations: np.ndarray | list[float]
    cost: float
    max_eq_violation: float
    max_ineq_violation: float
    iterations: int
    solve_time_s: float
    message: str = ""
    multipliers: dict | None = None
    """IPOPT's constraint duals split like FT-CDDP's multipliers (same sign convention, ``L = J + λᵀc``):
    ``{"eq": [(N_i, ng_i)], "ineq": [(N_i, nh_i)], "te": [(nte_i,)]}``."""
    cost_at_feasibility: float = float("nan")
    """``J + Σ λ_i r_i``: the cost to first order once the residuals ``r`` that IPOPT's bound relaxation
    (``bound_relax_factor`` 1e-8 relative) and ``constr_viol_tol`` leave are removed; with multipliers up
    to 1e7 at the impact this differs from ``cost`` by up to 1e-4 relative."""


@dataclass
class PhaseFunctions:
    """One phase as IPOPT sees it: the symbols ``x``, ``u``, ``dt`` and the expressions of them (``None``:
    no such rows), the knot count, the control bounds and the duration's bounds."""

    x: ca.SX
    u: ca.SX
    dt: ca.SX
    x_next: ca.SX
    running_cost: ca.SX
    eq: ca.SX | None
    ineq: ca.SX | None
    terminal_cost: ca.SX
    terminal_eq: ca.SX | None
    n_knots: int
    u_lb: np.ndarray
    u_ub: np.ndarray
    t_min: float
    t_max: float

    @staticmethod
    def of_model(
        m: CasadiActionModel, n_knots: int, u_lb, u_ub, t_min: float, t_max: float
    ) -> PhaseFunctions:
        """A :class:`CasadiActionModel`'s expressions (``sym``) as a phase of the transcription."""
        s = m.sym
        return PhaseFunctions(s["x"], s["u"], s["dt"], s["f"], s["l"], s["g"] if m.ng else None,
                              s["h"] if m.nh else None, s["lf"], s["te"] if m.nte else None, n_knots,
                              np.asarray(u_lb, float), np.asarray(u_ub, float), float(t_min), float(t_max))


class IpoptTranscription:
    """Built once, solved many times from different guesses and initial states.

    ``phases`` and ``resets`` (``resets[i]``: ``(x, x_plus)`` casadi SX entering phase ``i + 1``, or None
    for a continuous state) with the initial state ``x0``; or :meth:`of_problem`.  ``expand``: casadi's
    ``expand`` (the MX graph as one SX expression, 2-3x faster evaluation); ``options``: more nlpsol
    options (``ipopt.*``)."""

    def __init__(
        self,
        phases: Sequence[PhaseFunctions],
        x0,
        resets: Sequence[tuple | None] = (),
        tol: float = 1e-10,
        constr_viol_tol: float = 1e-9,
        max_iter: int = 3000,
        print_level: int = 0,
        expand: bool = True,
        options: dict | None = None,
    ) -> None:
        self.phases, self.x0 = list(phases), np.asarray(x0, dtype=float).reshape(-1)
        nx0 = int(self.phases[0].x.numel())
        p = ca.MX.sym("x0", nx0)
        w, w_lb, w_ub, g, g_lb, g_ub = [], [], [], [], [], []
        J = 0
        self._dual_index = []  # per phase: (eq rows, ineq rows, te rows) as index arrays into g
        self._slices = []  # per phase: (T, X, U) as index ranges into w, and (nx, nu, N)
        n_w = n_g = 0

        def add_var(sym, lb, ub):
            nonlocal n_w
            w.append(sym)
            w_lb.append(np.broadcast_to(np.asarray(lb, float), (sym.numel(),)))
            w_ub.append(np.broadcast_to(np.asarray(ub, float), (sym.numel(),)))
            n_w += sym.numel()
            return n_w - sym.numel()

        def add_row(expr, lb, ub):
            nonlocal n_g
            n = expr.numel()
            if n:
                g.append(expr)
                g_lb.append(np.full(n, lb))
                g_ub.append(np.full(n, ub))
            n_g += n
            return np.arange(n_g - n, n_g)

        prev_end = None
        for i, ph in enumerate(self.phases):
            N, nx, nu = ph.n_knots, int(ph.x.numel()), int(ph.u.numel())
            T = ca.MX.sym(f"T{i}")
            t_at = add_var(T, ph.t_min, ph.t_max)
            dt = T / N
            F = ca.Function(
                "f", [ph.x, ph.u, ph.dt], [ph.x_next, ph.running_cost, _rows(ph.eq), _rows(ph.ineq)]
            )
            Ft = ca.Function("t", [ph.x, ph.dt], [ph.terminal_cost, _rows(ph.terminal_eq)])
            X = [ca.MX.sym(f"X{i}_{k}", nx) for k in range(N + 1)]
            U = [ca.MX.sym(f"U{i}_{k}", nu) for k in range(N)]
            x_at = [add_var(x, -np.inf, np.inf) for x in X][0]
            u_at = [add_var(u, ph.u_lb, ph.u_ub) for u in U][0] if N else n_w
            sx, su = slice(x_at, x_at + (N + 1) * nx), slice(u_at, u_at + N * nu)
            self._slices.append((t_at, sx, su, nx, nu, N))
            if i == 0:
                start = p
            elif resets[i - 1] is None:
                start = prev_end
            else:
                start = ca.Function("r", [resets[i - 1][0]], [resets[i - 1][1]])(prev_end)
            add_row(X[0] - start, 0.0, 0.0)
            eq_rows, in_rows = [], []
            for k in range(N):
                xn, cost, ge, gi = F(X[k], U[k], dt)
                J = J + cost
                add_row(X[k + 1] - xn, 0.0, 0.0)
                eq_rows.append(add_row(ge, 0.0, 0.0))
                in_rows.append(add_row(gi, -np.inf, 0.0))
            lf, te = Ft(X[N], dt)
            J = J + lf
            te_rows = add_row(te, 0.0, 0.0)
            self._dual_index.append((np.array(eq_rows, dtype=int), np.array(in_rows, dtype=int), te_rows))
            prev_end = X[N]
        self.w_lb, self.w_ub = np.concatenate(w_lb), np.concatenate(w_ub)
        self.g_lb, self.g_ub = np.concatenate(g_lb), np.concatenate(g_ub)
        opts = {
            "ipopt.tol": tol,
            "ipopt.constr_viol_tol": constr_viol_tol,
            "ipopt.max_iter": max_iter,
            "ipopt.print_level": print_level,
            "ipopt.sb": "yes",  # no banner on stdout (a --json stdout holds the JSON only)
            "print_time": False,
            "expand": bool(expand),
        }
        opts.update(options or {})
        nlp = {"x": ca.vertcat(*w), "p": p, "f": J, "g": ca.vertcat(*g)}
        self.solver = ca.nlpsol("ocp", "ipopt", nlp, opts)

    @staticmethod
    def of_problem(problem: Problem, **kwargs) -> IpoptTranscription:
        """The transcription of a solver :class:`Problem` (casadi models and casadi reset maps only)."""
        phases = []
        for i, ph in enumerate(problem.phases):
            if not isinstance(ph.model, CasadiActionModel):
                raise ValueError(
                    f"transcribe_ipopt: phase {i} ('{ph.name}') model is not a CasadiActionModel"
                )
            phases.append(PhaseFunctions.of_model(ph.model, ph.n_knots, ph.u_lb, ph.u_ub, ph.t_min, ph.t_max))
        resets = []
        for i, r in enumerate(problem.resets):
            if r is not None and not r.is_casadi:
                raise ValueError(f"transcribe_ipopt: resets[{i}] is not a casadi ResetMap")
            resets.append(None if r is None else (r._x_sym, r._x_plus))
        tr = IpoptTranscription(phases, problem.x0, resets, **kwargs)
        tr.problem = problem
        return tr

    def solve(self, xs, us, durations, x0=None) -> IpoptResult:
        """Solve from the guess ``(xs, us, durations)`` (per phase; IPOPT moves a guess outside the bounds
        inside), from ``x0`` (default: the transcription's)."""
        w0 = np.zeros(self.w_lb.shape)
        for i, (t_at, sx, su, _nx, _nu, _N) in enumerate(self._slices):
            w0[t_at] = durations[i]
            w0[sx] = np.asarray(xs[i], dtype=float).reshape(-1)  # knot-major, as the variables
            w0[su] = np.asarray(us[i], dtype=float).reshape(-1)
        x0 = self.x0 if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
        t = time.perf_counter()
        sol = self.solver(x0=w0, p=x0, lbx=self.w_lb, ubx=self.w_ub, lbg=self.g_lb, ubg=self.g_ub)
        elapsed = time.perf_counter() - t
        st = self.solver.stats()
        wopt = np.asarray(sol["x"]).ravel()
        gval = np.asarray(sol["g"]).ravel()
        eqm = self.g_lb == self.g_ub
        eqv = float(np.max(np.abs(gval[eqm] - self.g_lb[eqm]))) if eqm.any() else 0.0
        inv = float(np.max(np.maximum(gval[~eqm] - self.g_ub[~eqm], 0.0))) if (~eqm).any() else 0.0
        bnd = float(np.max(np.maximum(wopt - self.w_ub, self.w_lb - wopt), initial=0.0))
        xs_o, us_o, T = [], [], []
        for t_at, sx, su, nx, nu, N in self._slices:
            xs_o.append(wopt[sx].reshape(N + 1, nx))
            us_o.append(wopt[su].reshape(N, nu))
            T.append(float(wopt[t_at]))
        lam = np.asarray(sol["lam_g"]).ravel()
        lam_x = np.asarray(sol["lam_x"]).ravel()
        residual_g = gval - np.clip(gval, self.g_lb, self.g_ub)
        residual_x = wopt - np.clip(wopt, self.w_lb, self.w_ub)
        # first order: dJ = -λᵀ dc, and removing the residual r moves c by -r
        at_feasibility = float(sol["f"]) + float(lam @ residual_g + lam_x @ residual_x)
        rs = str(st.get("return_status", ""))
        return IpoptResult(
            success=bool(st.get("success", False)),
            status=rs,
            xs=xs_o,
            us=us_o,
            durations=np.array(T),
            cost=float(sol["f"]),
            max_eq_violation=eqv,
            max_ineq_violation=max(inv, bnd, 0.0),
            iterations=int(st.get("iter_count", -1)),
            solve_time_s=elapsed,
            message=rs,
            multipliers={
                "eq": [lam[e] for e, _, _ in self._dual_index],
                "ineq": [lam[h] for _, h, _ in self._dual_index],
                "te": [lam[t] for _, _, t in self._dual_index],
            },
            cost_at_feasibility=at_feasibility,
        )


def _rows(expr) -> ca.SX:
    return expr if expr is not None else ca.SX(0, 1)


def transcribe_ipopt(problem: Problem, **kwargs) -> IpoptTranscription:
    """Build the IPOPT transcription of ``problem`` (see :class:`IpoptTranscription`)."""
    return IpoptTranscription.of_problem(problem, **kwargs)
