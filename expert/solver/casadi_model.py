"""Action model from casadi symbolic expressions: exact derivatives by AD, batched over a phase's knots.

All derivatives at all running knots of a phase come from one call of a mapped casadi function; matrices
are returned row-major per knot, so a phase's ``(N, rows, cols)`` arrays are views of casadi's output
buffers (no copies).  ``jit=True`` evaluates compiled C code from the disk cache of :mod:`.codegen`
(compiled on first use, 10-25 s for a Table I phase, then loaded in milliseconds); otherwise casadi's
virtual machine runs the expanded expressions (measured 10-15x slower on the Table I phases);
``jit="auto"`` uses the compiled code where the cache holds it.  Both evaluate the same expressions without
FMA contraction, but not to the same last bit everywhere (measured: 4e-16 apart in catch-exp's Lagrangian
Hessian), and a cold solve's path can follow that.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import codegen
from ._fast import Fast
from .problem import ActionModel, StageDerivatives, TerminalDerivatives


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


def _rows(M):
    """``M`` flattened row-major (casadi's ``vec`` is column-major)."""
    return ca.vec(M.T)


class CasadiActionModel(ActionModel):
    """Phase model ``x' = f(x, u, dt)`` with costs and constraints given as casadi SX expressions.

    Parameters are symbols ``x`` (nx), ``u`` (nu), ``dt`` (scalar) and expressions of them:
    ``x_next``, ``running_cost`` (per knot, multiply by ``dt`` yourself for an integral),
    ``terminal_cost(x, dt)``, ``eq`` (``g = 0``), ``ineq`` (``h <= 0``), ``terminal_eq(x, dt) = 0``.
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
        self.expand, self.jit = expand, jit
        self.sym = dict(x=x, u=u, dt=dt, f=f, l=lc, lf=lf, g=g, h=h, te=te)

        # plain functions (the IPOPT transcription and the derivative checker)
        self.f_dyn = ca.Function(f"{name}_f", [x, u, dt], [f])
        self.f_cost = ca.Function(f"{name}_l", [x, u, dt], [lc])
        self.f_eq = ca.Function(f"{name}_g", [x, u, dt], [g])
        self.f_ineq = ca.Function(f"{name}_h", [x, u, dt], [h])
        self.f_term = ca.Function(f"{name}_lf", [x, dt], [lf])
        self.f_teq = ca.Function(f"{name}_te", [x, dt], [te])

        z = ca.vertcat(x, dt, u)
        c = ca.vertcat(g, h)
        wc, wf = ca.SX.sym("wc", self.ng + self.nh), ca.SX.sym("wf", self.nx)
        lag = lc + ca.dot(wc, c) + ca.dot(wf, f)
        first = [f, _rows(ca.jacobian(f, z)), lc, ca.gradient(lc, z)]
        sp = ca.jacobian(c, z).sparsity()  # the rows' structural pattern, as CSR (row-major)
        rows, cols = (np.asarray(a, dtype=np.int64) for a in sp.get_triplet())
        order = np.lexsort((cols, rows))
        self._row_pattern = (
            np.searchsorted(rows[order], np.arange(c.numel() + 1)).astype(np.int64),
            cols[order].astype(np.int64),
        )
        cons = [c, _rows(ca.jacobian(c, z))]
        d = ca.densify
        # stage derivatives: the Hessian of the stage Lagrangian (weights wc on the rows, wf on the
        # dynamics) or of the cost alone (Gauss-Newton); values only (line search)
        self._stage = {
            "lag": ca.Function(
                f"{name}_lag", [x, u, dt, wc, wf], [d(e) for e in first + [ca.hessian(lag, z)[0]] + cons]
            ),
            "gn": ca.Function(
                f"{name}_gn", [x, u, dt], [d(e) for e in first + [ca.hessian(lc, z)[0]] + cons]
            ),
            "val": ca.Function(f"{name}_val", [x, u, dt], [d(f), d(lc), d(c)]),
        }
        self._maps: dict[tuple[str, int], Fast | _Padded] = {}
        self._compiled_n: dict[str, set[int]] = {}  # knot counts whose maps are compiled code
        y = ca.vertcat(x, dt)
        wte = ca.SX.sym("wte", self.nte)
        tparts = [
            lf,
            ca.gradient(lf, y),
            ca.hessian(lf + ca.dot(wte, te), y)[0],
            te,
            _rows(ca.jacobian(te, y)),
        ]
        self._tfuns = {
            "td": ca.Function(f"{name}_td", [x, dt, wte], [d(e) for e in tparts]),
            "tv": ca.Function(f"{name}_tv", [x, dt], [d(lf), d(te)]),
        }
        self._step: Fast | None = None
        self._tensor = None  # (lazily) the dynamics tensor d2 f / dz2, for calc_diff(second_order=True)
        self.dynamics_affine = ca.jacobian(ca.vec(ca.jacobian(f, z)), z).nnz() == 0

    def _build(self, fun: ca.Function) -> tuple[ca.Function, bool]:
        """``(the function to evaluate, whether it is compiled code)``: the disk cache is asked once."""
        if self.jit is True or self.jit == "auto":
            so = codegen.library(fun)
            if self.jit is True or so.exists():
                return codegen.compiled(fun, so=so), True
        return (fun.expand() if self.expand else fun), False

    def _mapped_fun(self, kind: str, n: int) -> ca.Function:
        """The stage function ``kind`` mapped over ``n`` knots, one ``dt`` broadcast over them."""
        base = self._stage[kind]
        mapped = base.map(n)
        ins = mapped.mx_in()
        ins[2] = ca.MX.sym("dt", 1, 1)
        return ca.Function(f"{base.name()}_{n}", ins, mapped.call(ins))

    def _terminal(self, kind: str) -> Fast:
        fun = self._maps.get((kind, 0))
        if fun is None:
            fun = self._maps[(kind, 0)] = Fast(self._build(self._tfuns[kind])[0])
        return fun

    def _mapped(self, kind: str, n: int) -> Fast | _Padded:
        fun = self._maps.get((kind, n))
        if fun is None:
            longer = self._compiled_longer(kind, n)
            if longer is not None:  # a shorter horizon (a tail) on the compiled map of a longer one
                fun = _Padded(longer, n)
            else:
                built, is_compiled = self._build(self._mapped_fun(kind, n))
                fun = Fast(built)
                if is_compiled:
                    self._compiled_n.setdefault(kind, set()).add(n)
            self._maps[(kind, n)] = fun
        return fun

    def _compiled_longer(self, kind: str, n: int) -> Fast | None:
        """The compiled map of the shortest knot count above ``n`` this model has built: a shrinking
        horizon would otherwise compile every knot count, or fall back to casadi's virtual machine. It is
        taken without asking the disk cache for ``n`` itself, whose key serialises the mapped function
        (≈ 10 ms, once per knot count: the whole of a warm re-solve's budget)."""
        if self.jit is False:
            return None
        longer = sorted(m for m in self._compiled_n.get(kind, ()) if m > n)
        return self._maps[(kind, longer[0])] if longer else None

    def prepare(self, n: int) -> None:
        """Build (or load from the disk cache) what a solve evaluates at ``n`` knots now, not inside the
        first solve: the Lagrangian and value maps and the terminal functions."""
        for kind in ("lag", "val"):
            self._mapped(kind, n)
        for kind in ("td", "tv"):
            self._terminal(kind)

    def is_compiled(self, n: int) -> bool:
        """Whether every function this model evaluates at ``n`` knots is already in the disk cache."""
        return all(codegen.is_cached(self._mapped_fun(k, n)) for k in self._stage if k != "gn")

    def _derivatives(self, outs, n: int) -> StageDerivatives:
        nx, nz, ng = self.nx, self.nx + 1 + self.nu, self.ng
        f, fz, lc, lz, lzz, c, cz = outs
        c = c.reshape(n, -1)
        cz = cz.reshape(n, -1, nz)
        return StageDerivatives(
            f=f.reshape(n, nx),
            fz=fz.reshape(n, nx, nz),
            l=lc,
            lz=lz.reshape(n, nz),
            lzz=lzz.reshape(n, nz, nz),
            g=c[:, :ng],
            gz=cz[:, :ng],
            h=c[:, ng:],
            hz=cz[:, ng:],
            c=c,
            cz=cz,
        )

    # ------------------------------------------------------------------ ActionModel interface
    def stage_derivatives(self, X, U, dt, w_rows=None, w_dyn=None) -> StageDerivatives:
        n = U.shape[0]
        if w_rows is None and w_dyn is None:
            outs = self._mapped("gn", n)(X[:n], U, dt)
        else:
            w_rows = np.zeros((n, self.ng + self.nh)) if w_rows is None else w_rows
            w_dyn = np.zeros((n, self.nx)) if w_dyn is None else w_dyn
            outs = self._mapped("lag", n)(X[:n], U, dt, w_rows, w_dyn)
        return self._derivatives(outs, n)

    def calc_diff(self, X, U, dt, w_eq, w_ineq, second_order):
        n = U.shape[0]
        w = np.concatenate([np.broadcast_to(w_eq, (n, self.ng)), np.broadcast_to(w_ineq, (n, self.nh))], 1)
        dv = self.stage_derivatives(X, U, dt, w, np.zeros((n, self.nx)))
        out = StageDerivatives(**{k: np.array(v) for k, v in vars(dv).items() if v is not None})
        if second_order and not self.dynamics_affine:
            out.fzz = self._tensor_at(X[:n], U, dt)
        return out

    def _tensor_at(self, X, U, dt) -> np.ndarray:
        if self._tensor is None:
            x, u, dts, f = (self.sym[k] for k in ("x", "u", "dt", "f"))
            z = ca.vertcat(x, dts, u)
            self._tensor = ca.Function(
                f"{self.name}_fzz", [x, u, dts], [ca.densify(ca.hessian(f[i], z)[0]) for i in range(self.nx)]
            )
        n, nz = U.shape[0], self.nx + 1 + self.nu
        out = np.zeros((n, self.nx, nz, nz))
        for k in range(n):
            for i, Hi in enumerate(self._tensor.call([X[k], U[k], dt])):
                out[k, i] = np.asarray(Hi)
        return out

    def lagrangian_diff(self, X, U, dt, w_eq, w_ineq, w_dyn):
        n = U.shape[0]
        w = np.concatenate([np.broadcast_to(w_eq, (n, self.ng)), np.broadcast_to(w_ineq, (n, self.nh))], 1)
        return self.stage_derivatives(X, U, dt, w, np.asarray(w_dyn, float))

    def terminal_diff(self, xN, dt, w_te):
        nx, nte = self.nx, self.nte
        ny = nx + 1
        lf, lfy, lfyy, te, tey = self._terminal("td")(xN, dt, w_te)
        return TerminalDerivatives(
            lf=float(lf[0]),
            lfy=lfy.copy(),
            lfyy=lfyy.reshape(ny, ny).copy(),
            te=te.copy(),
            tey=tey.reshape(nte, ny).copy(),
        )

    def terminal_value(self, xN, dt):
        lf, te = self._terminal("tv")(xN, dt)
        return float(lf[0]), te.copy()

    def row_pattern(self):
        return self._row_pattern

    def step(self, x, u, dt):
        if self._step is None:  # zero-copy, and compiled where the maps are (a rollout calls it per knot)
            self._step = Fast(self._build(self.f_dyn.expand() if self.expand else self.f_dyn)[0])
        return self._step(x, u, float(dt))[0].copy()

    def evaluate(self, X, U, dt):
        n = U.shape[0]
        f, lc, c = self._mapped("val", n)(X[:n], U, dt)
        c = c.reshape(n, -1)
        return f.reshape(n, self.nx).copy(), lc.copy(), c[:, : self.ng].copy(), c[:, self.ng :].copy()

    def evaluate_rows(self, X, U, dt):
        """``(f, l, c)`` with ``c = [g, h]`` (views of the output buffers, valid until the next call)."""
        n = U.shape[0]
        f, lc, c = self._mapped("val", n)(X[:n], U, dt)
        return f.reshape(n, self.nx), lc, c.reshape(n, -1)


class _Padded:
    """A map over ``n`` knots evaluated by the compiled map over ``m > n`` knots: the per-knot arguments
    padded with their last knot, the outputs' first ``n`` knots returned (views, as :class:`Fast`'s)."""

    def __init__(self, fast: Fast, n: int) -> None:
        self.fast, self.n = fast, n
        self.m = fast.fun.size2_in(0)

    def __call__(self, *args) -> list[np.ndarray]:
        n, m = self.n, self.m
        padded = []
        for v in args:
            if isinstance(v, (float, int)) or np.ndim(v) < 2:
                padded.append(v)
            else:
                v = np.asarray(v, dtype=float)
                padded.append(np.concatenate([v, np.repeat(v[-1:], m - n, axis=0)]))
        outs = self.fast(*padded)
        return [o[: o.size // m * n] for o in outs]
