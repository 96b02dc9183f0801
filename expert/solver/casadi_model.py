"""Action model from casadi symbolic expressions: exact derivatives by AD, batched with ``Function.map``.

All derivatives at all running knots of a phase come from one call of a mapped casadi function (one
call per phase per iteration); the closed-loop rollout is one call of a ``mapaccum`` function.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .problem import ActionModel, Rollout, StageDerivatives, TerminalDerivatives


def _as_col(expr, what: str, name: str):
    if expr is None:
        return ca.SX(0, 1)
    if isinstance(expr, (int, float)):
        expr = ca.SX(expr)
    if not isinstance(expr, ca.SX):
        raise ValueError(
            f"CasadiActionModel '{name}'.{what}: expected a casadi SX expression, got {type(expr).__name__}"
        )
    return ca.vec(expr)


def _unpack(arr: np.ndarray, layout: list[tuple[str, tuple[int, ...]]]) -> dict[str, np.ndarray]:
    """Split a (total, N) column-stacked casadi output into per-knot numpy arrays (N, *shape)."""
    out: dict[str, np.ndarray] = {}
    off = 0
    n = arr.shape[1]
    for name, shape in layout:
        size = int(np.prod(shape)) if shape else 1
        block = arr[off : off + size, :]
        if shape:
            # casadi vec() is column-major: reshape (size, N) -> (*shape, N) in Fortran order, move N first
            out[name] = np.ascontiguousarray(np.moveaxis(block.reshape(*shape, n, order="F"), -1, 0))
        else:
            out[name] = block[0].copy()
        off += size
    return out


class CasadiActionModel(ActionModel):
    """Phase model ``x' = f(x, u, dt)`` with costs and constraints given as casadi SX expressions.

    Parameters are symbols ``x`` (nx), ``u`` (nu), ``dt`` (scalar) and expressions of them:
    ``x_next``, ``running_cost`` (per knot, multiply by ``dt`` yourself for an integral),
    ``terminal_cost(x, dt)``, ``eq`` (``g = 0``), ``ineq`` (``h <= 0``), ``terminal_eq(x, dt) = 0``.
    ``expand=True`` expands mapped functions to SX (faster evaluation, slower construction).
    """

    def __init__(
        self,
        x,
        u,
        dt,
        x_next,
        running_cost,
        terminal_cost=None,
        eq=None,
        ineq=None,
        terminal_eq=None,
        name: str = "model",
        expand: bool = True,
    ) -> None:
        self.name = name
        for sym, what in ((x, "x"), (u, "u"), (dt, "dt")):
            if not isinstance(sym, ca.SX) or not sym.is_valid_input():
                raise ValueError(f"CasadiActionModel '{name}'.{what}: must be a purely symbolic casadi SX")
        if dt.numel() != 1:
            raise ValueError(f"CasadiActionModel '{name}'.dt: must be a scalar symbol")
        x, u = ca.vec(x), ca.vec(u)
        self.nx, self.nu = int(x.numel()), int(u.numel())
        f = _as_col(x_next, "x_next", name)
        if f.numel() != self.nx:
            raise ValueError(f"CasadiActionModel '{name}'.x_next: has {f.numel()} entries, x has {self.nx}")
        lc = _as_col(running_cost, "running_cost", name)
        if lc.numel() != 1:
            raise ValueError(
                f"CasadiActionModel '{name}'.running_cost: must be scalar, got {lc.numel()} entries"
            )
        lf = _as_col(0.0 if terminal_cost is None else terminal_cost, "terminal_cost", name)
        if lf.numel() != 1:
            raise ValueError(f"CasadiActionModel '{name}'.terminal_cost: must be scalar")
        g = _as_col(eq, "eq", name)
        h = _as_col(ineq, "ineq", name)
        te = _as_col(terminal_eq, "terminal_eq", name)
        for expr, what in ((lf, "terminal_cost"), (te, "terminal_eq")):
            if ca.depends_on(expr, u):
                raise ValueError(f"CasadiActionModel '{name}'.{what}: must not depend on u")
        self.ng, self.nh, self.nte = int(g.numel()), int(h.numel()), int(te.numel())
        self.expand = expand
        self.sym = dict(x=x, u=u, dt=dt, f=f, l=lc, lf=lf, g=g, h=h, te=te)

        # plain functions (used by the IPOPT transcription and the derivative checker)
        self.f_dyn = ca.Function(f"{name}_f", [x, u, dt], [f])
        self.f_cost = ca.Function(f"{name}_l", [x, u, dt], [lc])
        self.f_eq = ca.Function(f"{name}_g", [x, u, dt], [g])
        self.f_ineq = ca.Function(f"{name}_h", [x, u, dt], [h])
        self.f_term = ca.Function(f"{name}_lf", [x, dt], [lf])
        self.f_teq = ca.Function(f"{name}_te", [x, dt], [te])

        nx, nu = self.nx, self.nu
        z = ca.vertcat(x, dt, u)
        nz = nx + 1 + nu
        wg, wh = ca.SX.sym("wg", self.ng), ca.SX.sym("wh", self.nh)
        fz = ca.jacobian(f, z)
        lag = lc + (ca.dot(wg, g) if self.ng else 0) + (ca.dot(wh, h) if self.nh else 0)
        lzz = ca.hessian(lag, z)[0]
        exprs = [f, fz, lc, ca.gradient(lc, z), lzz, g, ca.jacobian(g, z), h, ca.jacobian(h, z)]
        self._layout = [
            ("f", (nx,)),
            ("fz", (nx, nz)),
            ("l", ()),
            ("lz", (nz,)),
            ("lzz", (nz, nz)),
            ("g", (self.ng,)),
            ("gz", (self.ng, nz)),
            ("h", (self.nh,)),
            ("hz", (self.nh, nz)),
        ]
        self._deriv1 = ca.Function(
            f"{name}_d1", [x, u, dt, wg, wh], [ca.vertcat(*[ca.vec(e) for e in exprs])]
        )
        fzz = ca.jacobian(ca.vec(fz), z)  # (nx*nz, nz): [i + nx*j, m] = d2 f_i / dz_j dz_m
        self._layout2 = self._layout + [("fzz", (nx, nz, nz))]
        self._deriv2 = ca.Function(
            f"{name}_d2", [x, u, dt, wg, wh], [ca.vertcat(*[ca.vec(e) for e in exprs + [fzz]])]
        )
        self._eval = ca.Function(f"{name}_ev", [x, u, dt], [ca.vertcat(f, lc, g, h)])

        # terminal
        y = ca.vertcat(x, dt)
        wte = ca.SX.sym("wte", self.nte)
        tlag = lf + (ca.dot(wte, te) if self.nte else 0)
        self._tderiv = ca.Function(
            f"{name}_td",
            [x, dt, wte],
            [lf, ca.gradient(lf, y), ca.hessian(tlag, y)[0], te, ca.jacobian(te, y)],
        )
        self._tval = ca.Function(f"{name}_tv", [x, dt], [lf, te])

        # closed-loop step for the rollout: u = ubar + alpha k + K [x - xbar; dT]
        ny = nx + 1
        xbar, ubar, kff = ca.SX.sym("xbar", nx), ca.SX.sym("ubar", nu), ca.SX.sym("k", nu)
        Kf, alpha, dT = ca.SX.sym("K", nu * ny), ca.SX.sym("alpha"), ca.SX.sym("dT")
        xk = ca.SX.sym("xk", nx)
        ulb, uub = ca.SX.sym("ulb", nu), ca.SX.sym("uub", nu)
        uk = ca.fmin(
            ca.fmax(ubar + alpha * kff + ca.reshape(Kf, nu, ny) @ ca.vertcat(xk - xbar, dT), ulb), uub
        )
        sub = ca.Function("s", [x, u, dt], [f, lc, g, h])
        fn, ln, gn, hn = sub(xk, uk, dt)
        self._step = ca.Function(
            f"{name}_step", [xk, xbar, ubar, kff, Kf, alpha, dT, dt, ulb, uub], [fn, uk, ln, gn, hn]
        )
        self._maps: dict[tuple[str, int], ca.Function] = {}

    # ------------------------------------------------------------------ mapped functions
    def _mapped(self, kind: str, n: int) -> ca.Function:
        key = (kind, n)
        fun = self._maps.get(key)
        if fun is None:
            base = {"d1": self._deriv1, "d2": self._deriv2, "ev": self._eval}.get(kind)
            fun = self._step.mapaccum(f"{self.name}_roll{n}", n) if kind == "roll" else base.map(n)
            if self.expand:
                fun = fun.expand()
            self._maps[key] = fun
        return fun

    # ------------------------------------------------------------------ ActionModel interface
    def calc_diff(self, X, U, dt, w_eq, w_ineq, second_order):
        n = U.shape[0]
        fun = self._mapped("d2" if second_order else "d1", n)
        wg = w_eq.T if self.ng else np.zeros((0, n))
        wh = w_ineq.T if self.nh else np.zeros((0, n))
        out = fun(X[:n].T, U.T, dt, wg, wh).full()
        d = _unpack(out, self._layout2 if second_order else self._layout)
        return StageDerivatives(
            f=d["f"],
            fz=d["fz"],
            l=d["l"],
            lz=d["lz"],
            lzz=d["lzz"],
            g=d["g"],
            gz=d["gz"],
            h=d["h"],
            hz=d["hz"],
            fzz=d.get("fzz"),
        )

    def terminal_diff(self, xN, dt, w_te):
        lf, lfy, H, te, tey = self._tderiv(xN, dt, w_te if self.nte else np.zeros(0))
        return TerminalDerivatives(
            lf=float(lf),
            lfy=lf_y_vec(lfy),
            lfyy=np.asarray(H),
            te=np.asarray(te).reshape(-1),
            tey=np.asarray(tey).reshape(self.nte, self.nx + 1),
        )

    def rollout(self, x0, Xbar, Ubar, k, K, alpha, dT, dt, u_lb, u_ub):
        n = Ubar.shape[0]
        fun = self._mapped("roll", n)
        Kf = np.transpose(K, (0, 2, 1)).reshape(n, -1)  # column-major vec of each (nu, ny) gain
        Xn, Uo, lo, go, ho = fun(x0, Xbar[:n].T, Ubar.T, k.T, Kf.T, alpha, dT, dt, u_lb, u_ub)
        X = np.empty((n + 1, self.nx))
        X[0] = x0
        X[1:] = Xn.full().T
        lf, te = self._tval(X[-1], dt)
        return Rollout(
            X=X,
            U=Uo.full().T,
            l=lo.full().reshape(-1),
            g=go.full().T.reshape(n, self.ng),
            h=ho.full().T.reshape(n, self.nh),
            lf=float(lf),
            te=np.asarray(te).reshape(-1),
        )

    def evaluate(self, X, U, dt):
        n = U.shape[0]
        out = self._mapped("ev", n)(X[:n].T, U.T, dt).full()
        nx, ng = self.nx, self.ng
        return (out[:nx].T, out[nx], out[nx + 1 : nx + 1 + ng].T, out[nx + 1 + ng :].T)


def lf_y_vec(v) -> np.ndarray:
    return np.asarray(v, dtype=float).reshape(-1)
