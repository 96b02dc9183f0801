"""One primal-dual Newton step of FT-CDDP: the local models of every phase, the factorisation of the KKT
system by the Riccati recursion across phases, resets and free durations (Eq. 14-17), and its solution for
a right-hand side.

Rows are eliminated from the KKT matrix (15) by their dual blocks: an equality row ``c = 0`` (path row
``g`` or terminal row) keeps the proximal block ``-delta (lam+ - lam)`` (Eq. 15's ``-mu_E I``: it absorbs
linearly dependent rows, which the Table I OCPs have at the impact), an inequality row ``h + s = 0,
s >= 0`` its primal-dual barrier block ``-S/Z`` (Eq. 15's ``-mu_I I``).  Phases are swept last to first:
a phase's end value is its terminal cost and terminal rows plus the next phase's start value through the
reset map, and a free duration is eliminated at its phase's first knot by Eq. (17), its bounds
``[t_min, t_max]`` two more barrier rows.  The forward sweep is the linear rollout of the step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import lq
from .iterate import Iterate, bound_rows, n_ineq
from .problem import Problem, StageDerivatives, TerminalDerivatives


@dataclass
class PhaseModel:
    """The local model of one phase at the iterate."""

    d: StageDerivatives
    td: TerminalDerivatives
    J: np.ndarray | None  # Jacobian of the map to the next phase's start (None: last phase)
    Hr: np.ndarray | None  # reset curvature weighted by the next phase's start costate (exact Hessian)


@dataclass
class Residuals:
    """The constraint residuals a step is to remove, per phase: defects ``f - x'`` (N, nx), the start gap
    (nx,), ``g`` (N, ng), ``te`` (nte,), ``h + s`` (N, nI) and the duration rows' ``c_T + s_T`` (2,) or
    (0,).  Those of the iterate, or a second-order correction's (IPOPT's ``alpha c(w) + c(w + alpha dw)``)."""

    d: list[np.ndarray]
    gap: list[np.ndarray]
    g: list[np.ndarray]
    te: list[np.ndarray]
    r: list[np.ndarray]
    rT: list[np.ndarray]

    @staticmethod
    def of(problem: Problem, it: Iterate) -> Residuals:
        """The iterate's residuals (computed once per iterate)."""
        if "residuals" not in it.cache:
            it.cache["residuals"] = Residuals._of(problem, it)
        return it.cache["residuals"]

    @staticmethod
    def _of(problem: Problem, it: Iterate) -> Residuals:
        v = it.values
        n = range(problem.n_phases)
        return Residuals(
            [np.ascontiguousarray(v[i].f - it.X[i][1:]) for i in n],
            [v[i].start - it.X[i][0] for i in n],
            [np.ascontiguousarray(v[i].c[:, : problem.phases[i].model.ng]) for i in n],
            [v[i].te for i in n],
            [v[i].cI + it.s[i] for i in n],
            [v[i].cT + it.sT[i] for i in n],
        )

    def combine(self, a: float, other: Residuals) -> Residuals:
        """``a self + other``."""
        return Residuals(
            *[
                [a * x + y for x, y in zip(A, B, strict=True)]
                for A, B in zip(vars(self).values(), vars(other).values(), strict=True)
            ]
        )


@dataclass
class Step:
    dX: list[np.ndarray]
    dU: list[np.ndarray]
    dT: np.ndarray
    pi: list[np.ndarray]  # costates after the step (value gradients)
    dlam: list[np.ndarray]
    ds: list[np.ndarray]
    dz: list[np.ndarray]
    dlam_te: list[np.ndarray]
    dsT: list[np.ndarray]
    dzT: list[np.ndarray]
    k: list[np.ndarray]
    K: list[np.ndarray]  # (N, nu, nx + 1): feedback on (dx, dT)
    KT: list[np.ndarray]  # (nx,) duration feedback on the phase's entering state (0 if fixed)
    slope_cost: float  # directional derivative of the cost along the step


def local_models(problem: Problem, it: Iterate, exact: bool) -> list[PhaseModel]:
    """Derivatives of every phase at ``it``: the cost Hessian (Gauss-Newton) or, ``exact``, the Hessian
    of the Lagrangian with the iterate's multipliers on the rows and its costates on the dynamics."""
    out = []
    for i, ph in enumerate(problem.phases):
        m = ph.model
        dt = float(it.T[i]) / ph.n_knots
        X, U = it.X[i], it.U[i]
        if exact:
            w = np.concatenate([it.lam[i], it.z[i][:, : m.nh]], axis=1)
            d = m.stage_derivatives(X, U, dt, w, it.pi[i][1:])
            w_te = it.lam_te[i]
        else:
            d = m.stage_derivatives(X, U, dt)
            w_te = np.zeros(m.nte)
        td = m.terminal_diff(X[-1], dt, w_te)
        J = Hr = None
        if i + 1 < problem.n_phases:
            r = problem.resets[i]
            if r is None:
                J = np.eye(ph.nx)
            else:
                _, J, H3 = r.diff(X[-1], exact)
                if exact:
                    Hr = np.einsum("j,jab->ab", it.pi[i + 1][0], H3)
        out.append(PhaseModel(d, td, J, Hr))
    return out


@dataclass
class _PhaseFactor:
    Fy: np.ndarray
    P: np.ndarray
    L: np.ndarray
    K: np.ndarray
    tey: np.ndarray  # terminal rows' Jacobian w.r.t. (x, T)
    V: np.ndarray  # (nx, nx) the phase's start value Hessian after the duration is eliminated
    KT: np.ndarray  # (nx,) duration feedback
    STT: float  # the duration's curvature (with its bound rows and rho)
    pattern: tuple[np.ndarray, np.ndarray]
    bounds: tuple[np.ndarray, np.ndarray]


def _inputs(problem: Problem, it: Iterate, models: list[PhaseModel], delta: float) -> list[tuple]:
    """Per phase what a factorisation needs that does not depend on ``rho`` (once per iterate): the rows'
    Jacobians, the bound rows, the row weights, the scaled terminal Jacobian, the end value's Hessian
    without the next phase's and the rows' sparsity pattern."""
    key = ("factorisation inputs", delta, id(models))
    if key not in it.cache:
        out = []
        for i, (ph, pm) in enumerate(zip(problem.phases, models, strict=True)):
            N, nx, ng = ph.n_knots, ph.nx, ph.model.ng
            _, cz = pm.d.rows()
            bounds = bound_rows(ph)
            W = np.empty((N, cz.shape[1] + ph.nb))
            lq.row_weights(ng, it.z[i], it.s[i], delta, W)
            scale = np.ones(nx + 1)
            scale[nx] = 1.0 / N
            tey = pm.td.tey * scale
            PN = pm.td.lfyy * np.outer(scale, scale) + tey.T @ tey / delta
            out.append((cz, bounds, W, tey, PN, ph.model.row_pattern()))
        it.cache[key] = out
    return it.cache[key]


def _contig(arrays) -> tuple:
    return tuple(np.ascontiguousarray(a) for a in arrays)


@dataclass
class _CompiledInputs:
    """Per iterate, the phases' inputs of the compiled sweeps as tuples (contiguous, one type each)."""

    fz: tuple
    lzz: tuple
    cz: tuple
    rp: tuple
    ci: tuple
    ub: tuple
    lb: tuple
    W: tuple
    PN: tuple
    J: tuple
    Hr: tuple
    free: np.ndarray
    tey: tuple
    lfy: tuple
    lz: tuple
    ng: np.ndarray
    lam: tuple
    z: tuple
    s: tuple
    lam_te: tuple
    sT: tuple
    zT: tuple


def _compiled_inputs(problem: Problem, it: Iterate, models: list[PhaseModel], inputs) -> _CompiledInputs:
    key = ("compiled inputs", id(inputs))
    if key not in it.cache:
        P = problem.phases
        J = tuple(
            np.ascontiguousarray(pm.J) if pm.J is not None else np.zeros((1, p.nx))
            for p, pm in zip(P, models, strict=True)
        )
        Hr = tuple(
            np.ascontiguousarray(pm.Hr) if pm.Hr is not None else np.zeros((p.nx, p.nx))
            for p, pm in zip(P, models, strict=True)
        )
        it.cache[key] = _CompiledInputs(
            fz=_contig(pm.d.fz for pm in models),
            lzz=_contig(pm.d.lzz for pm in models),
            cz=_contig(x[0] for x in inputs),
            rp=tuple(x[5][0] for x in inputs),
            ci=tuple(x[5][1] for x in inputs),
            ub=tuple(x[1][0] for x in inputs),
            lb=tuple(x[1][1] for x in inputs),
            W=tuple(x[2] for x in inputs),
            PN=tuple(x[4] for x in inputs),
            J=J,
            Hr=Hr,
            free=np.array([p.free for p in P]),
            tey=_contig(x[3] for x in inputs),
            lfy=_contig(pm.td.lfy for pm in models),
            lz=_contig(pm.d.lz for pm in models),
            ng=np.array([p.model.ng for p in P], dtype=np.int64),
            lam=_contig(it.lam),
            z=_contig(it.z),
            s=_contig(it.s),
            lam_te=_contig(it.lam_te),
            sT=_contig(it.sT),
            zT=_contig(it.zT),
        )
    return it.cache[key]


class Factorization:
    """The Riccati factorisation of the KKT matrix at an iterate for a barrier parameter ``mu``, a dual
    regularisation ``delta`` and a trust-region term ``rho``; ``ok`` is False if some ``Q_uu`` or
    ``V_TT`` is not positive definite (wrong inertia).  :meth:`step` solves it for a right-hand side.

    ``compiled``: the sweeps over all phases in one numba call each (:func:`.lq.factor_all`,
    :func:`.lq.solve_all`); else phase by phase from Python (the reference path: the same recursion, the
    same iterates to round-off)."""

    def __init__(
        self,
        problem: Problem,
        it: Iterate,
        models: list[PhaseModel],
        mu: float,
        delta: float,
        rho: float,
        compiled: bool = True,
    ):
        self.problem, self.it, self.models, self.mu, self.delta, self.rho = (
            problem,
            it,
            models,
            mu,
            delta,
            rho,
        )
        self.compiled = compiled
        n = problem.n_phases
        self.factors: list[_PhaseFactor | None] = [None] * n
        self.ok = True
        inputs = _inputs(problem, it, models, delta)
        if compiled:
            self._factor_compiled(inputs)
            return
        V = None
        for i in range(n - 1, -1, -1):
            ph, pm = problem.phases[i], models[i]
            N, nx, nu = ph.n_knots, ph.nx, ph.nu
            cz, bounds, W, tey, PN, pattern = inputs[i]
            PN = PN.copy()
            if V is not None:
                PN[:nx, :nx] += pm.J.T @ V @ pm.J + (pm.Hr if pm.Hr is not None else 0.0)
            Fy = np.empty((N, nx, nx + 1 + nu))
            P, L, K = np.empty((N + 1, nx + 1, nx + 1)), np.zeros((N, nu, nu)), np.zeros((N, nu, nx + 1))
            if (
                lq.factor_phase(pm.d.fz, pm.d.lzz, cz, *pattern, *bounds, W, 1.0 / N, PN, rho, Fy, P, L, K)
                >= 0
            ):
                self.ok = False
                return
            if ph.free:
                sig = it.zT[i] / it.sT[i]
                STT = P[0, nx, nx] + rho + sig[0] + sig[1]
                if not STT > 0.0:
                    self.ok = False
                    return
                KT = -P[0, nx, :nx] / STT
                V = P[0, :nx, :nx] + np.outer(P[0, :nx, nx], KT)
            else:
                STT, KT, V = 0.0, np.zeros(nx), P[0, :nx, :nx]
            self.factors[i] = _PhaseFactor(Fy, P, L, K, tey, V, KT, STT, pattern, bounds)

    def _factor_compiled(self, inputs) -> None:
        problem, it, models = self.problem, self.it, self.models
        c = _compiled_inputs(problem, it, models, inputs)
        P = problem.phases
        Fy = tuple(np.empty((p.n_knots, p.nx, p.nx + 1 + p.nu)) for p in P)
        Pm = tuple(np.empty((p.n_knots + 1, p.nx + 1, p.nx + 1)) for p in P)
        L = tuple(np.zeros((p.n_knots, p.nu, p.nu)) for p in P)
        K = tuple(np.zeros((p.n_knots, p.nu, p.nx + 1)) for p in P)
        V = tuple(np.empty((p.nx, p.nx)) for p in P)
        KT = tuple(np.empty(p.nx) for p in P)
        STT = np.zeros(len(P))
        sig = tuple(z / s for z, s in zip(it.zT, it.sT, strict=True))
        bad = lq.factor_all(
            c.fz, c.lzz, c.cz, c.rp, c.ci, c.ub, c.lb, c.W, c.PN, c.J, c.Hr, c.free, sig, self.rho,
            Fy, Pm, L, K, V, KT, STT,
        )  # fmt: skip
        if bad >= 0:
            self.ok = False
            return
        for i, (_, bounds, _, tey, _, pattern) in enumerate(inputs):
            self.factors[i] = _PhaseFactor(
                Fy[i], Pm[i], L[i], K[i], tey, V[i], KT[i], STT[i], pattern, bounds
            )
        self._c, self._sweep = c, (Fy, Pm, L, K, V, KT, STT)

    def step(self, res: Residuals | None = None) -> Step:
        """The step that removes the residuals ``res`` (default: the iterate's) at this factorisation."""
        problem, it, mu, delta = self.problem, self.it, self.mu, self.delta
        res = res or Residuals.of(problem, it)
        if self.compiled:
            return self._step_compiled(res)
        n = problem.n_phases
        ps, ks, kTs = [None] * n, [None] * n, np.zeros(n)
        v = None
        for i in range(n - 1, -1, -1):  # the right-hand side's recursion
            ph, pm, fa = problem.phases[i], self.models[i], self.factors[i]
            N, nx, ng = ph.n_knots, ph.nx, ph.model.ng
            _, cz = pm.d.rows()
            G = np.empty((N, cz.shape[1] + ph.nb))
            lq.row_rhs(ng, it.lam[i], res.g[i], delta, it.z[i], it.s[i], res.r[i], mu, G)
            scale = np.ones(nx + 1)
            scale[nx] = 1.0 / N
            pN = pm.td.lfy * scale + fa.tey.T @ (it.lam_te[i] + res.te[i] / delta)
            if v is not None:
                pN[:nx] += pm.J.T @ (v + self.factors[i + 1].V @ res.gap[i + 1])
            p, k = np.empty((N + 1, nx + 1)), np.zeros((N, ph.nu))
            lq.solve_phase(
                fa.Fy, res.d[i], pm.d.lz, cz, *fa.pattern, *fa.bounds, G, 1.0 / N, pN, fa.P, fa.L, fa.K, p, k
            )
            if ph.free:
                sig = it.zT[i] / it.sT[i]
                GT = sig * res.rT[i] + mu / it.sT[i]
                kTs[i] = -(p[0, nx] + GT[0] - GT[1]) / fa.STT
                v = p[0, :nx] + fa.P[0, :nx, nx] * kTs[i]
            else:
                v = p[0, :nx]
            ps[i], ks[i] = p, k
        return self._forward(res, ps, ks, kTs)

    def _step_compiled(self, res: Residuals) -> Step:
        problem, it, c, f = self.problem, self.it, self._c, self.factors
        P = problem.phases
        n = len(P)
        G = tuple(np.empty((p.n_knots, n_ineq(p) + p.model.ng)) for p in P)
        p_ = tuple(np.empty((p.n_knots + 1, p.nx + 1)) for p in P)
        k = tuple(np.zeros((p.n_knots, p.nu)) for p in P)
        dX = tuple(np.empty((p.n_knots + 1, p.nx)) for p in P)
        dU = tuple(np.empty((p.n_knots, p.nu)) for p in P)
        pis = tuple(np.empty((p.n_knots + 1, p.nx)) for p in P)
        dlam = tuple(np.empty((p.n_knots, p.model.ng)) for p in P)
        ds = tuple(np.empty_like(s) for s in it.s)
        dz = tuple(np.empty_like(s) for s in it.s)
        dT = np.zeros(n)
        dlam_te = tuple(np.empty(p.model.nte) for p in P)
        dsT = tuple(np.empty_like(s) for s in it.sT)
        dzT = tuple(np.empty_like(s) for s in it.sT)
        slope = lq.solve_all(
            *self._sweep, c.free, c.tey, c.lfy, c.lz, c.cz, c.rp, c.ci, c.ub, c.lb, c.J, c.ng,
            c.lam, _contig(res.g), c.z, c.s, _contig(res.r), _contig(res.d), _contig(res.gap), c.lam_te,
            _contig(res.te), _contig(res.rT), c.sT, c.zT, self.mu, self.delta,
            G, p_, k, dX, dU, pis, dlam, ds, dz, dT, dlam_te, dsT, dzT,
        )  # fmt: skip
        return Step(
            list(dX), list(dU), dT, list(pis), list(dlam), list(ds), list(dz), list(dlam_te), list(dsT),
            list(dzT), list(k), [fa.K for fa in f], [fa.KT for fa in f], float(slope),
        )

    def _forward(self, res: Residuals, ps, ks, kTs) -> Step:
        problem, it, mu, delta = self.problem, self.it, self.mu, self.delta
        n = problem.n_phases
        dX, dU, dT, pis = [], [], np.zeros(n), []
        dlam, ds, dz, dlam_te, dsT, dzT = [], [], [], [], [], []
        slope = 0.0
        dx0 = res.gap[0]
        for i, ph in enumerate(problem.phases):
            pm, fa = self.models[i], self.factors[i]
            N, nx, ng = ph.n_knots, ph.nx, ph.model.ng
            if ph.free:
                dT[i] = kTs[i] + fa.KT @ dx0
                rT = res.rT[i] + np.array([dT[i], -dT[i]])
            else:
                rT = res.rT[i]
            dsT.append(-rT)
            dzT.append(mu / it.sT[i] - it.zT[i] + (it.zT[i] / it.sT[i]) * rT)
            dx, du, pi = np.empty((N + 1, nx)), np.empty((N, ph.nu)), np.empty((N + 1, nx))
            dl, dsi, dzi = np.empty((N, ng)), np.empty_like(it.s[i]), np.empty_like(it.s[i])
            _, cz = pm.d.rows()
            slope += lq.forward_phase(
                fa.Fy,
                res.d[i],
                ks[i],
                fa.K,
                fa.P,
                ps[i],
                pm.d.lz,
                1.0 / N,
                dx0,
                dT[i],
                cz,
                *fa.bounds,
                ng,
                res.g[i],
                res.r[i],
                delta,
                it.z[i],
                it.s[i],
                mu,
                dx,
                du,
                pi,
                dl,
                dsi,
                dzi,
            )
            dy = np.append(dx[-1], dT[i])
            dlam_te.append((res.te[i] + fa.tey @ dy) / delta)
            slope += float(pm.td.lfy[:nx] @ dx[-1] + pm.td.lfy[nx] * dT[i] / N)
            dX.append(dx), dU.append(du), pis.append(pi), dlam.append(dl), ds.append(dsi), dz.append(dzi)
            if i + 1 < n:
                dx0 = pm.J @ dx[-1] + res.gap[i + 1]
        return Step(
            dX,
            dU,
            dT,
            pis,
            dlam,
            ds,
            dz,
            dlam_te,
            dsT,
            dzT,
            ks,
            [f.K for f in self.factors],
            [f.KT for f in self.factors],
            slope,
        )
