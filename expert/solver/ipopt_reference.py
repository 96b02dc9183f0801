"""Independent reference: the same multi-phase problem transcribed for IPOPT (casadi ``nlpsol``).

Multiple shooting with exactly the discrete dynamics, costs, constraints, bounds and reset maps of the
:class:`~expert.solver.problem.Problem` (its casadi models); a free duration ``T_i`` is a decision
variable in ``[t_min, t_max]`` with ``dt_i = T_i / N_i``.  Only casadi models / casadi reset maps.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .casadi_model import CasadiActionModel
from .problem import Problem


@dataclass
class IpoptResult:
    """IPOPT's answer: this reference transcription's (:class:`IpoptTranscription`) and the task OCP's
    (:func:`expert.ocp.solve_ipopt`, which also fills ``message``, ``multipliers`` and
    ``cost_at_feasibility``)."""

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


class IpoptTranscription:
    """Built once (``transcribe_ipopt``), solved many times with different guesses / initial states."""

    def __init__(
        self,
        problem: Problem,
        tol: float = 1e-10,
        constr_viol_tol: float = 1e-9,
        max_iter: int = 3000,
        options: dict | None = None,
    ) -> None:
        self.problem = problem
        w, lbw, ubw, g, lbg, ubg = [], [], [], [], [], []
        self._slices = []
        x0p = ca.SX.sym("x0", problem.phases[0].nx)
        J = 0
        eq_rows, in_rows = [], []
        prev_end = None
        off = 0
        goff = 0

        def add_var(sym, lb, ub):
            nonlocal off
            w.append(ca.vec(sym))
            lbw.append(np.asarray(lb, float).reshape(-1))
            ubw.append(np.asarray(ub, float).reshape(-1))
            sl = slice(off, off + sym.numel())
            off += sym.numel()
            return sl

        def add_con(expr, lb, ub, kind):
            nonlocal goff
            expr = ca.vec(expr)
            n = expr.numel()
            g.append(expr)
            lbg.append(np.broadcast_to(lb, (n,)).astype(float))
            ubg.append(np.broadcast_to(ub, (n,)).astype(float))
            if kind == "eq":
                eq_rows.append(slice(goff, goff + n))
            elif kind == "in":
                in_rows.append(slice(goff, goff + n))
            goff += n

        for i, ph in enumerate(problem.phases):
            m = ph.model
            if not isinstance(m, CasadiActionModel):
                raise ValueError(
                    f"transcribe_ipopt: phase {i} ('{ph.name}') model is not a CasadiActionModel"
                )
            N, nx, nu = ph.n_knots, m.nx, m.nu
            X = ca.SX.sym(f"X{i}", nx, N + 1)
            U = ca.SX.sym(f"U{i}", nu, N)
            sx = add_var(X, -np.inf * np.ones(nx * (N + 1)), np.inf * np.ones(nx * (N + 1)))
            su = add_var(U, np.tile(ph.u_lb, N), np.tile(ph.u_ub, N))
            if ph.free:
                Tsym = ca.SX.sym(f"T{i}")
                st = add_var(Tsym, [ph.t_min], [ph.t_max])
                T = Tsym
            else:
                st = None
                T = ph.duration
            self._slices.append((sx, su, st, nx, nu, N))
            dt = T / N
            if i == 0:
                add_con(X[:, 0] - x0p, 0.0, 0.0, "dyn")
            else:
                r = problem.resets[i - 1]
                if r is not None and r.casadi_function is None:
                    raise ValueError(f"transcribe_ipopt: resets[{i - 1}] is not a casadi ResetMap")
                x_plus = prev_end if r is None else r.casadi_function(prev_end)
                add_con(X[:, 0] - x_plus, 0.0, 0.0, "dyn")
            Xk, Xn = X[:, :N], X[:, 1:]
            add_con(Xn - m.f_dyn.map(N)(Xk, U, dt), 0.0, 0.0, "dyn")
            J += ca.sum2(m.f_cost.map(N)(Xk, U, dt)) + m.f_term(X[:, N], dt)
            if m.ng:
                add_con(m.f_eq.map(N)(Xk, U, dt), 0.0, 0.0, "eq")
            if m.nh:
                add_con(m.f_ineq.map(N)(Xk, U, dt), -np.inf, 0.0, "in")
            if m.nte:
                add_con(m.f_teq(X[:, N], dt), 0.0, 0.0, "eq")
            prev_end = X[:, N]
        self._eq_rows, self._in_rows = eq_rows, in_rows
        self.lbw, self.ubw = np.concatenate(lbw), np.concatenate(ubw)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        nlp = {"x": ca.vertcat(*w), "p": x0p, "f": J, "g": ca.vertcat(*g)}
        opts = {
            "ipopt.tol": tol,
            "ipopt.constr_viol_tol": constr_viol_tol,
            "ipopt.max_iter": max_iter,
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
        }
        opts.update(options or {})
        self.solver = ca.nlpsol("ref", "ipopt", nlp, opts)

    def solve(self, xs: list[np.ndarray], us: list[np.ndarray], durations=None, x0=None) -> IpoptResult:
        """Solve from the guess ``(xs, us, durations)`` (e.g. the DDP's initial rollout)."""
        pr = self.problem
        durations = pr.durations() if durations is None else np.asarray(durations, float)
        w0 = np.zeros(self.lbw.shape)
        for i, (sx, su, st, _nx, _nu, _N) in enumerate(self._slices):
            w0[sx] = np.asarray(xs[i]).reshape(-1)  # casadi vec of (nx, N+1) is knot-major
            w0[su] = np.asarray(us[i]).reshape(-1)
            if st is not None:
                w0[st] = durations[i]
        w0 = np.clip(w0, self.lbw, self.ubw)
        x0 = pr.x0 if x0 is None else np.asarray(x0, float)
        t = time.perf_counter()
        sol = self.solver(x0=w0, p=x0, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)
        elapsed = time.perf_counter() - t
        st_ = self.solver.stats()
        w = sol["x"].full().reshape(-1)
        gv = sol["g"].full().reshape(-1)
        xs_o, us_o, T = [], [], []
        for i, (sx, su, st, nx, nu, N) in enumerate(self._slices):
            xs_o.append(w[sx].reshape(N + 1, nx))
            us_o.append(w[su].reshape(N, nu))
            T.append(w[st][0] if st is not None else pr.phases[i].duration)
        eq = max([float(np.max(np.abs(gv[s]))) for s in self._eq_rows] or [0.0])
        ineq = max([float(np.max(gv[s])) for s in self._in_rows] or [0.0])
        bnd = max(
            [float(np.max(np.maximum(u - p.u_ub, p.u_lb - u))) for u, p in zip(us_o, pr.phases, strict=False)]
            or [0.0]
        )
        return IpoptResult(
            success=bool(st_["success"]),
            status=str(st_["return_status"]),
            xs=xs_o,
            us=us_o,
            durations=np.array(T),
            cost=float(sol["f"]),
            max_eq_violation=eq,
            max_ineq_violation=max(ineq, bnd, 0.0),
            iterations=int(st_["iter_count"]),
            solve_time_s=elapsed,
        )


def transcribe_ipopt(problem: Problem, **kwargs) -> IpoptTranscription:
    """Build the IPOPT transcription of ``problem`` (see :class:`IpoptTranscription`)."""
    return IpoptTranscription(problem, **kwargs)
