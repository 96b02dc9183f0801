"""The LQ subproblem of one FT-CDDP Newton step and its Riccati solution (Eq. 10-17), compiled with numba.

One phase at a time, on the stage variable ``z = (x, T, u)`` (``nz = nx + 1 + nu``): the phase duration
``T`` is carried as a constant extra state ``y = (x, T)`` (``T' = T``), so the recursion propagates
``V_t, V_tx, V_tt`` (Eq. 16) beside ``V_x, V_xx``; the model's derivatives come w.r.t. ``dt = T / N`` and
are scaled by ``s = 1 / N`` here.  Multiple shooting: the states are iterates of their own and the
linearised dynamics ``dx' = A dx + a dT + B du + d`` carry the defect ``d = f(x, u) - x'``.

Path rows (equalities ``g``, inequalities ``h``, control bounds) enter through their dual blocks in the
KKT matrix (15), eliminated exactly: a row adds ``W c_z^T c_z`` to the Hessian and ``G c_z^T`` to the
gradient (``W``, ``G`` from the row's treatment: a proximal equality ``1/delta``, ``lam + g/delta``; a
barrier inequality ``z/s``, ``(z/s) r + mu/s`` with ``r = h + s``).  ``W`` and the Hessian make the
*matrix* of the step (:func:`factor_phase`), ``G``, the defects and the residuals its *right-hand side*
(:func:`solve_phase`), so one factorisation serves several steps (the barrier probe, second-order
corrections).  The rows' Jacobians are read through their sparsity pattern (``rp``, ``ci``: CSR).

:func:`factor_all` and :func:`solve_all` run the recursion over all phases in one call each: the loop over
the phases, the coupling at the resets (``P_N += J^T V J + H_r``, ``p_N += J^T (v + V gap)``), the
elimination of a free duration (Eq. 17) and the forward rollout through the resets inside the kernel
(:class:`.newton.Factorization` with ``compiled=False`` runs the same phase by phase from Python). They live
in this module because numba's cache of a kernel is not renewed when a kernel it calls changes in another
file.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_OPTS = dict(cache=True, error_model="numpy", boundscheck=False)
_WARM = [False]


def warm_up(phases: tuple[int, ...] = (1, 2, 3)) -> None:
    """Load the kernels from numba's cache (compile them if it does not hold them): numba's first call in a
    process costs about 0.4 s and the multi-phase sweeps 30 ms each per phase count, once; :class:`.FTCDDP`
    calls this when built (for problems of 1-3 phases: the Table I OCPs and their tails), so no solve
    pays for it."""
    if _WARM[0]:
        return
    one, idx, none = np.ones((1, 1)), np.zeros(0, dtype=np.int64), np.zeros((1, 0))
    fraction_to_boundary(one, one, 0.99, 1.0)
    dual_trial(one, one, 1.0, one, 0.1, 1e10, np.ones((1, 1)))
    row_weights(0, one, one, 1e-8, one)
    row_rhs(0, none, none, 1e-8, one, one, one, 0.1, one)
    phase_measures(one, np.ones((2, 1)), np.ones(1), one, 0, one, one, np.zeros(0), np.zeros(0), np.zeros(0))
    adjoint(np.ones((1, 1, 2)), np.ones((1, 2)), np.ones((1, 1, 2)), one, idx, idx, 1.0, np.ones(1))
    f3, f2, f1, i1 = np.zeros((1, 1, 1)), np.zeros((1, 1)), np.zeros(1), np.zeros(1, dtype=np.int64)
    for n in phases:  # the sweeps' signatures depend on the number of phases (tuples of n arrays)
        t3, t2, t1, ti = (f3,) * n, (f2,) * n, (f1,) * n, (i1,) * n
        free, ng = np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.int64)
        fa = (t3, t3, t3, ti, ti, ti, ti, t2, t2, t2, t2, free, t1, 1.0, t3, t3, t3, t3, t2, t1, f1)
        sa = (t3, t3, t3, t3, t2, t1, f1, free, t2, t1, t2, t3, ti, ti, ti, ti, t2, ng,
              t2, t2, t2, t2, t2, t2, t1, t1, t1, t1, t1, t1, 1.0, 1.0,
              t2, t2, t2, t2, t2, t2, t2, t2, t2, f1, t1, t1, t1)  # fmt: skip
        factor_all.compile(tuple(nb.typeof(a) for a in fa))
        solve_all.compile(tuple(nb.typeof(a) for a in sa))
    _WARM[0] = True


@nb.njit(**_OPTS)
def _cholesky(A, L, n):
    """``A = L L^T`` on the leading ``n x n`` block; False if ``A`` is not positive definite."""
    for j in range(n):
        v = A[j, j]
        for m in range(j):
            v -= L[j, m] * L[j, m]
        if not v > 0.0:
            return False
        d = np.sqrt(v)
        L[j, j] = d
        for i in range(j + 1, n):
            w = A[i, j]
            for m in range(j):
                w -= L[i, m] * L[j, m]
            L[i, j] = w / d
    return True


@nb.njit(**_OPTS)
def _chol_solve(L, b, n):
    """Solve ``L L^T x = b`` in place."""
    for i in range(n):
        v = b[i]
        for m in range(i):
            v -= L[i, m] * b[m]
        b[i] = v / L[i, i]
    for i in range(n - 1, -1, -1):
        v = b[i]
        for m in range(i + 1, n):
            v -= L[m, i] * b[m]
        b[i] = v / L[i, i]


@nb.njit(**_OPTS)
def row_weights(ng, z, s, delta, W):
    """``W`` (N, ng + nI): ``1/delta`` on the equality rows, ``z/s`` on the inequality rows."""
    N = W.shape[0]
    for k in range(N):
        for r in range(ng):
            W[k, r] = 1.0 / delta
        for r in range(z.shape[1]):
            W[k, ng + r] = z[k, r] / s[k, r]


@nb.njit(**_OPTS)
def row_rhs(ng, lam, g, delta, z, s, r, mu, G):
    """``G`` (N, ng + nI): ``lam + g/delta`` on the equality rows, ``(z/s) r + mu/s`` on the inequality
    rows (``g`` and ``r = h + s`` the residuals the step is to remove)."""
    N = G.shape[0]
    for k in range(N):
        for j in range(ng):
            G[k, j] = lam[k, j] + g[k, j] / delta
        for j in range(z.shape[1]):
            G[k, ng + j] = z[k, j] / s[k, j] * r[k, j] + mu / s[k, j]


@nb.njit(**_OPTS)
def factor_phase(fz, lzz, cj, rp, ci, ub_idx, lb_idx, W, s, PN, rho, Fy, P, L, K):
    """Riccati recursion of the step's matrix over one phase (Eq. 10, 14-16) on ``y = (x, T)``.

    Per knot the stage Hessian ``H`` is the cost's or Lagrangian's ``lzz`` (w.r.t. ``(x, dt, u)``, ``dt``
    scaled to ``T``) plus ``W[k, r] c_z c_z^T`` for every model row ``r`` (Jacobians ``cj`` (N, nr, nz),
    pattern ``rp``/``ci``) and bound row (``nr ..``: ``u[ub_idx] <= u_ub``, then ``u[lb_idx] >= u_lb``);
    ``Q = H + G^T P' G`` with ``G = [[A, a, B], [0, 1, 0]]``, ``Q_uu = L L^T`` (``rho`` added to the
    diagonal of ``Q_xx`` and ``Q_uu``: the trust region's Levenberg-Marquardt term), the feedback
    ``K = -Q_uu^-1 Q_uy`` and ``P = Q_yy + Q_uy^T K``.  ``PN`` is the value's Hessian at the phase end.
    Fills ``Fy`` (N, nx, nz) (the dynamics Jacobian w.r.t. ``(x, T, u)``), ``P`` (N+1, ny, ny), ``L``
    (N, nu, nu), ``K`` (N, nu, ny).  Returns the knot whose ``Q_uu`` is not positive definite, or -1."""
    N, nx, nz = fz.shape
    ny = nx + 1
    nu = nz - ny
    nr = cj.shape[1]
    nub = ub_idx.shape[0]
    M = np.empty((ny, nz))
    Q = np.empty((nz, nz))
    cr = np.empty(nz)
    col = np.empty(max(nu, 1))
    P[N] = PN
    for k in range(N - 1, -1, -1):
        for i in range(nx):
            for j in range(nz):
                Fy[k, i, j] = fz[k, i, j]
            Fy[k, i, nx] *= s
        Pn = P[k + 1]
        for a in range(ny):  # M = P' G (axpy form: contiguous inner loops)
            for j in range(nz):
                M[a, j] = 0.0
            M[a, nx] = Pn[a, nx]
            for b in range(nx):
                pab = Pn[a, b]
                for j in range(nz):
                    M[a, j] += pab * Fy[k, b, j]
        for i in range(nz):  # Q = H + G^T M
            si = s if i == nx else 1.0
            for j in range(nz):
                Q[i, j] = lzz[k, i, j] * si * (s if j == nx else 1.0)
        for j in range(nz):
            Q[nx, j] += M[nx, j]
        for b in range(nx):
            for i in range(nz):
                fbi = Fy[k, b, i]
                if fbi != 0.0:
                    for j in range(nz):
                        Q[i, j] += fbi * M[b, j]
        for r in range(nr):  # + W c_z c_z^T: the row's nonzeros times the whole (contiguous) row
            w = W[k, r]
            if w == 0.0:
                continue
            for j in range(nz):
                cr[j] = cj[k, r, j]
            cr[nx] *= s
            for ia in range(rp[r], rp[r + 1]):
                a = ci[ia]
                wa = w * cr[a]
                for j in range(nz):
                    Q[a, j] += wa * cr[j]
        for j in range(nub + lb_idx.shape[0]):
            a = nx + 1 + (ub_idx[j] if j < nub else lb_idx[j - nub])
            Q[a, a] += W[k, nr + j]
        for i in range(nu):
            Q[ny + i, ny + i] += rho
        for i in range(nx):
            Q[i, i] += rho
        Lk = L[k]
        if nu > 0:
            if not _cholesky(Q[ny:, ny:], Lk, nu):
                return k
            for j in range(ny):
                for i in range(nu):
                    col[i] = -Q[ny + i, j]
                _chol_solve(Lk, col, nu)
                for i in range(nu):
                    K[k, i, j] = col[i]
        for a in range(ny):
            for b in range(a, ny):
                v = Q[a, b]
                for i in range(nu):
                    v += Q[ny + i, a] * K[k, i, b]
                P[k, a, b] = v
                P[k, b, a] = v
    return -1


@nb.njit(**_OPTS)
def solve_phase(Fy, d, lz, cj, rp, ci, ub_idx, lb_idx, G, s, pN, P, L, K, p, kff):
    """Riccati recursion of the step's right-hand side over one phase, with the factorisation of
    :func:`factor_phase`: the gradient ``q = lz + sum_r G[k, r] c_z`` (w.r.t. ``(x, T, u)``),
    ``Vd = p' + P' [d; 0]``, ``Q_z = q + G^T Vd``, the feedforward ``kff = -Q_uu^-1 Q_u`` and
    ``p = Q_y + K^T Q_u``.  ``d`` (N, nx) the defects, ``pN`` the value's gradient at the phase end.
    Fills ``p`` (N+1, ny) and ``kff`` (N, nu)."""
    N, nx, nz = Fy.shape
    ny = nx + 1
    nu = nz - ny
    nr = cj.shape[1]
    nub = ub_idx.shape[0]
    Vd = np.empty(ny)
    Qz = np.empty(nz)
    col = np.empty(max(nu, 1))
    p[N] = pN
    for k in range(N - 1, -1, -1):
        for a in range(nz):
            Qz[a] = lz[k, a]
        Qz[nx] *= s
        for r in range(nr):
            gr = G[k, r]
            if gr != 0.0:
                for ia in range(rp[r], rp[r + 1]):
                    a = ci[ia]
                    Qz[a] += gr * cj[k, r, a] * (s if a == nx else 1.0)
        for j in range(nub + lb_idx.shape[0]):
            if j < nub:
                Qz[nx + 1 + ub_idx[j]] += G[k, nr + j]
            else:
                Qz[nx + 1 + lb_idx[j - nub]] -= G[k, nr + j]
        Pn, pn = P[k + 1], p[k + 1]
        for a in range(ny):
            v = pn[a]
            for b in range(nx):
                v += Pn[a, b] * d[k, b]
            Vd[a] = v
        Qz[nx] += Vd[nx]
        for b in range(nx):
            vb = Vd[b]
            for i in range(nz):
                Qz[i] += Fy[k, b, i] * vb
        if nu > 0:
            for i in range(nu):
                col[i] = -Qz[ny + i]
            _chol_solve(L[k], col, nu)
            for i in range(nu):
                kff[k, i] = col[i]
        for a in range(ny):
            v = Qz[a]
            for i in range(nu):
                v += K[k, i, a] * Qz[ny + i]
            p[k, a] = v


@nb.njit(**_OPTS)
def forward_phase(
    Fy,
    d,
    kff,
    K,
    P,
    p,
    lz,
    s,
    dx0,
    dT,
    cj,
    ub_idx,
    lb_idx,
    ng,
    gres,
    rres,
    delta,
    z,
    sl,
    mu,
    dx,
    du,
    pi,
    dlam,
    ds,
    dz,
):
    """Linear rollout of the step over one phase, ``du = kff + K [dx; dT]``, ``dx' = A dx + a dT + B du +
    d``; the costates ``pi_k = p_k + P_k [dx_k; dT]`` (the value gradient: the multipliers of the dynamics
    rows reaching knot k); the dual step of Eq. (14) on every row from its linearised change ``c_z dz``:
    ``dlam = (g + c_z dz)/delta`` (equalities), ``ds = -(r + c_z dz)``, ``dz = mu/s - z + (z/s)(r + c_z dz)``
    (inequalities, ``r = h + s``).  Returns ``sum_k lz_k . dz_k``: the slope of the cost along the step."""
    N, nx, nz = Fy.shape
    ny = nx + 1
    nu = nz - ny
    nr = cj.shape[1]
    nub = ub_idx.shape[0]
    slope = 0.0
    for i in range(nx):
        dx[0, i] = dx0[i]
    for k in range(N):
        for i in range(nu):
            v = kff[k, i] + K[k, i, nx] * dT
            for j in range(nx):
                v += K[k, i, j] * dx[k, j]
            du[k, i] = v
        for i in range(nx):
            v = p[k, i] + P[k, i, nx] * dT
            for j in range(nx):
                v += P[k, i, j] * dx[k, j]
            pi[k, i] = v
        sl_k = lz[k, nx] * s * dT
        for j in range(nx):
            sl_k += lz[k, j] * dx[k, j]
        for j in range(nu):
            sl_k += lz[k, ny + j] * du[k, j]
        slope += sl_k
        for r in range(nr + nub + lb_idx.shape[0]):
            if r < nr:
                v = cj[k, r, nx] * s * dT
                for j in range(nx):
                    v += cj[k, r, j] * dx[k, j]
                for j in range(nu):
                    v += cj[k, r, ny + j] * du[k, j]
            elif r < nr + nub:
                v = du[k, ub_idx[r - nr]]
            else:
                v = -du[k, lb_idx[r - nr - nub]]
            if r < ng:
                dlam[k, r] = (gres[k, r] + v) / delta
            else:
                q = r - ng
                rr = rres[k, q] + v
                ds[k, q] = -rr
                dz[k, q] = mu / sl[k, q] - z[k, q] + z[k, q] / sl[k, q] * rr
        for i in range(nx):
            v = d[k, i] + Fy[k, i, nx] * dT
            for j in range(nx):
                v += Fy[k, i, j] * dx[k, j]
            for j in range(nu):
                v += Fy[k, i, ny + j] * du[k, j]
            dx[k + 1, i] = v
    for i in range(nx):
        v = p[N, i] + P[N, i, nx] * dT
        for j in range(nx):
            v += P[N, i, j] * dx[N, j]
        pi[N, i] = v
    return slope


@nb.njit(**_OPTS)
def phase_measures(f, X, start, c, ng, cI, sl, te, cT, sT):
    """Residuals of one phase at an iterate: ``(theta, max |d|, max |g|, max [h]_+, max |h + s|,
    sum log s)`` with ``theta`` the 1-norm of the defects, the start gap, ``g``, ``te``, ``h + s`` and the
    duration rows' ``c_T + s_T``."""
    N, nx = f.shape
    theta = 0.0
    vd = 0.0
    veq = 0.0
    vin = 0.0
    vsl = 0.0
    logs = 0.0
    for i in range(nx):
        e = abs(start[i] - X[0, i])
        theta += e
        vd = max(vd, e)
    for k in range(N):
        for i in range(nx):
            e = abs(f[k, i] - X[k + 1, i])
            theta += e
            vd = max(vd, e)
        for j in range(ng):
            e = abs(c[k, j])
            theta += e
            veq = max(veq, e)
        for j in range(cI.shape[1]):
            vin = max(vin, cI[k, j])
            e = abs(cI[k, j] + sl[k, j])
            theta += e
            vsl = max(vsl, e)
            logs += np.log(sl[k, j])
    for j in range(te.shape[0]):
        e = abs(te[j])
        theta += e
        veq = max(veq, e)
    for j in range(cT.shape[0]):
        vin = max(vin, cT[j])
        e = abs(cT[j] + sT[j])
        theta += e
        vsl = max(vsl, e)
        logs += np.log(sT[j])
    return theta, vd, veq, vin, vsl, logs


@nb.njit(**_OPTS)
def dual_trial(z, dz, a, s, mu, kappa, out):
    """``out = clip(z + a dz, mu / (kappa s), kappa mu / s)`` (2-d arrays): the trial's inequality
    multipliers within IPOPT's safeguard around ``mu / s``."""
    for k in range(z.shape[0]):
        for j in range(z.shape[1]):
            v = z[k, j] + a * dz[k, j]
            lo = mu / (kappa * s[k, j])
            hi = kappa * mu / s[k, j]
            out[k, j] = min(max(v, lo), hi)


@nb.njit(**_OPTS)
def fraction_to_boundary(v, dv, tau, a):
    """``min(a, max alpha)`` with ``v + alpha dv >= (1 - tau) v`` (2-d arrays)."""
    for k in range(v.shape[0]):
        for j in range(v.shape[1]):
            if dv[k, j] < 0.0:
                a = min(a, -tau * v[k, j] / dv[k, j])
    return a


@nb.njit(**_OPTS)
def adjoint(fz, lz, cj, lam, ub_idx, lb_idx, s, piN):
    """Stationarity of the Lagrangian at multipliers ``lam`` (N, nr + nb): the costates that zero its
    state gradient, ``pi_k = l_x + c_x^T lam + A^T pi_{k+1}`` from ``pi_N = piN``, and what is left in
    the control and duration gradients.  Returns ``(pi_0, max_k |dL/du_k|, dL/dT)``."""
    N, nx, nz = fz.shape
    nr = cj.shape[1]
    nu = nz - nx - 1
    nub = ub_idx.shape[0]
    pi = piN.copy()
    nxt = np.empty(nx)
    gu_max = 0.0
    gT = 0.0
    g = np.empty(nz)
    for k in range(N - 1, -1, -1):
        for a in range(nz):
            v = lz[k, a]
            for i in range(nx):
                v += fz[k, i, a] * pi[i]
            for r in range(nr):
                lr = lam[k, r]
                if lr != 0.0:
                    v += lr * cj[k, r, a]
            g[a] = v
        for j in range(ub_idx.shape[0] + lb_idx.shape[0]):
            lr = lam[k, nr + j]
            if lr != 0.0:
                if j < nub:
                    g[nx + 1 + ub_idx[j]] += lr
                else:
                    g[nx + 1 + lb_idx[j - nub]] -= lr
        for i in range(nu):
            gu_max = max(gu_max, abs(g[nx + 1 + i]))
        gT += s * g[nx]
        for i in range(nx):
            nxt[i] = g[i]
        pi[:] = nxt
    return pi, gu_max, gT


@nb.njit(**_OPTS)
def _affine(A, x, y):
    """``A x + y``."""
    out = np.empty(A.shape[0])
    for a in range(A.shape[0]):
        acc = 0.0
        for b in range(A.shape[1]):
            acc += A[a, b] * x[b]
        out[a] = y[a] + acc
    return out


@nb.njit(**_OPTS)
def factor_all(fz, lzz, cz, rp, ci, ub, lb, W, PN0, J, Hr, free, sig, rho, Fy, P, L, K, V, KT, STT):
    """Factorise every phase, last to first: the end value's Hessian ``PN0[i]`` plus, before a later
    phase, ``J^T V J + H_r`` (``V`` the later phase's start value Hessian after its duration is
    eliminated), then :func:`.factor_phase`; a free duration's curvature ``S_TT = P_TT + rho + sig_0 +
    sig_1`` gives its feedback ``KT = -P_Tx / S_TT`` and ``V = P_xx + P_xT KT``.  Returns the first phase
    (from the end) of the wrong inertia, or -1."""
    n = len(fz)
    for i in range(n - 1, -1, -1):
        N, nx = fz[i].shape[0], fz[i].shape[1]
        PN = PN0[i].copy()
        if i + 1 < n:
            Ji, Vn, H = J[i], V[i + 1], Hr[i]
            m = Ji.shape[0]
            VJ = np.zeros((m, nx))
            for a in range(m):
                for c in range(m):
                    v = Vn[a, c]
                    if v != 0.0:
                        for b in range(nx):
                            VJ[a, b] += v * Ji[c, b]
            for a in range(nx):
                for b in range(nx):
                    acc = 0.0
                    for c in range(m):
                        acc += Ji[c, a] * VJ[c, b]
                    PN[a, b] += acc + H[a, b]
        if factor_phase(
            fz[i], lzz[i], cz[i], rp[i], ci[i], ub[i], lb[i], W[i], 1.0 / N, PN, rho, Fy[i], P[i], L[i], K[i]
        ) >= 0:
            return i
        P0 = P[i][0]
        if free[i]:
            stt = P0[nx, nx] + rho + sig[i][0] + sig[i][1]
            if not stt > 0.0:
                return i
            STT[i] = stt
            for a in range(nx):
                KT[i][a] = -P0[nx, a] / stt
            for a in range(nx):
                for b in range(nx):
                    V[i][a, b] = P0[a, b] + P0[a, nx] * KT[i][b]
        else:
            STT[i] = 0.0
            for a in range(nx):
                KT[i][a] = 0.0
                for b in range(nx):
                    V[i][a, b] = P0[a, b]
    return -1


@nb.njit(**_OPTS)
def solve_all(
    Fy, P, L, K, V, KT, STT, free, tey, lfy, lz, cz, rp, ci, ub, lb, J, ng,
    lam, g, z, s, r, d, gap, lam_te, te, rT, sT, zT, mu, delta,
    G, p, kff, dx, du, pi, dlam, ds, dz, dT, dlam_te, dsT, dzT,
):  # fmt: skip
    """The step for the residuals ``(d, gap, g, te, r, rT)`` at the factorisation of :func:`factor_all`:
    the right-hand side's recursion last phase to first (:func:`.row_rhs`, the end gradient ``p_N =
    l_f,y + te_y^T (lam_te + te / delta) [+ J^T (v + V gap)]``, :func:`.solve_phase`, a free duration's
    step ``kT = -(p_T + G_T0 - G_T1) / S_TT``), then the forward rollout first to last
    (:func:`.forward_phase`, the duration step ``dT = kT + KT dx_0``, its rows' slack and multiplier
    steps, the terminal multipliers' ``(te + te_y dy) / delta``, ``dx_0' = J dx_N + gap'``).  Fills the
    outputs and returns the slope of the cost along the step."""
    n = len(Fy)
    kT = np.zeros(n)
    v = np.zeros(1)
    for i in range(n - 1, -1, -1):
        N, nx = Fy[i].shape[0], Fy[i].shape[1]
        ny = nx + 1
        row_rhs(ng[i], lam[i], g[i], delta, z[i], s[i], r[i], mu, G[i])
        w = np.empty(te[i].shape[0])
        for j in range(w.shape[0]):
            w[j] = lam_te[i][j] + te[i][j] / delta
        pN = np.empty(ny)
        for a in range(ny):
            acc = 0.0
            for j in range(w.shape[0]):
                acc += tey[i][j, a] * w[j]
            pN[a] = lfy[i][a] * (1.0 / N if a == nx else 1.0) + acc
        if i + 1 < n:
            Ji = J[i]
            m = Ji.shape[0]
            u = _affine(V[i + 1], gap[i + 1], v)
            for a in range(nx):
                acc = 0.0
                for c in range(m):
                    acc += Ji[c, a] * u[c]
                pN[a] += acc
        solve_phase(
            Fy[i], d[i], lz[i], cz[i], rp[i], ci[i], ub[i], lb[i], G[i], 1.0 / N, pN, P[i], L[i], K[i], p[i],
            kff[i],
        )
        v = np.empty(nx)
        if free[i]:
            g0 = zT[i][0] / sT[i][0] * rT[i][0] + mu / sT[i][0]
            g1 = zT[i][1] / sT[i][1] * rT[i][1] + mu / sT[i][1]
            kT[i] = -(p[i][0, nx] + g0 - g1) / STT[i]
            for a in range(nx):
                v[a] = p[i][0, a] + P[i][0, a, nx] * kT[i]
        else:
            for a in range(nx):
                v[a] = p[i][0, a]
    slope = 0.0
    dx0 = gap[0].copy()
    for i in range(n):
        N, nx = Fy[i].shape[0], Fy[i].shape[1]
        nT = rT[i].shape[0]
        rTi = np.empty(nT)
        if free[i]:
            acc = kT[i]
            for a in range(nx):
                acc += KT[i][a] * dx0[a]
            dT[i] = acc
            rTi[0] = rT[i][0] + dT[i]
            rTi[1] = rT[i][1] - dT[i]
        else:
            dT[i] = 0.0
            for j in range(nT):
                rTi[j] = rT[i][j]
        for j in range(nT):
            dsT[i][j] = -rTi[j]
            dzT[i][j] = mu / sT[i][j] - zT[i][j] + (zT[i][j] / sT[i][j]) * rTi[j]
        slope += forward_phase(
            Fy[i], d[i], kff[i], K[i], P[i], p[i], lz[i], 1.0 / N, dx0, dT[i], cz[i], ub[i], lb[i], ng[i],
            g[i], r[i], delta, z[i], s[i], mu, dx[i], du[i], pi[i], dlam[i], ds[i], dz[i],
        )
        xN = dx[i][N]
        for j in range(te[i].shape[0]):
            acc = tey[i][j, nx] * dT[i]
            for a in range(nx):
                acc += tey[i][j, a] * xN[a]
            dlam_te[i][j] = (te[i][j] + acc) / delta
        acc = 0.0
        for a in range(nx):
            acc += lfy[i][a] * xN[a]
        slope += acc + lfy[i][nx] * dT[i] / N
        if i + 1 < n:
            dx0 = _affine(J[i], xN, gap[i + 1])
    return slope
