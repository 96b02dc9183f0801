"""Forward pass of FT-CDDP: nonlinear multi-phase rollout with the feedback law and the AL merit.

Controls are clipped to the phase's bounds in the rollout (box handling, see the backward pass).
The rollout of Algorithm 1 with the line-search step ``alpha`` applied to the feedforward of the
controls *and* of the durations: ``T_i <- clip(T_i + alpha kT_i + KTx_i dx_0^i, t_min, t_max)``, then
``u_k = ubar_k + alpha k_k + K_k [x_k - xbar_k; T_i - Tbar_i]`` with ``dt_i = T_i / N_i``.

Multiple shooting (``SolverOptions(multiple_shooting=True)``, FDDP of Mastalli et al. 2020): the iterate
may carry defects ("gaps") ``gap_{n+1} = f(x_n, u_n) - x_{n+1}`` inside a phase, ``gap_0 = x0 - x_0`` at
the start and ``Delta(x_N) - x_0`` across a reset; the rollout then follows
``x_{n+1} = f(x_n, u_n) - (1 - alpha) gap_{n+1}`` (and starts a phase at ``(x0 or Delta(x_N)) -
(1 - alpha) gap_0``), so a full step closes every gap and a partial one shrinks them by ``1 - alpha``.

Linear rollout (``SolverOptions(rollout="linear")``, multiple-shooting SQP): no nonlinear rollout at all;
the trial states are the linear prediction of the Riccati sweep, ``x + dx`` with
``dx_{n+1} = A dx_n + B du_n + alpha gap_{n+1}`` (:func:`linear_phase`), and the defects of the trial are
whatever the nonlinear dynamics leave (:func:`gapped_trajectory`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .problem import Problem


@dataclass
class Trajectory:
    """Current iterate: per-phase rollouts (states, controls, constraint values) and durations."""

    X: list[np.ndarray]
    U: list[np.ndarray]
    T: np.ndarray
    l: list[np.ndarray]  # noqa: E741  running costs
    g: list[np.ndarray]
    h: list[np.ndarray]  # model inequalities (then control bounds if they are AL constraints)
    lf: np.ndarray
    te: list[np.ndarray]
    bviol: list[float]  # control-bound violation per phase (0 with box handling: the rollout clips)
    # multiple shooting: per phase (N+1, nx) defects, row 0 the phase-start gap, row n+1 the gap
    # f(x_n, u_n) - x_{n+1}; None = a dynamically consistent (single-shooting) trajectory
    gaps: list[np.ndarray] | None = None
    _cost: float | None = field(default=None, repr=False, compare=False)  # cache of cost()

    def max_gap(self) -> float:
        return max((float(np.max(np.abs(G))) for G in self.gaps if G.size), default=0.0) if self.gaps else 0.0

    def cost(self) -> float:
        """Total cost (running + terminal); computed once (an iterate's costs are never modified)."""
        if self._cost is None:
            self._cost = float(sum(float(np.sum(li)) for li in self.l) + float(np.sum(self.lf)))
        return self._cost


@dataclass
class Gains:
    k: list[np.ndarray]
    K: list[np.ndarray]
    kT: np.ndarray
    KTx: list[np.ndarray]


@dataclass
class Multipliers:
    eq: list[np.ndarray]
    ineq: list[np.ndarray]
    te: list[np.ndarray]

    def copy(self) -> Multipliers:
        return Multipliers(
            [a.copy() for a in self.eq], [a.copy() for a in self.ineq], [a.copy() for a in self.te]
        )


def rollout(
    problem: Problem,
    Xbar: list[np.ndarray],
    Ubar: list[np.ndarray],
    Tbar: np.ndarray,
    gains: Gains,
    alpha: float,
    box: bool = True,
    gaps: list[np.ndarray] | None = None,
    project: list[bool] | None = None,
    g_target: list[np.ndarray] | None = None,
) -> Trajectory | None:
    """Roll all phases out through the reset maps; ``None`` if the rollout leaves the finite numbers.

    ``gaps`` (multiple shooting): the current defects, kept scaled by ``1 - alpha`` (none at ``alpha=1``).
    ``project[i]``: phase ``i``'s controls are projected onto its path equality (``path_equality="qp"``),
    or onto ``g = g_target[i]`` if given.
    """
    X, U, ls, gs, hs, lfs, tes, bv = [], [], [], [], [], [], [], []
    T = Tbar.copy()
    x0 = problem.x0
    keep = 1.0 - alpha if gaps is not None else 0.0
    for i, ph in enumerate(problem.phases):
        if i > 0:
            r = problem.resets[i - 1]
            x0 = X[-1][-1] if r is None else r(X[-1][-1])
            if not math.isfinite(float(x0.sum())):
                return None
        if keep:
            x0 = x0 - keep * gaps[i][0]
        dx0 = x0 - Xbar[i][0]
        if ph.free:
            T[i] = min(max(Tbar[i] + alpha * gains.kT[i] + float(gains.KTx[i] @ dx0), ph.t_min), ph.t_max)
        lb, ub = (ph.u_lb, ph.u_ub) if box else (np.full(ph.nu, -np.inf), np.full(ph.nu, np.inf))
        dT, dt = T[i] - Tbar[i], T[i] / ph.n_knots
        args = (x0, Xbar[i], Ubar[i], gains.k[i], gains.K[i], alpha, dT, dt, lb, ub)
        if keep:
            ro = ph.model.rollout(*args, gap=keep * gaps[i][1:])
        elif project is not None and project[i]:
            ro = ph.model.rollout(*args, project=True, g_target=None if g_target is None else g_target[i])
        else:
            ro = ph.model.rollout(*args)
        if not math.isfinite(float(ro.X.sum()) + float(ro.U.sum())):  # NaN/inf propagate into the sums
            return None
        X.append(ro.X)
        U.append(ro.U)
        ls.append(ro.l)
        gs.append(ro.g)
        if ph.nb and not box:
            br = ph.bound_residual(ro.U)
            bv.append(max(float(br.max()), 0.0))
            hs.append(np.concatenate([ro.h, br], axis=1))
        else:  # with box handling the rollout clipped the controls: the bounds hold exactly
            bv.append(0.0)
            hs.append(ro.h)
        lfs.append(ro.lf)
        tes.append(ro.te)
    G = [keep * Gi for Gi in gaps] if keep else None
    return Trajectory(X=X, U=U, T=T, l=ls, g=gs, h=hs, lf=np.array(lfs), te=tes, bviol=bv, gaps=G)


def gapped_trajectory(
    problem: Problem, X: list[np.ndarray], U: list[np.ndarray], T: np.ndarray, box: bool = True
) -> Trajectory:
    """A multiple-shooting iterate at given states and controls: costs, constraints and the gaps
    (box mode: the controls are clipped to their bounds, as the rollout does)."""
    ls, gs, hs, lfs, tes, bv, G = [], [], [], [], [], [], []
    U = list(U)
    for i, ph in enumerate(problem.phases):
        m, N = ph.model, ph.n_knots
        dt = T[i] / N
        if box:
            U[i] = np.clip(U[i], ph.u_lb, ph.u_ub)
        f, li, gi, hi = m.evaluate(X[i], U[i], dt)
        td = m.terminal_diff(X[i][-1], dt, np.zeros(m.nte))
        if i == 0:
            start = problem.x0
        else:
            r = problem.resets[i - 1]
            start = X[i - 1][-1] if r is None else r(X[i - 1][-1])
        Gi = np.empty((N + 1, ph.nx))
        Gi[0] = start - X[i][0]
        Gi[1:] = f - X[i][1:]
        G.append(Gi)
        ls.append(li)
        gs.append(gi)
        if ph.nb and not box:
            br = ph.bound_residual(U[i])
            bv.append(max(float(br.max()), 0.0))
            hs.append(np.concatenate([hi, br], axis=1))
        else:
            bv.append(0.0)
            hs.append(hi)
        lfs.append(td.lf)
        tes.append(td.te)
    return Trajectory(
        X=[x.copy() for x in X],
        U=[u.copy() for u in U],
        T=T.copy(),
        l=ls,
        g=gs,
        h=hs,
        lf=np.array(lfs),
        te=tes,
        bviol=bv,
        gaps=G,
    )


@nb.njit(cache=True, error_model="numpy")
def linear_phase(fz, k, K, Ubar, lo, hi, box, dx0, dT, alpha, gap, Lz, tg):
    """Linear rollout of one phase: ``du_n = alpha k_n + K_n [dx_n; dT]`` (clipped to the box
    ``lo <= ubar + du <= hi`` if ``box``), ``dx_{n+1} = A_n [dx_n; dT] + B_n du_n + alpha gap_{n+1}``.

    ``fz`` (N, nx, nz) the Jacobians w.r.t. ``z = (x, T, u)``, ``gap`` (N+1, nx) the defects (row 0, the
    phase-start gap, is already inside ``dx0``).  ``Lz`` (N, nz), ``tg`` (nx+1,): gradients of the stage
    merit and of the phase's terminal merit w.r.t. ``z`` and ``(x, T)``; returns ``(dX, dU, slope)`` with
    ``slope = sum Lz . dz + tg . [dx_N; dT]``, the directional derivative of the merit along the step.
    """
    N, nx, nz = fz.shape
    nu = nz - nx - 1
    dX = np.empty((N + 1, nx))
    dU = np.empty((N, nu))
    dX[0] = dx0
    slope = 0.0
    for n in range(N):
        for b in range(nu):
            s = alpha * k[n, b] + K[n, b, nx] * dT
            for j in range(nx):
                s += K[n, b, j] * dX[n, j]
            if box:
                u = min(max(Ubar[n, b] + s, lo[b]), hi[b])
                s = u - Ubar[n, b]
            dU[n, b] = s
        for i in range(nx):
            s = alpha * gap[n + 1, i] + fz[n, i, nx] * dT
            for j in range(nx):
                s += fz[n, i, j] * dX[n, j]
            for b in range(nu):
                s += fz[n, i, nx + 1 + b] * dU[n, b]
            dX[n + 1, i] = s
        for j in range(nx):
            slope += Lz[n, j] * dX[n, j]
        slope += Lz[n, nx] * dT
        for b in range(nu):
            slope += Lz[n, nx + 1 + b] * dU[n, b]
    for j in range(nx):
        slope += tg[j] * dX[N, j]
    slope += tg[nx] * dT
    return dX, dU, slope


def l1_gaps(traj: Trajectory) -> float:
    """``sum |gap|`` over all defects of a multiple-shooting iterate (0 without gaps)."""
    return float(sum(float(np.sum(np.abs(G))) for G in traj.gaps)) if traj.gaps else 0.0


def merit(traj: Trajectory, mult: Multipliers, mu) -> float:
    """Augmented-Lagrangian merit (Eq. 11-13 with the dual variables at their minimiser).  ``mu``: one
    AL parameter, or per-row parameters shaped like the multipliers (a :class:`Multipliers`).

    ``mu/2 (||lam + c/mu||^2 - ||lam||^2)`` is evaluated as ``lam.c + ||c||^2 / (2 mu)`` (and, for an
    inequality row with ``lam + h/mu <= 0``, as ``-mu lam^2 / 2``): the same number without the
    cancellation of two ``mu lam^2 / 2`` terms, which with large multipliers and a small ``mu`` (e.g.
    ``lam = 6e5, mu = 1e-4``: ``1.7e7``) buries the merit change of a converging step in round-off.
    """
    n = len(traj.g)
    if not isinstance(mu, Multipliers):
        mu = Multipliers(
            [np.full(a.shape, float(mu)) for a in mult.eq],
            [np.full(a.shape, float(mu)) for a in mult.ineq],
            [np.full(a.shape, float(mu)) for a in mult.te],
        )
    m = traj.cost()
    for i in range(n):
        g, h, te = traj.g[i], traj.h[i], traj.te[i]
        if g.size:
            m += _al_rows(g.reshape(-1), mult.eq[i].reshape(-1), mu.eq[i].reshape(-1), False)
        if te.size:
            m += _al_rows(te.reshape(-1), mult.te[i].reshape(-1), mu.te[i].reshape(-1), False)
        if h.size:
            m += _al_rows(h.reshape(-1), mult.ineq[i].reshape(-1), mu.ineq[i].reshape(-1), True)
    return m


@nb.njit(cache=True, error_model="numpy")
def _al_rows(c, lam, mu, ineq):
    """AL terms of :func:`merit` summed over the rows ``c`` (flat): ``lam c + c^2 / (2 mu)``, and for an
    inequality row with ``lam + c/mu <= 0`` the constant ``-mu lam^2 / 2``."""
    s = 0.0
    for r in range(c.shape[0]):
        if ineq and not lam[r] + c[r] / mu[r] > 0.0:
            s -= 0.5 * mu[r] * lam[r] * lam[r]
        else:
            s += lam[r] * c[r] + c[r] * c[r] / (2.0 * mu[r])
    return s


@nb.njit(cache=True)
def _absmax(a):
    """``np.max(np.abs(a))`` of a non-empty flat array (NaN if any entry is NaN), without temporaries."""
    m = 0.0
    for v in a:
        v = abs(v)
        if v > m:
            m = v
        elif v != v:
            return v
    return m


@nb.njit(cache=True)
def _maxval(a):
    """``np.max(a)`` of a non-empty flat array (NaN if any entry is NaN)."""
    m = -np.inf
    for v in a:
        if v > m:
            m = v
        elif v != v:
            return v
    return m


@nb.njit(cache=True)
def _comp_max(h, lh):
    """``np.max(np.abs(np.minimum(-h, lh)))`` of non-empty flat arrays (NaN if any entry is NaN)."""
    m = 0.0
    for r in range(h.shape[0]):
        a, b = -h[r], lh[r]
        v = a if a < b or a != a else b  # (np.minimum propagates NaN from either side)
        v = abs(v)
        if v > m:
            m = v
        elif v != v:
            return v
    return m


def violations(traj: Trajectory, with_gaps: bool = True) -> tuple[float, float]:
    """``(max |g|, max [h]_+)`` over path and terminal equalities (and the gaps of a multiple-shooting
    iterate unless ``with_gaps=False``), path inequalities and control bounds."""
    gap = [traj.max_gap()] if with_gaps else []
    eq = max([float(_absmax(g.reshape(-1))) for g in traj.g + traj.te if g.size] + gap or [0.0])
    ineq = max([float(_maxval(h.reshape(-1))) for h in traj.h if h.size] + traj.bviol + [0.0])
    return eq, max(ineq, 0.0)


def complementarity(traj: Trajectory, lam_hat_in: list[np.ndarray]) -> float:
    """``max |min(-h, lam_hat)|``: zero iff ``h <= 0``, ``lam_hat >= 0`` and ``lam_hat h = 0``."""
    vals = [
        float(_comp_max(h.reshape(-1), lh.reshape(-1)))
        for h, lh in zip(traj.h, lam_hat_in, strict=False)
        if h.size
    ]
    return max(vals or [0.0])


@nb.njit(cache=True, error_model="numpy")
def _adjoint_sweep(fz, lz, gz, lam_eq, hz, lam_in, U, lb, ub, box, p_in, gT_in):
    """One adjoint sweep of a phase (first derivatives only): returns ``(max |grad_u|, grad_T, p_0)`` of
    ``J + lam.c``; ``grad_u`` projected on active control bounds if ``box``."""
    N, nx, nz = fz.shape
    nu = nz - nx - 1
    ng = gz.shape[1]
    nh = hz.shape[1]
    p = p_in.copy()
    gz_n = np.empty(nz)
    worst = 0.0
    gT = gT_in
    for n in range(N - 1, -1, -1):
        for j in range(nz):
            s = lz[n, j]
            for i in range(nx):
                s += fz[n, i, j] * p[i]
            for c in range(ng):
                s += gz[n, c, j] * lam_eq[n, c]
            for c in range(nh):
                s += hz[n, c, j] * lam_in[n, c]
            gz_n[j] = s
        for b in range(nu):
            gu = gz_n[nx + 1 + b]
            if box:
                u = U[n, b]
                if (u >= ub[b] - 1e-12 and gu < 0.0) or (u <= lb[b] + 1e-12 and gu > 0.0):
                    gu = 0.0
            if abs(gu) > worst:
                worst = abs(gu)
        gT += gz_n[nx]
        for i in range(nx):
            p[i] = gz_n[i]
    return worst, gT, p


def lagrangian_gradient(problem: Problem, traj: Trajectory, mult: Multipliers, box: bool = True) -> float:
    """``max |d/du (J + lam.c)|`` over all controls (projected on active control bounds in box mode) and
    free durations (projected on their bounds), for the multipliers ``mult`` as they are.

    The backward pass measures stationarity with the estimate ``lam + c/mu``; at a nearly feasible
    iterate with a small ``mu`` that estimate carries ``c/mu`` of round-off and the measure cannot reach a
    tight tolerance although ``(x, lam)`` is a KKT pair.  One adjoint sweep (first derivatives only,
    compiled: :func:`_adjoint_sweep`).
    """
    worst, p_next = 0.0, None
    for i in range(problem.n_phases - 1, -1, -1):
        ph = problem.phases[i]
        m, N, nx = ph.model, ph.n_knots, ph.nx
        dt = traj.T[i] / N
        d = m.calc_diff(traj.X[i], traj.U[i], dt, np.zeros((N, m.ng)), np.zeros((N, m.nh)), False)
        td = m.terminal_diff(traj.X[i][-1], dt, np.zeros(m.nte))
        lam_in = mult.ineq[i]
        hz = d.hz
        if lam_in.shape[1] > m.nh:  # control bounds as AL rows
            hz = np.concatenate([hz, np.broadcast_to(ph.bound_jacobian(), (N, ph.nb, hz.shape[2]))], axis=1)
        p = td.lfy[:nx] + td.tey[:, :nx].T @ mult.te[i]
        gT = td.lfy[nx] + td.tey[:, nx] @ mult.te[i]
        if p_next is not None:
            r = problem.resets[i]
            p = p + (p_next if r is None else r.diff(traj.X[i][-1], False)[1].T @ p_next)
        w, gT, p = _adjoint_sweep(
            np.ascontiguousarray(d.fz),
            np.ascontiguousarray(d.lz),
            np.ascontiguousarray(d.gz),
            np.ascontiguousarray(mult.eq[i], dtype=float),
            np.ascontiguousarray(hz),
            np.ascontiguousarray(lam_in, dtype=float),
            np.ascontiguousarray(traj.U[i], dtype=float),
            np.asarray(ph.u_lb, dtype=float),
            np.asarray(ph.u_ub, dtype=float),
            bool(box and ph.nb),
            np.ascontiguousarray(p, dtype=float),
            float(gT),
        )
        worst = max(worst, w)
        if ph.free:
            gT /= N  # derivatives w.r.t. dt -> w.r.t. the duration T = N dt
            at_lo = traj.T[i] <= ph.t_min + 1e-12 and gT > 0.0
            at_hi = traj.T[i] >= ph.t_max - 1e-12 and gT < 0.0
            if not (at_lo or at_hi):
                worst = max(worst, abs(float(gT)))
        p_next = p
    return worst
