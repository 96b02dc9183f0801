"""Action model from casadi symbolic expressions: exact derivatives by AD, batched with ``Function.map``.

All derivatives at all running knots of a phase come from one call of a mapped casadi function (one
call per phase per iteration); the closed-loop rollout is one call of a ``mapaccum`` function.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ._fast import Fast as _Fast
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


def _gather_plan(layout: list[tuple[str, tuple[int, ...]]]):
    """Column permutation turning packed column-major ``vec`` blocks into C-ordered blocks, and slices."""
    perm, slices, off, pos = [], {}, 0, 0
    for name, shape in layout:
        size = int(np.prod(shape)) if shape else 1
        if shape:
            idx = np.arange(size).reshape(shape[::-1]).transpose(*range(len(shape) - 1, -1, -1)).ravel()
        else:
            idx = np.arange(1)
        perm.append(idx + off)
        slices[name] = (pos, size, shape)
        off += size
        pos += size
    return np.concatenate(perm), slices


def _unpack(arr: np.ndarray, plan) -> dict[str, np.ndarray]:
    """Per-knot (N, total) packed array -> dict of (N, *shape) arrays (views of one gathered copy)."""
    perm, slices = plan
    n = arr.shape[0]
    G = arr[:, perm]  # one gather = one copy (the casadi buffer is reused by the next call)
    out = {}
    for name, (pos, size, shape) in slices.items():
        block = G[:, pos : pos + size]
        out[name] = block.reshape(n, *shape) if shape else block[:, 0]
    return out


JIT_OPTIONS = {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O3", "-march=native"]}}
# rollout / evaluation: no FMA contraction, so the compiled code rounds exactly as casadi's VM does
ROLLOUT_JIT_OPTIONS = {
    "jit": True,
    "compiler": "shell",
    "jit_options": {"flags": ["-O3", "-march=native", "-ffp-contract=off"]},
}


class CasadiActionModel(ActionModel):
    """Phase model ``x' = f(x, u, dt)`` with costs and constraints given as casadi SX expressions.

    Parameters are symbols ``x`` (nx), ``u`` (nu), ``dt`` (scalar) and expressions of them:
    ``x_next``, ``running_cost`` (per knot, multiply by ``dt`` yourself for an integral),
    ``terminal_cost(x, dt)``, ``eq`` (``g = 0``), ``ineq`` (``h <= 0``), ``terminal_eq(x, dt) = 0``.
    ``expand=True`` expands mapped functions to SX (faster evaluation, slower construction);
    ``jit=True`` compiles each mapped function (derivatives over all knots of a phase, the closed-loop
    rollout, the evaluation) to C with the system compiler (casadi ``jit``, ``-O3 -march=native``) on
    first use, ~0.1-0.4 s per function and phase length (measured on the pendulum at 300 knots:
    second-order derivatives 61 -> 15 us against a casadi map over a compiled per-knot kernel, rollout
    33 -> 16 us against casadi's VM, to which it is bit-identical: compiled without FMA contraction).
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
        jit: bool = False,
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
        dense = ca.densify
        self._deriv1 = ca.Function(
            f"{name}_d1", [x, u, dt, wg, wh], [dense(ca.vertcat(*[ca.vec(e) for e in exprs]))]
        )
        # the multiplier weights enter the outputs only through the constraint curvature in lzz; without
        # it (affine constraints) they are replaced by zeros, so the output does not change with them
        self._w_matters = bool(ca.depends_on(lzz, ca.vertcat(wg, wh))) if self.ng + self.nh else False
        fzz = ca.jacobian(ca.vec(fz), z)  # (nx*nz, nz): [i + nx*j, m] = d2 f_i / dz_j dz_m
        # structurally affine dynamics (in x, dt, u jointly): the second-order dynamics term is exactly
        # zero, so "second order" derivatives skip the (zero) tensor -- exact, only cheaper
        self.dynamics_affine = fzz.nnz() == 0
        self._layout2 = self._layout + [("fzz", (nx, nz, nz))]
        self._deriv2 = ca.Function(
            f"{name}_d2",
            [x, u, dt, wg, wh],
            [dense(ca.vertcat(*[ca.vec(e) for e in exprs + [fzz]]))],
        )
        # the Hessian of the whole stage Lagrangian, dynamics rows weighted by wf (lagrangian_diff, the
        # polish's Newton-KKT steps): nz*nz outputs per knot instead of the tensor's nx*nz*nz
        wf = ca.SX.sym("wf", nx)
        lzz_f = ca.hessian(lag + ca.dot(wf, f), z)[0]
        self._deriv2w = ca.Function(
            f"{name}_d2w",
            [x, u, dt, wg, wh, wf],
            [dense(ca.vertcat(*[ca.vec(e) for e in exprs[:4] + [lzz_f] + exprs[5:]]))],
        )
        # the equality rows' own Hessians (ng, nz, nz), appended for the solver's path_equality="qp"
        # (the rows' curvature is then weighted inside the backward pass, not through wg)
        gzz = ca.jacobian(ca.vec(ca.jacobian(g, z)), z)  # [c + ng*j, m] = d2 g_c / dz_j dz_m
        self._deriv1g = ca.Function(
            f"{name}_d1g", [x, u, dt, wg, wh], [dense(ca.vertcat(*[ca.vec(e) for e in exprs + [gzz]]))]
        )
        self._deriv2g = ca.Function(
            f"{name}_d2g", [x, u, dt, wg, wh], [dense(ca.vertcat(*[ca.vec(e) for e in exprs + [fzz, gzz]]))]
        )
        self._plan1, self._plan2 = _gather_plan(self._layout), _gather_plan(self._layout2)
        offs, o = {}, 0
        for key, shape in self._layout2:
            offs[key] = o
            o += int(np.prod(shape)) if shape else 1
        base = (offs["fz"], offs["lz"], offs["lzz"], offs["gz"], offs["hz"])
        self._offsets1, self._offsets2 = base + (-1,), base + (offs["fzz"],)
        self._gzz_offset1, self._gzz_offset2 = offs["fzz"], o  # gzz follows lzz..hz (d1g) or fzz (d2g)
        self._eval = ca.Function(f"{name}_ev", [x, u, dt], [dense(ca.vertcat(f, lc, g, h))])

        # terminal: one packed dense vector [lf, lf_y, H_yy, te, te_y]
        y = ca.vertcat(x, dt)
        wte = ca.SX.sym("wte", self.nte)
        tlag = lf + (ca.dot(wte, te) if self.nte else 0)
        tparts = [lf, ca.gradient(lf, y), ca.hessian(tlag, y)[0], te, ca.jacobian(te, y)]
        self._tderiv = _Fast(
            ca.Function(f"{name}_td", [x, dt, wte], [dense(ca.vertcat(*[ca.vec(e) for e in tparts]))])
        )
        self._tval_f = ca.Function(f"{name}_tv", [x, dt], [dense(ca.vertcat(lf, te))])

        # closed-loop step for the rollout: u = clip(ubar + alpha k + K [x - xbar; dT], u_lb, u_ub)
        ny = nx + 1
        xbar, ubar, kff = ca.SX.sym("xbar", nx), ca.SX.sym("ubar", nu), ca.SX.sym("k", nu)
        Kf, alpha, dT = ca.SX.sym("K", nu * ny), ca.SX.sym("alpha"), ca.SX.sym("dT")
        xk = ca.SX.sym("xk", nx)
        ulb, uub = ca.SX.sym("ulb", nu), ca.SX.sym("uub", nu)
        uk = ca.fmin(
            ca.fmax(ubar + alpha * kff + ca.reshape(Kf, nu, ny) @ ca.vertcat(xk - xbar, dT), ulb), uub
        )
        sub = ca.Function("s", [x, u, dt], [f, lc, g, h])
        # the same step with the control projected onto g(x, u) = 0 (two Gauss-Newton steps of minimal norm,
        # u <- u - g_u^T (g_u g_u^T + eps)^-1 g; exact in one step for g affine in u): the rollout of the
        # solver's path_equality="qp", a second-order correction of the linearised equality
        # (controls clipped to a bound by the feedback law stay there: the steps move the others only, and
        # the result is clipped to the box again)
        up = uk
        gtarget = ca.SX.sym("gtarget", self.ng)  # the value the projection drives g to (0: the equality)
        if self.ng:
            gfun = ca.Function("gq", [x, u, dt], [g, ca.jacobian(g, u)])
            D = ca.diag(ca.logic_and(uk > ulb, uk < uub))
            for _ in range(2):
                gq, Gq = gfun(xk, up, dt)
                GD = Gq @ D
                M = GD @ Gq.T
                eps = 1e-14 * (1.0 + ca.trace(M))
                up = up - GD.T @ ca.solve(M + eps * ca.SX.eye(self.ng), gq - gtarget)
            up = ca.fmin(ca.fmax(up, ulb), uub)
        fp, lp, gp, hp = sub(xk, up, dt)
        self._step_proj = ca.Function(
            f"{name}_stepp",
            [xk, xbar, ubar, kff, Kf, alpha, dT, dt, ulb, uub, gtarget],
            [dense(fp), dense(up), dense(lp), dense(gp), dense(hp)],
        )
        fn, ln, gn, hn = sub(xk, uk, dt)
        self._step = ca.Function(
            f"{name}_step",
            [xk, xbar, ubar, kff, Kf, alpha, dT, dt, ulb, uub],
            [dense(fn), dense(uk), dense(ln), dense(gn), dense(hn)],
        )
        # multiple shooting (FDDP): the same step, the reached state offset by the kept part of the gap
        gap = ca.SX.sym("gap", nx)
        self._step_gap = ca.Function(
            f"{name}_stepg",
            [xk, xbar, ubar, kff, Kf, alpha, dT, dt, ulb, uub, gap],
            [dense(fn - gap), dense(uk), dense(ln), dense(gn), dense(hn)],
        )
        self.jit = jit
        self._maps: dict[tuple[str, int], _Fast] = {}

    # ------------------------------------------------------------------ mapped functions
    def _mapped(self, kind: str, n: int) -> _Fast:
        key = (kind, n)
        fun = self._maps.get(key)
        if fun is None:
            base = {
                "d1": self._deriv1,
                "d2": self._deriv2,
                "d1g": self._deriv1g,
                "d2g": self._deriv2g,
                "d2w": self._deriv2w,
                "ev": self._eval,
                "roll": self._step,
                "rollg": self._step_gap,
                "rollp": self._step_proj,
            }[kind]
            # inputs that are the same at every knot (dt; the step size, duration change and control
            # bounds of the rollout) are single columns, broadcast inside the function: the caller copies
            # nu or 1 numbers instead of n of them (the same values reach every knot)
            roll = kind in ("roll", "rollg", "rollp")
            mapped = base.mapaccum(f"{self.name}_acc{n}", n) if roll else base.map(n)
            ins = mapped.mx_in()
            for j in (5, 6, 7, 8, 9) if roll else (2,):
                ins[j] = ca.MX.sym(mapped.name_in(j), mapped.size1_in(j), 1)
            outs = mapped.call(ins)
            if roll:  # closed-loop rollout + terminal values of its last state, one call
                outs = [*outs, self._tval_f(outs[0][:, -1], ins[7])]
            f = ca.Function(f"{self.name}_{kind}{n}", ins, outs)
            if self.jit:
                # the whole mapped function is compiled (one C loop over the knots): measured 2-4x faster
                # than casadi's Map / Mapaccum calling a compiled per-knot kernel.  The derivative kernels
                # keep JIT_OPTIONS; the rollout and evaluation are compiled without FMA contraction
                # (ROLLOUT_JIT_OPTIONS), so they are bit-identical to casadi's VM
                deriv = kind in ("d1", "d2", "d1g", "d2g", "d2w")
                ins = f.mx_in()
                opts = JIT_OPTIONS if deriv else ROLLOUT_JIT_OPTIONS
                f = ca.Function(f"{f.name()}_jit", ins, f.call(ins), opts)
            elif self.expand:
                f = f.expand()
            # derivatives: a repeated evaluation at the same point (rejected step, outer AL update) is free
            fun = self._maps[key] = _Fast(f, memo=kind in ("d1", "d2", "d1g", "d2g", "d2w"))
        return fun

    # ------------------------------------------------------------------ ActionModel interface
    def calc_diff(self, X, U, dt, w_eq, w_ineq, second_order):
        n = U.shape[0]
        tensor = second_order and not self.dynamics_affine
        fun = self._mapped("d2" if tensor else "d1", n)
        (out,) = fun(X[:n], U, dt, w_eq, w_ineq)
        d = _unpack(out.reshape(n, -1), self._plan2 if tensor else self._plan1)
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

    def lagrangian_diff(self, X, U, dt, w_eq, w_ineq, w_dyn):
        if self.dynamics_affine:  # (no dynamics curvature: the second-order derivatives are it)
            return self.calc_diff(X, U, dt, w_eq, w_ineq, True)
        n = U.shape[0]
        (out,) = self._mapped("d2w", n)(X[:n], U, dt, w_eq, w_ineq, w_dyn)
        d = _unpack(out.reshape(n, -1), self._plan1)
        return StageDerivatives(
            f=d["f"], fz=d["fz"], l=d["l"], lz=d["lz"], lzz=d["lzz"], g=d["g"], gz=d["gz"], h=d["h"],
            hz=d["hz"], fzz=None,
        )

    def calc_diff_raw(self, X, U, dt, w_eq, w_ineq, second_order, eq_hessian=False):
        """Fast path for the solver: the packed per-knot output (N, total) -- a view of casadi's buffer,
        valid until the next call -- and the column offsets ``(fz, lz, lzz, gz, hz, fzz or -1)``; with
        ``eq_hessian`` a seventh offset, of the equality rows' Hessians ``gzz`` (ng, nz, nz)."""
        n = U.shape[0]
        tensor = second_order and not self.dynamics_affine
        kind = ("d2" if tensor else "d1") + ("g" if eq_hessian else "")
        if not self._w_matters:  # (bit-identical output; lets an unchanged point hit the memo)
            w_eq, w_ineq = 0.0, 0.0
        args = (X[:n], U, dt, w_eq, w_ineq)
        if kind == "d1":
            # the first-order outputs are the leading columns of every other derivative kernel (same
            # offsets): the Gauss-Newton redo of an iteration reads them from the second-order evaluation
            for other in ("d2", "d2g", "d1g"):
                f = self._maps.get((other, n))
                if f is not None and f.holds(*args):
                    return f._outs[0].reshape(n, -1), self._offsets1
        (out,) = self._mapped(kind, n)(*args)
        offs = self._offsets2 if tensor else self._offsets1
        if eq_hessian:
            offs = offs + (self._gzz_offset2 if tensor else self._gzz_offset1,)
        return out.reshape(n, -1), offs

    def terminal_diff(self, xN, dt, w_te):
        nx, nte = self.nx, self.nte
        ny = nx + 1
        (v,) = self._tderiv(xN, dt, w_te)
        o = 1 + ny
        H = v[o : o + ny * ny].reshape(ny, ny).T.copy()
        o += ny * ny
        te = v[o : o + nte].copy()
        tey = v[o + nte : o + nte + nte * ny].reshape(ny, nte).T.copy()
        return TerminalDerivatives(lf=float(v[0]), lfy=v[1 : 1 + ny].copy(), lfyy=H, te=te, tey=tey)

    def rollout(
        self, x0, Xbar, Ubar, k, K, alpha, dT, dt, u_lb, u_ub, gap=None, project=False, g_target=None
    ):
        """``gap`` (N, nx), multiple shooting: ``x_{n+1} = f(x_n, u_n) - gap_n`` (the kept part of the
        defects, already scaled by ``1 - alpha``).  ``project`` (no gap): each control is projected onto
        the path equality ``g(x, u) = 0`` after the feedback law (minimal-norm Gauss-Newton steps; controls
        at a bound stay there), or onto ``g = g_target`` (N, ng) if given."""
        n = Ubar.shape[0]
        Kf = np.transpose(K, (0, 2, 1))  # per knot: column-major vec of the (nu, ny) gain
        args = (x0, Xbar[:n], Ubar, k, Kf, alpha, dT, dt, u_lb, u_ub)
        if gap is None and project and self.ng:
            gt = np.zeros((n, self.ng)) if g_target is None else np.ascontiguousarray(g_target)
            Xn, Uo, lo, go, ho, lf_te = self._mapped("rollp", n)(*args, gt)
        elif gap is None:
            Xn, Uo, lo, go, ho, lf_te = self._mapped("roll", n)(*args)
        else:
            Xn, Uo, lo, go, ho, lf_te = self._mapped("rollg", n)(*args, gap)
        X = np.empty((n + 1, self.nx))
        X[0] = x0
        X[1:] = Xn.reshape(n, self.nx)
        return Rollout(
            X=X,
            U=Uo.reshape(n, self.nu).copy(),
            l=lo.copy(),
            g=go.reshape(n, self.ng).copy(),
            h=ho.reshape(n, self.nh).copy(),
            lf=float(lf_te[0]),
            te=lf_te[1:].copy(),
        )

    def evaluate(self, X, U, dt):
        n = U.shape[0]
        (out,) = self._mapped("ev", n)(X[:n], U, dt)
        out = out.reshape(n, -1)
        nx, ng = self.nx, self.ng
        return (
            out[:, :nx].copy(),
            out[:, nx].copy(),
            out[:, nx + 1 : nx + 1 + ng].copy(),
            out[:, nx + 1 + ng :].copy(),
        )
