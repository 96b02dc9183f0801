"""Newton-KKT polish of an AL iterate on its identified active set (ALTRO's second stage).

The AL outer loop of Algorithm 1 finds the constraints' neighbourhood and the active set cheaply but, on
badly scaled rows, reaches feasibility only through penalties of ~1e9 whose multiplier estimates
``lam + c/mu`` are round-off (README "Planning").  This stage takes the AL iterate as a guess and solves
the first-order conditions of Eq. (9) on the multiple-shooting transcription of the same problem --
states, controls and free durations as unknowns; dynamics, reset maps (Eq. 3-4), path equalities
(Eq. 5-7), *active* inequalities and control/duration bounds (Eq. 8), terminal equalities as equality
rows -- by Newton's method on the KKT system with the exact Hessian of the Lagrangian::

    [ H  A^T ] [dz]     [ grad J ]
    [ A   0  ] [y ] = - [   c    ]          (y: the new multipliers of every row, costates included)

The working set changes as in a primal active-set QP method (Nocedal & Wright 16.5, 18.2; Howell et
al.'s ALTRO "projected Newton"): a step stops at the first inactive row or control bound its
linearisation would cross and that row joins (the ratio test); at a KKT point of the working set the row
with the most negative multiplier leaves; the shared rows keep their multipliers across a change.  Rows
that are linearly dependent on the rest of the working set (LICQ fails at a zero contact force: both
cone sides and the normal-force bound) are released, or the KKT matrix is singular.  The result is a KKT
point of the very problem FT-CDDP solves, with its multipliers; its stationarity is measured again by
the solver's own adjoint (:func:`.forward.lagrangian_gradient`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .forward import Multipliers, Trajectory, gapped_trajectory, lagrangian_gradient, violations
from .problem import Problem

MAX_NEWTON_STEPS = 600
"""Default cap on Newton steps and on working-set changes (``SolverOptions.polish_max_iterations`` too):
catch-high from AL iteration 900 needs 497 steps with a monotone line search (README "Planning")."""


@dataclass
class PolishResult:
    converged: bool
    message: str
    X: list[np.ndarray]
    U: list[np.ndarray]
    T: np.ndarray
    mult: Multipliers
    traj: Trajectory
    iterations: int
    active_changes: int
    feasibility: float
    stationarity: float  # max |dL/du|, |dL/dT| by the solver's adjoint, multipliers as found


class _Layout:
    """Column indices of the unknowns: per phase ``x_0..x_N``, ``u_0..u_{N-1}`` and ``T`` if free."""

    def __init__(self, problem: Problem) -> None:
        off = 0
        self.ix, self.iu, self.iT = [], [], []
        for ph in problem.phases:
            N, nx, nu = ph.n_knots, ph.nx, ph.nu
            self.ix.append(off + np.arange((N + 1) * nx).reshape(N + 1, nx))
            off += (N + 1) * nx
            self.iu.append(off + np.arange(N * nu).reshape(N, nu))
            off += N * nu
            if ph.free:
                self.iT.append(off)
                off += 1
            else:
                self.iT.append(-1)
        self.n = off

    def pack(self, X, U, T) -> np.ndarray:
        w = np.empty(self.n)
        for i in range(len(X)):
            w[self.ix[i]] = X[i]
            w[self.iu[i]] = U[i]
            if self.iT[i] >= 0:
                w[self.iT[i]] = T[i]
        return w

    def unpack(self, w: np.ndarray, T0: np.ndarray):
        X = [w[ix].copy() for ix in self.ix]
        U = [w[iu].copy() for iu in self.iu]
        T = T0.copy()
        for i, j in enumerate(self.iT):
            if j >= 0:
                T[i] = w[j]
        return X, U, T


@dataclass
class _Active:
    """Active inequality rows per phase: model rows ``h`` (N, nh), control bounds (N, nu) per side, and
    the duration bound side (-1 lower, +1 upper, 0 none)."""

    h: list[np.ndarray]
    ub: list[np.ndarray]
    lb: list[np.ndarray]
    T: list[int]
    # (phase, kind, position) of rows released as linearly dependent: they do not block a step
    dependent: set = field(default_factory=set)


class _KKT:
    """Rows, values and derivatives of the transcription at one point."""

    def __init__(self, problem: Problem, lay: _Layout, w: np.ndarray, T0: np.ndarray, act: _Active, y, exact):
        self.problem, self.lay, self.act = problem, lay, act
        X, U, T = lay.unpack(w, T0)
        self.X, self.U, self.T = X, U, T
        n = lay.n
        grad = np.zeros(n)
        rows, cols, vals = [], [], []  # Jacobian triplets
        hr, hc, hv = [], [], []  # Hessian triplets
        c_parts = []
        self.blocks = []  # (phase, kind, slice) for unpacking y
        self.keys = []  # one key per row, (phase, kind, position): carries multipliers across working sets
        self.h_all, self.hz_all, self.zc = [], [], []  # all model inequality rows, Jacobians (ratio test)
        m = 0

        def put(r, c, v):
            rows.append(np.ravel(r))
            cols.append(np.ravel(c))
            vals.append(np.ravel(v))

        def hput(r, c, v):
            hr.append(np.ravel(r))
            hc.append(np.ravel(c))
            hv.append(np.ravel(v))

        def add_rows(kind, i, values, keys=None):
            nonlocal m
            values = np.asarray(values, float).reshape(-1)
            self.blocks.append((i, kind, slice(m, m + values.size)))
            self.keys.extend(keys if keys is not None else [(i, kind, r) for r in range(values.size)])
            c_parts.append(values)
            m += values.size
            return m - values.size

        def ysl(start, size):
            return None if y is None else y[start : start + size]

        for i, ph in enumerate(problem.phases):
            md, N, nx, nu = ph.model, ph.n_knots, ph.nx, ph.nu
            dt = T[i] / N
            ix, iu, iT = lay.ix[i], lay.iu[i], lay.iT[i]
            # --- link: x_0 = x0 (first phase) or the reset map / continuity from the previous phase
            if i == 0:
                r0 = add_rows("link", i, X[0][0] - problem.x0)
                put(r0 + np.arange(nx), ix[0], np.ones(nx))
            else:
                rs = problem.resets[i - 1]
                xN = X[i - 1][-1]
                ixN = lay.ix[i - 1][-1]
                if rs is None:
                    r0 = add_rows("link", i, xN - X[i][0])
                    put(r0 + np.arange(nx), ixN, np.ones(nx))
                else:
                    xp, Jr, Hr = rs.diff(xN, exact)
                    r0 = add_rows("link", i, xp - X[i][0])
                    rr, cc = np.meshgrid(r0 + np.arange(nx), ixN, indexing="ij")
                    put(rr.ravel(), cc.ravel(), Jr.ravel())
                    yl = ysl(r0, nx)
                    if exact and yl is not None:
                        Hl = np.einsum("j,jab->ab", yl, Hr)
                        a, b = np.meshgrid(ixN, ixN, indexing="ij")
                        hput(a.ravel(), b.ravel(), Hl.ravel())
                put(r0 + np.arange(nx), ix[0], -np.ones(nx))
            # --- stage rows: dynamics, path equalities, active inequalities
            # column map of z = (x_k, dt, u_k) and the chain-rule scale of the dt column (dt = T / N)
            nz = nx + 1 + nu
            zc = np.concatenate([ix[:N], np.full((N, 1), iT), iu], axis=1)  # (N, nz)
            zs = np.ones(nz)
            zs[nx] = 1.0 / N
            keep = zc >= 0
            r_dyn = m
            m_dyn = N * nx
            r_g = r_dyn + m_dyn
            r_h = r_g + N * md.ng
            nh_act = int(act.h[i].sum())
            y_dyn = ysl(r_dyn, m_dyn)
            y_g = ysl(r_g, N * md.ng)
            y_hact = ysl(r_h, nh_act)
            w_eq = np.zeros((N, md.ng)) if y_g is None else y_g.reshape(N, md.ng)
            w_in = np.zeros((N, md.nh))
            if y_hact is not None:
                w_in[act.h[i]] = y_hact
            if exact and y_dyn is not None:  # lzz: the Hessian of the Lagrangian, dynamics rows included
                d = md.lagrangian_diff(X[i], U[i], dt, w_eq, w_in, y_dyn.reshape(N, nx))
            else:
                d = md.calc_diff(X[i], U[i], dt, w_eq, w_in, exact)
            add_rows("dyn", i, d.f - X[i][1:])
            add_rows("g", i, d.g)
            add_rows("h", i, d.h[act.h[i]], [(i, "h", tuple(q)) for q in np.argwhere(act.h[i])])
            self.h_all.append(np.array(d.h, copy=True))
            self.hz_all.append(np.array(d.hz, copy=True) * zs)
            self.zc.append(zc)

            def jac(r_start, D, k_of_row, _zc=zc, _keep=keep, _zs=zs):
                # D: (R, nz) derivative rows at knots k_of_row
                cc = _zc[k_of_row]
                kk = _keep[k_of_row]
                rr = np.broadcast_to((r_start + np.arange(D.shape[0]))[:, None], D.shape)
                vv = D * _zs
                put(rr[kk], cc[kk], vv[kk])

            kidx = np.repeat(np.arange(N), nx)
            jac(r_dyn, d.fz.reshape(N * nx, nz), kidx)
            put(r_dyn + np.arange(m_dyn), ix[1:].ravel(), -np.ones(m_dyn))
            if md.ng:
                jac(r_g, d.gz.reshape(N * md.ng, nz), np.repeat(np.arange(N), md.ng))
            if nh_act:
                kh = np.nonzero(act.h[i])[0]
                jac(r_h, d.hz[act.h[i]], kh)
            # control bounds, active ones as rows u - ub = 0 / lb - u = 0
            for side, mask, bound in ((1.0, act.ub[i], ph.u_ub), (-1.0, act.lb[i], ph.u_lb)):
                kk, jj = np.nonzero(mask)
                kind = "ub" if side > 0 else "lb"
                if kk.size:
                    keys = [(i, kind, q) for q in zip(kk, jj, strict=True)]
                    r0 = add_rows(kind, i, side * (U[i][kk, jj] - bound[jj]), keys)
                    put(r0 + np.arange(kk.size), iu[kk, jj], np.full(kk.size, side))
            # stage gradient and Hessian (lzz carries the constraint curvature weighted by w and, exact, the
            # dynamics rows' weighted by y_dyn: lagrangian_diff)
            for kk in range(N):
                grad[zc[kk][keep[kk]]] += (d.lz[kk] * zs)[keep[kk]]
            Hs = d.lzz * (zs[None, :, None] * zs[None, None, :])
            a = np.broadcast_to(zc[:, :, None], Hs.shape)
            b = np.broadcast_to(zc[:, None, :], Hs.shape)
            ok = (a >= 0) & (b >= 0)
            hput(a[ok], b[ok], Hs[ok])
            # --- terminal cost and terminal equality at x_N, dt
            r_te = m
            y_te = ysl(r_te, md.nte)
            td = md.terminal_diff(X[i][-1], dt, np.zeros(md.nte) if y_te is None else y_te)
            yc = np.concatenate([ix[N], [iT]])
            ys = np.ones(nx + 1)
            ys[nx] = 1.0 / N
            yk = yc >= 0
            if md.nte:
                add_rows("te", i, td.te)
                rr = np.broadcast_to((r_te + np.arange(md.nte))[:, None], td.tey.shape)
                vv = td.tey * ys
                kk2 = np.broadcast_to(yk, td.tey.shape)
                put(rr[kk2], np.broadcast_to(yc, td.tey.shape)[kk2], vv[kk2])
            grad[yc[yk]] += (td.lfy * ys)[yk]
            Ht = td.lfyy * ys[:, None] * ys[None, :]
            a, b = np.meshgrid(yc, yc, indexing="ij")
            ok = (a >= 0) & (b >= 0)
            hput(a[ok], b[ok], Ht[ok])
            # --- duration bound
            if act.T[i]:
                bound = ph.t_max if act.T[i] > 0 else ph.t_min
                r0 = add_rows("Tb", i, [act.T[i] * (T[i] - bound)], [(i, "Tb", act.T[i])])
                put([r0], [iT], [float(act.T[i])])
        self.m = m
        self.c = np.concatenate(c_parts)
        self.grad = grad
        self.A = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(m, n)
        )
        Hm = sp.csr_matrix((np.concatenate(hv), (np.concatenate(hr), np.concatenate(hc))), shape=(n, n))
        self.H = (Hm + Hm.T) * 0.5

    def residual(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.grad + self.A.T @ y, self.c

    def block(self, y: np.ndarray, i: int, kind: str) -> np.ndarray:
        for p, k, s in self.blocks:
            if p == i and k == kind:
                return y[s]
        return np.zeros(0)


def newton_polish(
    problem: Problem,
    X: list[np.ndarray],
    U: list[np.ndarray],
    T: np.ndarray,
    mult: Multipliers,
    *,
    tol_feasibility: float = 1e-6,
    tol_stationarity: float = 1e-6,
    max_iterations: int = MAX_NEWTON_STEPS,
    max_active_changes: int = MAX_NEWTON_STEPS,
    active_tol: float = 1e-8,
    lam_tol: float = 1e-8,
    delta_max: float = 1e-14,
    exact: bool = True,
    nonmonotone_memory: int = 10,
    verbose: bool = False,
) -> PolishResult:
    """Newton's method on the KKT conditions of the problem on an active set that it corrects.

    ``X, U, T, mult``: the AL iterate and its multiplier estimates.  A model inequality row starts active
    if it is within ``active_tol`` of its bound or violated, or carries a positive multiplier; controls and
    durations exactly at a bound start fixed there.  Converged: every row of the active problem holds to
    ``tol_feasibility`` * 1e-2, the Lagrangian gradient is below ``tol_stationarity`` (measured again by
    the solver's adjoint on the single-shooting reduction), active multipliers are >= -tol_stationarity and
    inactive rows hold.  Box-mode control bounds (clipped) are the only bounds the adjoint projects.
    The line search is non-monotone (Grippo, Lampariello & Lucidi 1986): a step is accepted if it lowers
    the KKT residual below the largest of the last ``nonmonotone_memory`` iterates' (1: monotone;
    measured on catch-high from AL iteration 900, 497 Newton steps with 1, 190 with 10).
    """
    lay = _Layout(problem)
    T = np.asarray(T, float).copy()
    act = _Active([], [], [], [])
    for i, ph in enumerate(problem.phases):
        d = ph.model.evaluate(X[i], U[i], T[i] / ph.n_knots)
        h = d[3]
        lam = mult.ineq[i][:, : ph.model.nh] if mult.ineq[i].size else np.zeros_like(h)
        act.h.append((h > -active_tol) | (lam > lam_tol * max(1.0, float(np.abs(lam).max(initial=0.0)))))
        act.ub.append(np.isfinite(ph.u_ub)[None, :] & (U[i] >= ph.u_ub[None, :] - active_tol))
        act.lb.append(np.isfinite(ph.u_lb)[None, :] & (U[i] <= ph.u_lb[None, :] + active_tol))
        side = 0
        if ph.free and T[i] >= ph.t_max - active_tol:
            side = 1
        elif ph.free and T[i] <= ph.t_min + active_tol:
            side = -1
        act.T.append(side)
    w = lay.pack(X, U, T)
    y = None
    reg_w = 0.0
    it = changes = 0
    msg = "iteration limit"
    converged = False
    K_next = None  # the accepted trial's KKT data: the next iterate's, not built twice
    carry = None  # (K, y) of the previous working set: its multipliers start the new one
    added = True  # rows joined the working set since the last dependency check (a release cannot add one)
    recent: list[float] = []  # KKT residuals of the last iterates (non-monotone line search)
    while it < max_iterations:
        K = K_next if K_next is not None else _KKT(problem, lay, w, T, act, y, exact and y is not None)
        K_next = None
        if y is None or y.size != K.m:
            y = _carry_duals(*carry, K) if carry is not None else _initial_duals(K)
            dropped = _drop_dependent(K, y, act) if added else 0
            added = False
            if dropped:
                if verbose:
                    print(f"polish: {dropped} linearly dependent working-set rows released")
                carry = (K, y)
                K = _KKT(problem, lay, w, T, act, None, False)
                y = _carry_duals(*carry, K)
            K = _KKT(problem, lay, w, T, act, y, exact)
            carry = None
        r_d, r_p = K.residual(y)
        res0 = float(np.linalg.norm(r_d) ** 2 + np.linalg.norm(r_p) ** 2)
        recent = (recent + [res0])[-max(1, nonmonotone_memory) :]
        res_ref = max(recent)
        if verbose:
            print(f"polish it {it:2d} |c|={np.abs(r_p).max():.2e} |dL|={np.abs(r_d).max():.2e} rows={K.m}")
        if np.abs(r_p).max() <= 1e-2 * tol_feasibility and np.abs(r_d).max() <= 1e-2 * tol_stationarity:
            change = _update_active(problem, K, y, act, tol_stationarity, tol_feasibility)
            if change is None:
                converged = True
                msg = "KKT conditions hold on the active set"
                break
            changes += 1
            if verbose:
                print(f"polish active set: {change}")
            if changes > max_active_changes:
                msg = f"active set still changing after {max_active_changes} changes"
                break
            carry, y = (K, y), None  # rows changed: the shared rows keep their multipliers
            added = change.startswith("add")
            continue
        n, m = lay.n, K.m
        # stabilised SQP (primal-dual AL on the Newton system, Wright 1998 / Gill-Robinson): the dual
        # block -delta I keeps a degenerate active set (dependent rows, e.g. both cone sides and the
        # normal-force bound at a zero contact force) solvable; delta shrinks with the residual
        delta = min(delta_max, max(1e-14, np.sqrt(res0)))
        rhs = -np.concatenate([K.grad, K.c + delta * y])
        sol = None
        for _ in range(12):
            KKT = sp.bmat(
                [[K.H + reg_w * sp.identity(n), K.A.T], [K.A, -delta * sp.identity(m)]], format="csc"
            )
            try:
                lu = spla.splu(KKT)
                cand = lu.solve(rhs)
                for _ in range(3):  # iterative refinement (the KKT matrix is badly scaled)
                    cand = cand + lu.solve(rhs - KKT @ cand)
            except RuntimeError:
                cand = None
            if cand is not None and np.all(np.isfinite(cand)):
                dz_c, dy_c = cand[:n], cand[n:] - y
                # inertia-free curvature test (Chiang & Zavala 2016): the step sees positive curvature
                curv = dz_c @ (K.H @ dz_c) + reg_w * (dz_c @ dz_c) + delta * (dy_c @ dy_c)
                if curv >= 1e-10 * (dz_c @ dz_c):
                    sol = cand
                    break
            reg_w = max(1e-8, 10.0 * reg_w)
        if sol is None:
            msg = f"no Newton step with positive curvature (primal regularisation {reg_w:.0e})"
            break
        reg_w = reg_w / 10.0 if reg_w > 1e-8 else 0.0
        dz, y_new = sol[:n], sol[n:]
        # a duration bound that the full step would cross joins the working set; the step is recomputed
        blocked = _block_durations(problem, K, dz, act, 1e-2 * tol_feasibility)
        if blocked:
            changes += 1
            if verbose:
                print(f"polish: {blocked} duration bounds fixed")
            if changes > max_active_changes:
                msg = f"active set still changing after {max_active_changes} changes"
                break
            carry, y, added = (K, y), None, True
            continue
        dy = y_new - y
        alpha = 1.0
        accepted = False
        while alpha >= 1.0 / 1024:
            w_c, y_c = w + alpha * dz, y + alpha * dy
            try:
                Kc = _KKT(problem, lay, w_c, T, act, y_c, exact)
                rd, rp = Kc.residual(y_c)
                res = float(np.linalg.norm(rd) ** 2 + np.linalg.norm(rp) ** 2)
            except (FloatingPointError, ValueError):
                res = np.inf
            if np.isfinite(res) and res < (1 - 2e-4 * alpha) * res_ref:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            msg = f"no decrease of the KKT residual along the Newton step (residual {res0:.1e})"
            break
        # ratio test (the primal active-set QP step, Nocedal & Wright 16.5): the step stops at the first
        # inactive row or control bound that its linearisation would cross, and that row joins the working set
        block = _ratio_test(problem, K, dz, act, alpha, 1e-2 * tol_feasibility)
        if verbose:
            where = "" if block is None else f", blocked at {block[0]:.3g} by row {block[2]}"
            print(f"polish step alpha={alpha:.3g} reg={reg_w:.0e} |dz|={np.abs(dz).max():.1e}{where}")
        if block is not None:
            a_b, mask, pos = block
            w, carry, y, K_next, added = w + a_b * dz, (K, y + a_b * dy), None, None, True
            mask[pos] = True
            changes += 1
            it += 1
            if changes > max_active_changes:
                msg = f"active set still changing after {max_active_changes} changes"
                break
            continue
        w, y, K_next = w_c, y_c, Kc
        it += 1
    Xo, Uo, To = lay.unpack(w, T)
    K = _KKT(problem, lay, w, To, act, y, False) if y is not None else None
    traj = gapped_trajectory(problem, Xo, Uo, To)  # (box clipping: a no-op at the fixed bounds)
    new_mult = _multipliers(problem, K, y, act) if K is not None else mult
    feas = max(violations(traj, True))
    stat = lagrangian_gradient(problem, traj, new_mult, box=True)
    if converged and not (feas <= tol_feasibility and stat <= tol_stationarity):
        converged = False
        msg = (
            f"Newton converged on the active set, the check does not: feasibility {feas:.1e}, KKT {stat:.1e}"
        )
    return PolishResult(converged, msg, Xo, Uo, To, new_mult, traj, it, changes, feas, stat)


def _initial_duals(K: _KKT) -> np.ndarray:
    """Minimum-norm least-squares multipliers ``min |grad J + A^T y|`` at the current point (dense SVD
    solve: the working set can be degenerate -- ``A`` rank-deficient -- and its multipliers span
    1e-2..1e5, where a sparse augmented-system solve or LSQR leaves residuals of ~1e-3, measured)."""
    import scipy.linalg as sl

    return sl.lstsq(K.A.T.toarray(), -K.grad, lapack_driver="gelsd")[0]


def _ratio_test(problem: Problem, K: _KKT, dz: np.ndarray, act: _Active, alpha: float, tol: float):
    """``(alpha_b, mask, position)`` of the first inactive model row or control bound that the linearised
    step ``alpha dz`` makes cross its bound (rows already violated by more than ``tol`` do not block:
    the active-set check adds them), or ``None`` if nothing blocks before ``alpha``."""
    best = None
    for i, ph in enumerate(problem.phases):
        zc = K.zc[i]
        dzz = np.where(zc >= 0, dz[np.maximum(zc, 0)], 0.0)  # (N, nz) step in each knot's z = (x, dt, u)
        if K.h_all[i].size:
            h = K.h_all[i]
            slope = np.einsum("kjz,kz->kj", K.hz_all[i], dzz)
            cand = (~act.h[i]) & (h <= tol) & (slope > 0)
            for p, kind, pos in act.dependent:
                if p == i and kind == "h":
                    cand[pos] = False
            if cand.any():
                ab = np.where(cand, -np.minimum(h, 0.0) / np.where(cand, slope, 1.0), np.inf)
                j = np.unravel_index(int(np.argmin(ab)), ab.shape)
                if ab[j] < alpha and (best is None or ab[j] < best[0]):
                    best = (float(ab[j]), act.h[i], j)
        du = dz[K.lay.iu[i]]
        u = K.U[i]
        for mask, room, rate in (
            (act.ub[i], ph.u_ub[None, :] - u, du),
            (act.lb[i], u - ph.u_lb[None, :], -du),
        ):
            cand = (~mask) & np.isfinite(room) & (rate > 0)
            kind = "ub" if mask is act.ub[i] else "lb"
            for p, k, pos in act.dependent:
                if p == i and k == kind:
                    cand[pos] = False
            if cand.any():
                ab = np.where(cand, np.maximum(room, 0.0) / np.where(cand, rate, 1.0), np.inf)
                j = np.unravel_index(int(np.argmin(ab)), ab.shape)
                if ab[j] < alpha and (best is None or ab[j] < best[0]):
                    best = (float(ab[j]), mask, j)
    return best


def _drop_dependent(K: _KKT, y: np.ndarray, act: _Active, tol: float = 1e-8) -> int:
    """Release working-set inequality rows that are linearly dependent on the rows before them (LICQ fails
    at a degenerate vertex, e.g. both cone sides and the normal-force bound at a zero contact force, and the
    KKT matrix is then singular).  Order: every equality row first, then the working-set inequalities by
    decreasing multiplier, so the rows that carry the multipliers are kept; a column of the unpivoted QR
    of the rows (transposed) in that order whose diagonal falls below ``tol`` times the largest is
    dependent.  The QR runs on the rows condensed onto the controls and durations (:func:`_condensed`):
    the dynamics and link rows, which pivot on every state, are eliminated first.  Released rows are
    remembered in ``act.dependent`` so that the ratio test does not add them straight back."""
    import scipy.linalg as sl

    kinds = np.empty(K.m, object)
    where = [None] * K.m
    for p, kind, s in K.blocks:
        kinds[s] = kind
        for j in range(s.start, s.stop):
            where[j] = (p, kind, j - s.start)
    isin = np.isin(kinds, ["h", "ub", "lb", "Tb"])
    if not isin.any():
        return 0
    rows, B = _condensed(K, np.isin(kinds, ["link", "dyn"]))
    ineq = np.nonzero(isin[rows])[0]
    order = np.concatenate([np.nonzero(~isin[rows])[0], ineq[np.argsort(-y[rows[ineq]], kind="stable")]])
    R = sl.qr(B[order].T, mode="r", overwrite_a=True, check_finite=False)[0]
    dg = np.zeros(order.size)  # (beyond the number of columns every row is dependent)
    dg[: min(R.shape)] = np.abs(np.diag(R))
    dep = [j for j in rows[order[dg < tol * dg.max()]] if isin[j]]
    release = []  # (positions first: the working-set masks are indexed in their current order)
    for j in dep:
        p, kind, r = where[j]
        if kind in ("h", "ub", "lb"):
            mask = {"h": act.h, "ub": act.ub, "lb": act.lb}[kind][p]
            pos = tuple(np.argwhere(mask)[r])
            release.append((mask, pos))
            act.dependent.add((p, kind, pos))
        else:
            act.T[p] = 0
    for mask, pos in release:
        mask[pos] = False
    # (the released rows are dependent, so they still hold where the kept ones do, to first order)
    return len(dep)


def _condensed(K: _KKT, pivots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows of ``K.A`` that are not ``pivots`` with the pivot rows eliminated: ``(rows, B)``, ``B`` dense
    on the non-state columns.  The pivot rows (dynamics ``f(x_k, u_k) − x_{k+1}`` and the links into each
    phase's ``x_0``) have a block-triangular state part ``E_s`` with ±I on its diagonal, so it is always
    invertible; a row ``[b_s, b_f]`` becomes ``b_f − b_s E_s⁻¹ E_f``, the single-shooting (condensed)
    Jacobian.  Elimination keeps every linear dependence of the rows on each other and on the pivot rows,
    which is what :func:`_drop_dependent` tests (the same rows as the dense QR of all of ``A``, 43 of 43
    calls on catch-high and 29 of 29 on catch-exp, at 7x less time, measured); the matrix it factors has
    the controls' and durations' width instead of every unknown's.  Without a square pivot block every
    row is returned as it is (the pivot rows then stay in the QR, as equalities)."""
    lay = K.lay
    scols = np.concatenate([ix.ravel() for ix in lay.ix])
    prow = np.nonzero(pivots)[0]
    rows = np.nonzero(~pivots)[0]
    A = K.A.tocsr()
    if prow.size != scols.size:
        return np.arange(K.m), A.toarray()
    free = np.ones(lay.n, bool)
    free[scols] = False
    E, Bm = A[prow], A[rows]
    Z = spla.splu(E[:, scols].T.tocsc()).solve(Bm[:, scols].T.toarray())  # E_s^T Z = B_s^T
    return rows, Bm[:, free].toarray() - (E[:, free].T @ Z).T


def _carry_duals(K_old: _KKT, y_old: np.ndarray, K: _KKT) -> np.ndarray:
    """The previous working set's multipliers on the rows the new one shares with it, zero on new rows
    (the active-set method's update; a least-squares estimate at every change cost 0.27 s each)."""
    old = dict(zip(K_old.keys, y_old, strict=True))
    return np.array([old.get(k, 0.0) for k in K.keys])


def _block_durations(problem: Problem, K: _KKT, dz: np.ndarray, act: _Active, tol: float) -> int:
    """Fix every free duration that the full step would move past its bound (the active-set QP's ratio
    test, taken at the full step) at that bound; returns how many.  (Model rows and control bounds join one
    at a time, by :func:`_ratio_test`: this full-step rule added hundreds of them at the first, long
    steps and converged nowhere, measured.)"""
    added = 0
    for i, ph in enumerate(problem.phases):
        if ph.free and not act.T[i]:
            Tn = K.T[i] + dz[K.lay.iT[i]]
            if Tn > ph.t_max + tol:
                act.T[i], added = 1, added + 1
            elif Tn < ph.t_min - tol:
                act.T[i], added = -1, added + 1
    return added


def _multipliers(problem: Problem, K: _KKT, y: np.ndarray, act: _Active) -> Multipliers:
    eq, ineq, te = [], [], []
    for i, ph in enumerate(problem.phases):
        md, N = ph.model, ph.n_knots
        eq.append(K.block(y, i, "g").reshape(N, md.ng))
        lam = np.zeros((N, md.nh))
        lam[act.h[i]] = K.block(y, i, "h")
        ineq.append(lam)
        te.append(K.block(y, i, "te").copy())
    return Multipliers(eq, ineq, te)


def _update_active(problem: Problem, K: _KKT, y: np.ndarray, act: _Active, tol_d: float, tol_p: float):
    """One primal-dual active-set correction; ``None`` if the active set is optimal."""
    worst_d, worst_p = None, None
    for i, ph in enumerate(problem.phases):
        for kind in ("h", "ub", "lb", "Tb"):
            lam = K.block(y, i, kind)
            if lam.size and lam.min() < -tol_d and (worst_d is None or lam.min() < worst_d[0]):
                worst_d = (float(lam.min()), i, kind, int(np.argmin(lam)))
        # inactive model rows and bounds that the point violates
        md = ph.model
        h = md.evaluate(K.X[i], K.U[i], K.T[i] / ph.n_knots)[3]
        hv = np.where(act.h[i], -np.inf, h)
        if hv.size and hv.max() > tol_p * 1e-2 and (worst_p is None or hv.max() > worst_p[0]):
            worst_p = (float(hv.max()), i, "h", np.unravel_index(int(np.argmax(hv)), hv.shape))
        for kind, viol in (
            ("ub", np.where(act.ub[i], -np.inf, K.U[i] - ph.u_ub[None, :])),
            ("lb", np.where(act.lb[i], -np.inf, ph.u_lb[None, :] - K.U[i])),
        ):
            if viol.size and viol.max() > 0 and (worst_p is None or viol.max() > worst_p[0]):
                worst_p = (float(viol.max()), i, kind, np.unravel_index(int(np.argmax(viol)), viol.shape))
        if ph.free and not act.T[i]:
            for side, v in ((1, K.T[i] - ph.t_max), (-1, ph.t_min - K.T[i])):
                if v > 0 and (worst_p is None or v > worst_p[0]):
                    worst_p = (float(v), i, "Tb", side)
    if worst_d is not None:
        _, i, kind, j = worst_d
        if kind == "h":
            kk = np.argwhere(act.h[i])[j]
            act.h[i][tuple(kk)] = False
        elif kind in ("ub", "lb"):
            mask = act.ub[i] if kind == "ub" else act.lb[i]
            kk = np.argwhere(mask)[j]
            mask[tuple(kk)] = False
        else:
            act.T[i] = 0
        return f"release {kind} row of phase {i} (multiplier {worst_d[0]:.1e})"
    if worst_p is not None:
        _, i, kind, j = worst_p
        if kind == "h":
            act.h[i][j] = True
        elif kind in ("ub", "lb"):
            (act.ub[i] if kind == "ub" else act.lb[i])[j] = True
        else:
            act.T[i] = j
        return f"add {kind} row of phase {i} (violation {worst_p[0]:.1e})"
    return None
