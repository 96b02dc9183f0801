"""Backward pass of FT-CDDP (Eq. 10-17), compiled with numba.

Per knot the constrained QP of Eq. (14-15) is solved in its condensed form: the dual blocks of the KKT
matrix (15) are ``-mu I``, so eliminating ``[delta lambda; delta nu]_A`` (Schur complement) is exact and
leaves ``Q_uu + g_u^T g_u / mu + [h_u]_A^T [h_u]_A / mu``; the multiplier steps follow as
``delta lambda = (g + g_x dx + g_u du) / mu + lambda' - lambda`` (done implicitly by the outer update).
Those AL terms are assembled in :func:`al_stage_terms` before the recursion.

Free durations: the phase duration ``T`` is carried as an extra constant state ``y = (x, T)`` with
``T' = T``, so the recursion propagates ``V_t, V_tx, V_tt`` (Eq. 16) alongside ``V_x, V_xx``; at the
first knot of a free phase ``T`` is eliminated by Eq. (17), clamped to ``[t_min, t_max]``
(:func:`eliminate_duration`).  The later phase's duration is therefore eliminated before the earlier
phase is processed, and its update becomes an affine law in the state entering the phase.
"""

from __future__ import annotations

import numba as nb
import numpy as np

# strict IEEE arithmetic (no fastmath flags): with the size-specialised kernels below, "reassoc"/"contract"
# made a kernel compiled in this process round differently from the same kernel loaded from numba's cache
# (measured 2026-12-13: grasp-low's FT-CDDP plan 705 vs 884 iterations, cold vs warm cache); without them the
# results do not depend on the cache, and the benchmark ratios are unchanged (ddp_vs_ipopt, min 3.02).
_FM: set[str] = set()

_TAGS: dict[int, tuple[int, ...]] = {}


def size_tag(n: int) -> tuple[int, ...]:
    """A tuple of length ``n``: passed to a kernel, its length is part of the numba type, so the kernel is
    compiled (and cached) once per size with the size a constant and its small loops unrolled (measured
    ~3-4x faster Riccati sweeps at nx 2-4, nu 1-2 than with run-time sizes)."""
    t = _TAGS.get(n)
    if t is None:
        t = _TAGS[n] = (0,) * n
    return t


@nb.njit(cache=True, error_model="numpy", fastmath=_FM)
def backward_phase(
    fz,
    Lz,
    Lzz,
    fzz,
    exact,
    Vy_in,
    Vyy_in,
    p_in,
    reg,
    tx,
    tu,
    tg,
    k,
    K,
    lo,
    hi,
    has_box,
    gap,
    has_gap,
    W,
    gz,
    gv,
    has_eq,
    Y,
    gzz,
    use_gzz,
    lhe,
):
    """Riccati recursion over one phase on the augmented state ``y = (x, T)``.

    ``fz`` (N, nx, nz) dynamics Jacobian w.r.t. ``z = (x, T, u)``; ``Lz``, ``Lzz`` gradient and Hessian
    of the stage AL merit (Eq. 11); ``fzz`` the dynamics tensor when ``exact`` (full DDP).  ``Vy_in``,
    ``Vyy_in`` the value at the phase end, ``p_in`` the adjoint (exact gradient) at the phase end.
    ``lo``, ``hi`` (N, nu): box of the control step ``u_lb - ubar <= k <= u_ub - ubar`` (if ``has_box``);
    the reported control gradient is projected on that box (zero where a bound is active).
    ``tx``, ``tu``, ``tg``: :func:`size_tag` of ``nx``, ``nu`` and of ``ng`` if ``has_eq`` else 0 (the
    kernel is compiled per size).
    Fills ``k`` (N, nu), ``K`` (N, nu, ny); returns ``(fail_knot, Vy0, Vyy0, p0, dV1, dV2, grad_u_max,
    sg, sq)``.

    Equality rows solved in the QP (``has_eq``, no box): ``gz`` (N, ng, nz) the Jacobians of the path
    equalities w.r.t. ``z = (x, T, u)``, ``gv`` (N, ng) their values.  At a knot whose ``g_u`` has full row
    rank the control step satisfies the linearised equality exactly, ``g + g_y dy + g_u du = 0`` (the KKT
    system of Eq. 14-15 with the dual block ``-mu I`` replaced by 0 for these rows, range-space solve);
    ``Y[n]`` receives the QP multiplier of the rows, as a correction of the estimate ``lam + g/mu`` held in
    ``Lz`` (zero at a knot where ``g_u`` is rank deficient: there the rows stay AL terms only).  The AL
    terms of the rows stay in ``Q`` (on the linearised constraint they are constant), so ``dV1 + dV2`` is
    still the model of the AL merit along the step.  ``use_gzz`` (full DDP): the rows' curvature
    ``lam_n . g_zz`` (``gzz`` (N, ng, nz, nz)) enters ``Q`` with the least-squares multiplier of the knot,
    ``lam_n = lhe_n - (g_u g_u^T)^-1 g_u Q_u`` (``lhe`` the estimate inside ``Lz``; ``Q_u`` with the
    value gradient of the next knot): the multiplier that makes ``Q_u`` orthogonal to the rows, as if the
    equality were substituted into the cost (``Lzz`` must then not contain the rows' curvature).

    Gaps (multiple shooting, ``has_gap``): ``gap`` (N, nx) holds the defects ``f(x_n, u_n) - x_{n+1}``;
    the Q function at knot ``n`` then sees the value of knot ``n+1`` at the state the dynamics reach,
    ``V_y + V_yy [gap_n; 0]`` (FDDP), while the adjoint ``p`` stays that of the multiple-shooting
    Lagrangian (no gap term: its multipliers of the defects).  ``W`` (N+1, nx, ny) receives the rows
    ``V_yy[:nx, :]`` of every knot ``1..N`` (for the expected improvement of the line search), and
    ``sg = sum (V_x + V_xx gap).gap``, ``sq = sum gap.V_xx gap`` over the knots ``1..N`` are returned.
    """
    N = fz.shape[0]
    nx, nu = len(tx), len(tu)  # compile-time constants: the small loops are unrolled (see size_tag)
    ny = nx + 1
    Vy = Vy_in.copy()
    Vyy = Vyy_in.copy()
    p = p_in.copy()
    A = np.zeros((ny, ny))
    B = np.zeros((ny, nu))
    A[nx, nx] = 1.0
    VA = np.zeros((ny, ny))
    VB = np.zeros((ny, nu))
    Qy = np.zeros(ny)
    Qu = np.zeros(nu)
    Qyy = np.zeros((ny, ny))
    Quu = np.zeros((nu, nu))
    Quy = np.zeros((nu, ny))
    Lc = np.zeros((nu, nu))
    free = np.zeros(nu, dtype=np.bool_)
    idx = np.zeros(nu, dtype=np.int64)
    tmp = np.zeros(nu)
    dk = np.zeros(nu)
    kn = np.zeros(nu)
    pn = np.zeros(ny)
    Vc = np.zeros(ny)
    ng = len(tg)  # (gz.shape[1] if has_eq else 0)
    Xh = np.zeros((nu, ng))
    Ls = np.zeros((ng, ng))
    ye = np.zeros(ng)
    wv = np.zeros(nu)
    st = np.zeros(nu, dtype=np.int64)
    du = np.zeros(nu)
    gr = np.zeros(nu)
    ee = np.zeros(ng)
    dV1 = 0.0
    dV2 = 0.0
    gmax = 0.0
    sg = 0.0
    sq = 0.0
    for n in range(N - 1, -1, -1):
        for i in range(nx):
            for a in range(ny):
                A[i, a] = fz[n, i, a]
            for b in range(nu):
                B[i, b] = fz[n, i, ny + b]
        # value gradient at the state the dynamics reach (FDDP): V_y + V_yy [gap; 0]
        for a in range(ny):
            s = Vy[a]
            if has_gap:
                for j in range(nx):
                    s += Vyy[a, j] * gap[n, j]
            Vc[a] = s
        if has_gap:
            for i in range(nx):
                for a in range(ny):
                    W[n + 1, i, a] = Vyy[i, a]
                sg += Vc[i] * gap[n, i]
                t = 0.0
                for j in range(nx):
                    t += Vyy[i, j] * gap[n, j]
                sq += gap[n, i] * t
        # Q gradients and the exact adjoint gradient (first-order stationarity, independent of reg)
        for a in range(ny):
            s = Lz[n, a]
            t = Lz[n, a]
            for i in range(ny):
                s += A[i, a] * Vc[i]
                t += A[i, a] * p[i]
            Qy[a] = s
            pn[a] = t
        for b in range(nu):
            s = Lz[n, ny + b]
            t = Lz[n, ny + b]
            for i in range(ny):
                s += B[i, b] * Vc[i]
                t += B[i, b] * p[i]
            Qu[b] = s
            if has_box and ((hi[n, b] <= 1e-12 and t < 0.0) or (lo[n, b] >= -1e-12 and t > 0.0)):
                t = 0.0  # projected gradient: bound active
            if abs(t) > gmax:
                gmax = abs(t)
        for a in range(ny):
            p[a] = pn[a]
        # Hessians
        for i in range(ny):
            for a in range(ny):
                s = 0.0
                for j in range(ny):
                    s += Vyy[i, j] * A[j, a]
                VA[i, a] = s
            for b in range(nu):
                s = 0.0
                for j in range(ny):
                    s += Vyy[i, j] * B[j, b]
                VB[i, b] = s
        for a in range(ny):
            for c in range(ny):
                s = Lzz[n, a, c]
                for i in range(ny):
                    s += A[i, a] * VA[i, c]
                Qyy[a, c] = s
        for b in range(nu):
            for c in range(nu):
                s = Lzz[n, ny + b, ny + c]
                for i in range(ny):
                    s += B[i, b] * VB[i, c]
                Quu[b, c] = s
            for c in range(ny):
                s = Lzz[n, ny + b, c]
                for i in range(ny):
                    s += B[i, b] * VA[i, c]
                Quy[b, c] = s
        if exact:
            for i in range(nx):
                w = Vc[i]
                if w != 0.0:
                    for a in range(ny):
                        for c in range(ny):
                            Qyy[a, c] += w * fzz[n, i, a, c]
                    for b in range(nu):
                        for c in range(nu):
                            Quu[b, c] += w * fzz[n, i, ny + b, ny + c]
                        for c in range(ny):
                            Quy[b, c] += w * fzz[n, i, ny + b, c]
        if use_gzz and has_eq and ng <= nu:
            _eq_curvature(Qu, Qyy, Quu, Quy, gz[n], gzz[n], lhe[n], Ls, ye, nu, ny, ng)
        # Eq. (14-15) for the controls: box-constrained QP in k (projected Newton), gains on the free set
        if nu == 1:  # scalar fast path (same result as _box_qp)
            q = Quu[0, 0] + reg
            if not (q > 1e-14):
                return n, Vy, Vyy, p, dV1, dV2, gmax, sg, sq
            kk = -Qu[0] / q
            clamped = False
            if has_box:
                if kk <= lo[n, 0]:
                    kk, clamped = lo[n, 0], True
                elif kk >= hi[n, 0]:
                    kk, clamped = hi[n, 0], True
            k[n, 0] = kk
            for c in range(ny):
                K[n, 0, c] = 0.0 if clamped else -Quy[0, c] / q
        elif has_eq and not has_box and ng <= nu:  # equality rows exact in the QP (range space)
            G, gvn = gz[n], gv[n]
            if _eq_qp(Quu, Qu, Quy, reg, G, gvn, k[n], K[n], Y[n], Lc, tmp, Xh, Ls, ye, wv, nu, ny, ng) != 0:
                return n, Vy, Vyy, p, dV1, dV2, gmax, sg, sq
        elif has_eq and ng <= nu:  # equality rows exact in the QP, controls in their box (active set)
            code = _eq_box_qp(
                Quu,
                Qu,
                Quy,
                reg,
                gz[n],
                gv[n],
                lo[n],
                hi[n],
                k[n],
                K[n],
                Y[n],
                st,
                idx,
                Lc,
                Ls,
                Xh,
                du,
                gr,
                kn,
                wv,
                ee,
                ye,
            )
            if code == 1:
                return n, Vy, Vyy, p, dV1, dV2, gmax, sg, sq
            if code == 2:  # no exact solution at this knot: the rows stay AL terms only here
                for r in range(ng):
                    Y[n, r] = 0.0
                if not _box_qp(
                    Quu, Qu, Quy, reg, lo[n], hi[n], has_box, k[n], K[n], Lc, free, idx, tmp, dk, kn
                ):
                    return n, Vy, Vyy, p, dV1, dV2, gmax, sg, sq
        elif not has_box:  # unconstrained controls: Cholesky of Quu + reg I, solves inline
            for b in range(nu):
                for c in range(b + 1):
                    s = Quu[b, c] + (reg if b == c else 0.0)
                    for m in range(c):
                        s -= Lc[b, m] * Lc[c, m]
                    if b == c:
                        if not (s > 1e-14):
                            return n, Vy, Vyy, p, dV1, dV2, gmax, sg, sq
                        Lc[b, b] = np.sqrt(s)
                    else:
                        Lc[b, c] = s / Lc[c, c]
            for col in range(ny + 1):
                for b in range(nu):
                    s = -(Qu[b] if col == ny else Quy[b, col])
                    for m in range(b):
                        s -= Lc[b, m] * tmp[m]
                    tmp[b] = s / Lc[b, b]
                for b in range(nu - 1, -1, -1):
                    s = tmp[b]
                    for m in range(b + 1, nu):
                        s -= Lc[m, b] * tmp[m]
                    tmp[b] = s / Lc[b, b]
                for b in range(nu):
                    if col == ny:
                        k[n, b] = tmp[b]
                    else:
                        K[n, b, col] = tmp[b]
        elif not _box_qp(Quu, Qu, Quy, reg, lo[n], hi[n], has_box, k[n], K[n], Lc, free, idx, tmp, dk, kn):
            return n, Vy, Vyy, p, dV1, dV2, gmax, sg, sq
        # value update (uses the unregularised Quu)
        for a in range(ny):
            s = Qy[a]
            for b in range(nu):
                qk = 0.0
                for c in range(nu):
                    qk += Quu[b, c] * k[n, c]
                s += K[n, b, a] * (qk + Qu[b]) + Quy[b, a] * k[n, b]
            Vy[a] = s
        for a in range(ny):
            for c in range(a, ny):
                s = Qyy[a, c]
                for b in range(nu):
                    qK = 0.0
                    for d in range(nu):
                        qK += Quu[b, d] * K[n, d, c]
                    s += K[n, b, a] * (qK + Quy[b, c]) + Quy[b, a] * K[n, b, c]
                Vyy[a, c] = s
                Vyy[c, a] = s
        for b in range(nu):
            qk = 0.0
            for c in range(nu):
                qk += Quu[b, c] * k[n, c]
            dV1 += k[n, b] * Qu[b]
            dV2 += 0.5 * k[n, b] * qk
    return -1, Vy, Vyy, p, dV1, dV2, gmax, sg, sq


@nb.njit(cache=True, error_model="numpy", fastmath=_FM, inline="always")
def _eq_curvature(Qu, Qyy, Quu, Quy, G, Gzz, lhe, Ls, ye, nu, ny, ng):
    """Add ``lam . g_zz`` to the Q Hessians with the least-squares multiplier
    ``lam = lhe - (G_u G_u^T)^-1 G_u Q_u`` (``lhe`` if ``G_u G_u^T`` is numerically singular)."""
    # (nu, ny, ng: the sizes of Quu, Qyy and the rows of G, passed as the caller's compile-time constants)
    dmax = 0.0
    for a in range(ng):
        t = 0.0
        for b in range(nu):
            t += G[a, ny + b] * G[a, ny + b]
        dmax = max(dmax, t)
    ok = dmax > 1e-300
    for a in range(ng):
        if not ok:
            break
        for c in range(a + 1):
            s = 0.0
            for b in range(nu):
                s += G[a, ny + b] * G[c, ny + b]
            for m in range(c):
                s -= Ls[a, m] * Ls[c, m]
            if a == c:
                if not (s > 1e-10 * dmax):
                    ok = False
                    break
                Ls[a, a] = np.sqrt(s)
            else:
                Ls[a, c] = s / Ls[c, c]
    for a in range(ng):
        s = 0.0
        if ok:
            for b in range(nu):
                s += G[a, ny + b] * Qu[b]
        ye[a] = s
    if ok:
        for a in range(ng):
            s = ye[a]
            for m in range(a):
                s -= Ls[a, m] * ye[m]
            ye[a] = s / Ls[a, a]
        for a in range(ng - 1, -1, -1):
            s = ye[a]
            for m in range(a + 1, ng):
                s -= Ls[m, a] * ye[m]
            ye[a] = s / Ls[a, a]
    for a in range(ng):
        w = lhe[a] - ye[a]
        if w == 0.0:
            continue
        for i in range(ny):
            for j in range(ny):
                Qyy[i, j] += w * Gzz[a, i, j]
        for b in range(nu):
            for c in range(nu):
                Quu[b, c] += w * Gzz[a, ny + b, ny + c]
            for j in range(ny):
                Quy[b, j] += w * Gzz[a, ny + b, j]


@nb.njit(cache=True, error_model="numpy", fastmath=_FM, inline="always")
def _eq_qp(Quu, Qu, Quy, reg, G, gval, k, K, y, L, tmp, Xh, Ls, ye, wv, nu, ny, ng):
    """min 1/2 du^T (Quu + reg I) du + (Qu + Quy dy)^T du  s.t.  g + G_y dy + G_u du = 0 (range space).

    ``G`` (ng, ny + nu) rows ``[G_y, G_u]``.  Fills ``k``, ``K`` and the multiplier ``y`` of the
    feedforward; returns 1 if ``Quu + reg I`` is not positive definite.  If ``G_u G_u^T`` is numerically
    singular (rank-deficient ``g_u``) the unconstrained step is taken and ``y = 0``."""
    # (nu, ny, ng: the sizes of Quu, Quy's columns and the rows of G, the caller's compile-time constants)
    # rank test on G_u G_u^T (Cholesky with a relative pivot threshold)
    hard = ng > 0
    dmax = 0.0
    for a in range(ng):
        t = 0.0
        for b in range(nu):
            t += G[a, ny + b] * G[a, ny + b]
        dmax = max(dmax, t)
    for a in range(ng):
        for c in range(a + 1):
            s = 0.0
            for b in range(nu):
                s += G[a, ny + b] * G[c, ny + b]
            for m in range(c):
                s -= Ls[a, m] * Ls[c, m]
            if a == c:
                if not (s > 1e-10 * dmax) or not (dmax > 1e-300):
                    hard = False
                    break
                Ls[a, a] = np.sqrt(s)
            else:
                Ls[a, c] = s / Ls[c, c]
        if not hard:
            break
    # H = Quu + reg I (+ rho G_u^T G_u): on the linearised constraint rho changes nothing but the
    # multiplier (y = y_rho - rho e), so only the reduced Hessian has to be positive definite
    qmax = 0.0
    for b in range(nu):
        qmax = max(qmax, abs(Quu[b, b]))
    rho = 0.0
    for attempt in range(2):
        ok = True
        for b in range(nu):
            for c in range(b + 1):
                s = Quu[b, c] + (reg if b == c else 0.0)
                if rho > 0.0:
                    for a in range(ng):
                        s += rho * G[a, ny + b] * G[a, ny + c]
                for m in range(c):
                    s -= L[b, m] * L[c, m]
                if b == c:
                    if not (s > 1e-14):
                        ok = False
                        break
                    L[b, b] = np.sqrt(s)
                else:
                    L[b, c] = s / L[c, c]
            if not ok:
                break
        if ok:
            break
        if not hard or attempt == 1:
            return 1
        rho = 1e3 * (1.0 + qmax + reg) / dmax
    if hard:
        # Xh = H^-1 G_u^T, S = G_u H^-1 G_u^T (PD), its Cholesky in Ls
        for a in range(ng):
            for b in range(nu):
                tmp[b] = G[a, ny + b]
            _chol_solve(L, nu, tmp, wv)
            for b in range(nu):
                Xh[b, a] = wv[b]
        for a in range(ng):
            for c in range(a + 1):
                s = 0.0
                for b in range(nu):
                    s += G[a, ny + b] * Xh[b, c]
                for m in range(c):
                    s -= Ls[a, m] * Ls[c, m]
                if a == c:
                    if not (s > 0.0):
                        hard = False
                        break
                    Ls[a, a] = np.sqrt(s)
                else:
                    Ls[a, c] = s / Ls[c, c]
            if not hard:
                break
    for col in range(ny + 1):
        for b in range(nu):
            tmp[b] = Qu[b] if col == ny else Quy[b, col]
        _chol_solve(L, nu, tmp, wv)  # w = H^-1 r
        if hard:
            # y = S^-1 (e - G_u w),  du = -(w + Xh y)
            for a in range(ng):
                s = gval[a] if col == ny else G[a, col]
                for b in range(nu):
                    s -= G[a, ny + b] * wv[b]
                ye[a] = s
            _chol_solve(Ls, ng, ye, ye)  # in place: each entry is read before it is written
            for b in range(nu):
                s = wv[b]
                for a in range(ng):
                    s += Xh[b, a] * ye[a]
                wv[b] = s
        for b in range(nu):
            if col == ny:
                k[b] = -wv[b]
            else:
                K[b, col] = -wv[b]
        if col == ny:
            for a in range(ng):
                y[a] = ye[a] - rho * gval[a] if hard else 0.0
    return 0


@nb.njit(cache=True, error_model="numpy")
def _eq_box_qp(Quu, Qu, Quy, reg, G, gval, lo, hi, k, K, y, st, idx, L, Ls, Xh, du, gr, qf, wv, ee, ye):
    """min 1/2 du^T (Quu + reg I) du + Qu^T du  s.t.  g + G_u du = 0,  lo <= du <= hi.

    Primal-dual active set on the bounds (Hintermueller-Ito-Kunisch): a clamped control sits at its bound,
    the equality is solved exactly on the free ones (range space, as :func:`_eq_qp`), a clamped control is
    released when its bound multiplier has the wrong sign, a free one is clamped when it leaves its box;
    repeated until the set is unchanged.  Feedback gains on the final free set (zero rows on clamped
    controls, whose step stays at the bound to first order).  ``G`` (ng, ny + nu) rows ``[G_y, G_u]``.
    Fills ``k``, ``K`` and the multiplier ``y`` of the feedforward.  Returns 0 on success, 1 if the reduced
    Hessian is not positive definite (raise the regularisation), 2 if the equality cannot be solved exactly
    (``G_u`` rank deficient on the free controls, or the active set did not settle): the caller then
    treats the rows as AL terms only at this knot."""
    nu = Quu.shape[0]
    ny = Quy.shape[1]
    ng = G.shape[0]
    qmax = 0.0
    for b in range(nu):
        qmax = max(qmax, abs(Quu[b, b]))
        st[b] = 0
    settled = False
    nf = nu
    rho = 0.0
    for _it in range(30):
        nf = 0
        for b in range(nu):
            if st[b] == 0:
                idx[nf] = b
                nf += 1
            du[b] = lo[b] if st[b] < 0 else (hi[b] if st[b] > 0 else 0.0)
        if nf < ng:
            return 2
        f = _eq_free_factor(Quu, reg, G, ny, nf, idx, L, Ls, Xh, qmax, qf, wv)
        if f[0] != 0:
            return f[0]
        rho = f[1]
        # reduced data with the clamped controls at their bounds: qf = Qu_F + H_FC du_C, e = g + G_C du_C
        for a in range(nf):
            b = idx[a]
            s = Qu[b]
            for c in range(nu):
                if st[c] != 0:
                    s += Quu[b, c] * du[c]
            qf[a] = s
        for r in range(ng):
            s = gval[r]
            for c in range(nu):
                if st[c] != 0:
                    s += G[r, ny + c] * du[c]
            ee[r] = s
        _eq_free_solve(L, Ls, Xh, G, ny, nf, ng, idx, qf, ee, wv, ye)
        for a in range(nf):
            du[idx[a]] = wv[a]
        for r in range(ng):
            y[r] = ye[r] - rho * ee[r]
        # gradient of the Lagrangian (bounds excluded): the bound multipliers of the clamped controls
        for b in range(nu):
            s = Qu[b] + reg * du[b]
            for c in range(nu):
                s += Quu[b, c] * du[c]
            for r in range(ng):
                s += G[r, ny + b] * y[r]
            gr[b] = s
        changed = False
        for b in range(nu):
            if st[b] == 0:
                if du[b] < lo[b]:
                    st[b] = -1
                    changed = True
                elif du[b] > hi[b]:
                    st[b] = 1
                    changed = True
            elif st[b] < 0 and gr[b] < 0.0:
                st[b] = 0
                changed = True
            elif st[b] > 0 and gr[b] > 0.0:
                st[b] = 0
                changed = True
        if not changed:
            settled = True
            break
    if not settled:
        return 2
    for b in range(nu):
        k[b] = du[b]
        for c in range(ny):
            K[b, c] = 0.0
    for col in range(ny):
        for a in range(nf):
            qf[a] = Quy[idx[a], col]
        for r in range(ng):
            ee[r] = G[r, col]
        _eq_free_solve(L, Ls, Xh, G, ny, nf, ng, idx, qf, ee, wv, ye)
        for a in range(nf):
            K[idx[a], col] = wv[a]
    return 0


@nb.njit(cache=True, error_model="numpy")
def _eq_free_factor(Quu, reg, G, ny, nf, idx, L, Ls, Xh, qmax, tmp, out):
    """Factor the equality QP on the free controls ``idx[:nf]``: ``L`` Cholesky of ``H_FF = Quu_FF + reg I
    (+ rho G_F^T G_F`` if needed, the reduced Hessian being what must be positive definite), ``Xh = H_FF^-1
    G_F^T`` and ``Ls`` Cholesky of ``G_F Xh``.  Returns ``(status, rho)``: 0, 1 (not PD), 2 (``G_F`` rank
    deficient)."""
    ng = G.shape[0]
    dmax = 0.0
    for r in range(ng):
        t = 0.0
        for a in range(nf):
            t += G[r, ny + idx[a]] ** 2
        dmax = max(dmax, t)
    if not (dmax > 1e-300):
        return 2, 0.0
    for r in range(ng):  # rank test on G_F G_F^T
        for c in range(r + 1):
            s = 0.0
            for a in range(nf):
                s += G[r, ny + idx[a]] * G[c, ny + idx[a]]
            for m in range(c):
                s -= Ls[r, m] * Ls[c, m]
            if r == c:
                if not (s > 1e-10 * dmax):
                    return 2, 0.0
                Ls[r, r] = np.sqrt(s)
            else:
                Ls[r, c] = s / Ls[c, c]
    rho = 0.0
    for attempt in range(2):
        ok = True
        for a in range(nf):
            for c in range(a + 1):
                s = Quu[idx[a], idx[c]] + (reg if a == c else 0.0)
                if rho > 0.0:
                    for r in range(ng):
                        s += rho * G[r, ny + idx[a]] * G[r, ny + idx[c]]
                for m in range(c):
                    s -= L[a, m] * L[c, m]
                if a == c:
                    if not (s > 1e-14):
                        ok = False
                        break
                    L[a, a] = np.sqrt(s)
                else:
                    L[a, c] = s / L[c, c]
            if not ok:
                break
        if ok:
            break
        if attempt == 1:
            return 1, rho
        rho = 1e3 * (1.0 + qmax + reg) / dmax
    for r in range(ng):
        for a in range(nf):
            tmp[a] = G[r, ny + idx[a]]
        _chol_solve(L, nf, tmp, out)
        for a in range(nf):
            Xh[a, r] = out[a]
    for r in range(ng):
        for c in range(r + 1):
            s = 0.0
            for a in range(nf):
                s += G[r, ny + idx[a]] * Xh[a, c]
            for m in range(c):
                s -= Ls[r, m] * Ls[c, m]
            if r == c:
                if not (s > 0.0):
                    return 2, rho
                Ls[r, r] = np.sqrt(s)
            else:
                Ls[r, c] = s / Ls[c, c]
    return 0, rho


@nb.njit(cache=True, error_model="numpy")
def _eq_free_solve(L, Ls, Xh, G, ny, nf, ng, idx, qf, e, out, ye):
    """With the factors of :func:`_eq_free_factor`: ``du_F = -(w + Xh y)``, ``y = S^-1 (e - G_F w)``,
    ``w = H_FF^-1 qf``; ``out[:nf] = du_F`` and ``ye`` = the multiplier (of the regularised system)."""
    _chol_solve(L, nf, qf, out)
    for r in range(ng):
        s = e[r]
        for a in range(nf):
            s -= G[r, ny + idx[a]] * out[a]
        ye[r] = s
    _chol_solve(Ls, ng, ye, ye)  # in place: each entry is read before it is written
    for a in range(nf):
        s = out[a]
        for r in range(ng):
            s += Xh[a, r] * ye[r]
        out[a] = -s


@nb.njit(cache=True, error_model="numpy")
def _chol_free(H, reg, free, idx, L):
    """Cholesky of ``H[free, free] + reg I`` into ``L`` (compact indices ``idx``); -1 if not PD."""
    nu = H.shape[0]
    nf = 0
    for b in range(nu):
        if free[b]:
            idx[nf] = b
            nf += 1
    for a in range(nf):
        for c in range(a + 1):
            s = H[idx[a], idx[c]] + (reg if a == c else 0.0)
            for m in range(c):
                s -= L[a, m] * L[c, m]
            if a == c:
                if not (s > 1e-14):
                    return -1
                L[a, a] = np.sqrt(s)
            else:
                L[a, c] = s / L[c, c]
    return nf


@nb.njit(cache=True, error_model="numpy")
def _chol_solve(L, nf, rhs, out):
    """``out = (L L^T)^-1 rhs`` on the first ``nf`` (compact) entries."""
    for a in range(nf):
        s = rhs[a]
        for m in range(a):
            s -= L[a, m] * out[m]
        out[a] = s / L[a, a]
    for a in range(nf - 1, -1, -1):
        s = out[a]
        for m in range(a + 1, nf):
            s -= L[m, a] * out[m]
        out[a] = s / L[a, a]


@nb.njit(cache=True, error_model="numpy")
def _qp_val(H, g, reg, k):
    nu = k.shape[0]
    v = 0.0
    for b in range(nu):
        hk = reg * k[b]
        for c in range(nu):
            hk += H[b, c] * k[c]
        v += k[b] * (g[b] + 0.5 * hk)
    return v


@nb.njit(cache=True, error_model="numpy")
def _box_qp(H, g, Quy, reg, lo, hi, has_box, k, K, L, free, idx, tmp, dk, kn):
    """min 1/2 k^T (H + reg I) k + g^T k  s.t. lo <= k <= hi (projected Newton, as in BoxDDP);
    ``K = -H_ff^-1 Quy_f`` on the free set, zero rows on clamped controls.  False if not PD."""
    nu = H.shape[0]
    ny = Quy.shape[1]
    for b in range(nu):
        k[b] = 0.0
        free[b] = True
    if has_box:
        for b in range(nu):
            k[b] = min(max(0.0, lo[b]), hi[b])
        for _it in range(50):
            # free set from the projected gradient
            for b in range(nu):
                gr = g[b] + reg * k[b]
                for c in range(nu):
                    gr += H[b, c] * k[c]
                tmp[b] = gr
                free[b] = not ((k[b] <= lo[b] and gr > 0.0) or (k[b] >= hi[b] and gr < 0.0))
            nf = _chol_free(H, reg, free, idx, L)
            if nf < 0:
                return False
            if nf == 0:
                break
            gn = 0.0
            for a in range(nf):
                kn[a] = -tmp[idx[a]]
                gn = max(gn, abs(tmp[idx[a]]))
            if gn < 1e-13:
                break
            _chol_solve(L, nf, kn, dk)
            f0 = _qp_val(H, g, reg, k)
            step = 1.0
            for _ls in range(30):
                for b in range(nu):
                    kn[b] = k[b]
                for a in range(nf):
                    b = idx[a]
                    kn[b] = min(max(k[b] + step * dk[a], lo[b]), hi[b])
                if _qp_val(H, g, reg, kn) <= f0 + 1e-12 * (1.0 + abs(f0)):
                    break
                step *= 0.5
            change = 0.0
            for b in range(nu):
                change = max(change, abs(kn[b] - k[b]))
                k[b] = kn[b]
            if change < 1e-14:
                break
        # final free set for the gains
        for b in range(nu):
            gr = g[b] + reg * k[b]
            for c in range(nu):
                gr += H[b, c] * k[c]
            free[b] = not ((k[b] <= lo[b] + 1e-14 and gr >= 0.0) or (k[b] >= hi[b] - 1e-14 and gr <= 0.0))
    nf = _chol_free(H, reg, free, idx, L)
    if nf < 0:
        return False
    if not has_box:
        for a in range(nf):
            tmp[a] = -g[idx[a]]
        _chol_solve(L, nf, tmp, dk)
        for a in range(nf):
            k[idx[a]] = dk[a]
    for col in range(ny):
        for b in range(nu):
            K[b, col] = 0.0
        for a in range(nf):
            tmp[a] = -Quy[idx[a], col]
        _chol_solve(L, nf, tmp, dk)
        for a in range(nf):
            K[idx[a], col] = dk[a]
    return True


@nb.njit(cache=True, error_model="numpy")
def eliminate_duration(
    Vy: np.ndarray, Vyy: np.ndarray, T: float, t_min: float, t_max: float, free: bool, reg: float
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Eq. (17) at the first knot of a phase: ``dT = -V_tt^-1 (V_t + V_tx dx)``, clamped to the bounds.

    Returns ``(kT, KTx, Vx, Vxx, dV1, dV2)``: the duration law ``dT = alpha kT + KTx dx`` and the value of
    the phase start as a function of ``x`` alone.  If the clamped step hits a bound the law is constant
    (``KTx = 0``), as in a box-QP active set; a non-positive ``V_tt`` is regularised by ``reg``.
    """
    nx = Vy.shape[0] - 1
    Vx, Vt = Vy[:nx], Vy[nx]
    Vxx, Vtx, Vtt = Vyy[:nx, :nx], Vyy[nx, :nx], Vyy[nx, nx]
    if not free:
        return 0.0, np.zeros(nx), Vx.copy(), np.ascontiguousarray(Vxx), 0.0, 0.0
    Vtt_r = Vtt + reg * max(1.0, abs(Vtt))
    if Vtt_r <= 1e-12 * (1.0 + abs(Vt)):
        # no curvature: gradient step limited to a tenth of the admissible interval
        kT = -np.sign(Vt) * 0.1 * (t_max - t_min)
        KTx = np.zeros(nx)
    else:
        kT = -Vt / Vtt_r
        KTx = -Vtx / Vtt_r
    if T + kT >= t_max:
        kT, KTx = t_max - T, np.zeros(nx)
    elif T + kT <= t_min:
        kT, KTx = t_min - T, np.zeros(nx)
    Vx0 = Vx + Vtx * kT + KTx * (Vt + Vtt * kT)
    Vxx0 = Vxx + np.outer(Vtx, KTx) + np.outer(KTx, Vtx) + Vtt * np.outer(KTx, KTx)
    return kT, KTx, Vx0, 0.5 * (Vxx0 + Vxx0.T), Vt * kT, 0.5 * Vtt * kT * kT


def al_stage_terms(
    lz: np.ndarray,
    lzz: np.ndarray,
    g: np.ndarray,
    gz: np.ndarray,
    h: np.ndarray,
    hz: np.ndarray,
    lam_eq: np.ndarray,
    lam_in: np.ndarray,
    mu_eq,
    mu_in,
    margin: float = 0.0,
    wts: tuple[np.ndarray, np.ndarray] | None = None,
):
    """Gradient and Hessian of the stage merit of Eq. (11-13) with the dual variables eliminated.

    ``l + mu/2 ||lam' + g/mu||^2 + mu/2 ||[lam' + h/mu]_+||^2``: gradient ``l_z + g_z^T lam_hat_E +
    h_z^T lam_hat_I`` and generalised Hessian ``l_zz + g_z^T g_z / mu + [h_z]_A^T [h_z]_A / mu`` (the
    constraint curvature weighted by ``lam_hat`` is already inside ``lzz`` when full DDP is used).
    ``wts = (gw, hw)`` (per inequality row, optional): the model of the penalty is ``h_z^T gw`` and
    ``h_z^T diag(hw) h_z`` instead (``inner_model="active_set"``: one quadratic piece, ``gw = act v``,
    ``hw = act / mu``; ``"smooth"``: the derivatives of the smoothed penalty).
    Returns ``(Lz, Lzz, lam_hat_eq, lam_hat_in)``.
    """
    Lz = lz.copy()
    Lzz = lzz.copy()
    mu_g = np.broadcast_to(np.asarray(mu_eq, dtype=float), g.shape)
    mu_h = np.broadcast_to(np.asarray(mu_in, dtype=float), h.shape)
    lh_eq = lam_eq + g / mu_g
    if g.shape[1]:
        Lz += np.einsum("nc,ncz->nz", lh_eq, gz)
        Lzz += np.einsum("ncz,ncw->nzw", gz / mu_g[:, :, None], gz)
    v = lam_in + h / mu_h
    act = v > 0.0
    lh_in = np.where(act, v, 0.0)
    if h.shape[1] and wts is not None:
        Lz += np.einsum("nc,ncz->nz", wts[0], hz)
        Lzz += np.einsum("ncz,ncw->nzw", hz * wts[1][:, :, None], hz)
    elif h.shape[1]:
        Lz += np.einsum("nc,ncz->nz", lh_in, hz)
        hza = hz * ((v > -margin) / mu_h)[:, :, None]
        Lzz += np.einsum("ncz,ncw->nzw", hza, hz)
    return Lz, Lzz, lh_eq, lh_in


@nb.njit(cache=True, error_model="numpy", fastmath=_FM)
def assemble_stage(
    raw,
    o_fz,
    o_lz,
    o_lzz,
    o_gz,
    o_hz,
    o_fzz,
    tx,
    tu,
    ng,
    nh,
    g,
    h,
    hz_extra,
    lam_eq,
    lam_in,
    mu_eq,
    mu_in,
    s,
    with_fzz,
    margin,
    o_gzz,
    gw,
    hw,
    use_w,
):
    """Compiled :func:`al_stage_terms` + the ``dt -> T`` change of variables, read straight from the packed
    per-knot casadi output ``raw`` (N, total) of column-major blocks at the given offsets.

    Rows ``nh..`` of ``h`` (AL control bounds) use the constant Jacobian ``hz_extra``.  Returns ``fz``,
    ``Lz``, ``Lzz``, ``fzz`` (w.r.t. ``z = (x, T, u)``), the multiplier estimates ``lam_hat``, the equality
    Jacobian ``g_z`` and, if ``o_gzz >= 0``, the equality Hessians ``g_zz`` (w.r.t. ``z``, for the rows solved
    exactly in the QP), and the inequality Jacobian ``h_z`` (w.r.t. ``z``; only if ``use_w``, else a
    dummy).  ``use_w``: the penalty model is ``h_z^T gw``, ``h_z^T diag(hw) h_z`` (:func:`al_stage_terms`).
    ``tx``, ``tu``: :func:`size_tag` of ``nx`` and ``nu``.
    """
    N = raw.shape[0]
    nx, nu = len(tx), len(tu)  # compile-time constants (:func:`size_tag`)
    nz = nx + 1 + nu
    nh_all = h.shape[1]
    fz = np.empty((N, nx, nz))
    Lz = np.empty((N, nz))
    Lzz = np.empty((N, nz, nz))
    fzz = np.empty((N, nx, nz, nz)) if with_fzz else np.zeros((1, nx, nz, nz))  # (every entry written)
    lh_eq = np.empty((N, ng))
    lh_in = np.empty((N, nh_all))
    gzo = np.empty((N, ng, nz))
    gzz = np.zeros((N if o_gzz >= 0 else 1, ng, nz, nz))
    hzo = np.zeros((N if use_w else 1, nh_all, nz))
    sc = np.ones(nz)
    sc[nx] = s
    row = np.empty(nz)
    for n in range(N):
        for i in range(nx):
            for j in range(nz):
                fz[n, i, j] = raw[n, o_fz + i + nx * j] * sc[j]
        for a in range(nz):
            Lz[n, a] = raw[n, o_lz + a]
            for b in range(nz):
                Lzz[n, a, b] = raw[n, o_lzz + a + nz * b]
        for c in range(ng):
            mu = mu_eq[n, c]
            lh = lam_eq[n, c] + g[n, c] / mu
            lh_eq[n, c] = lh
            for j in range(nz):
                row[j] = raw[n, o_gz + c + ng * j]
                Lz[n, j] += lh * row[j]
                gzo[n, c, j] = row[j] * sc[j]
            for a in range(nz):
                ra = row[a] / mu
                for b in range(nz):
                    Lzz[n, a, b] += ra * row[b]
        for c in range(nh_all):
            mu = mu_in[n, c]
            v = lam_in[n, c] + h[n, c] / mu
            lh_in[n, c] = v if v > 0.0 else 0.0
            if use_w:  # the given model of the penalty: h_z^T gw and h_z^T hw h_z
                for j in range(nz):
                    row[j] = raw[n, o_hz + c + nh * j] if c < nh else hz_extra[c - nh, j]
                    hzo[n, c, j] = row[j] * sc[j]
                    Lz[n, j] += gw[n, c] * row[j]
                if hw[n, c] != 0.0:
                    for a in range(nz):
                        ra = row[a] * hw[n, c]
                        for b in range(nz):
                            Lzz[n, a, b] += ra * row[b]
            elif v > -margin:  # active (v > 0), or near-active: curvature of the penalty in the model
                for j in range(nz):
                    row[j] = raw[n, o_hz + c + nh * j] if c < nh else hz_extra[c - nh, j]
                    if v > 0.0:
                        Lz[n, j] += v * row[j]
                for a in range(nz):
                    ra = row[a] / mu
                    for b in range(nz):
                        Lzz[n, a, b] += ra * row[b]
        for a in range(nz):
            Lz[n, a] *= sc[a]
            for b in range(nz):
                Lzz[n, a, b] *= sc[a] * sc[b]
        if with_fzz:
            for i in range(nx):
                for j in range(nz):
                    for m in range(nz):
                        fzz[n, i, j, m] = raw[n, o_fzz + i + nx * j + nx * nz * m] * sc[j] * sc[m]
        if o_gzz >= 0:
            for c in range(ng):
                for j in range(nz):
                    for m in range(nz):
                        gzz[n, c, j, m] = raw[n, o_gzz + c + ng * j + ng * nz * m] * sc[j] * sc[m]
    return fz, Lz, Lzz, fzz, lh_eq, lh_in, gzo, gzz, hzo


@nb.njit(cache=True, error_model="numpy")
def phase_end_value(lfy, lfyy, te, tey, lam_te, mu_te, s, has_next, J, H, use_H, Vx0, Vxx0, px0):
    """Value and adjoint at the terminal knot of a phase, on ``y = (x, T)``: terminal cost, the
    terminal-equality AL term, and the next phase's start value pulled back through the reset map
    (``J``, ``H`` its Jacobian / Hessian; identity map when ``J`` is the identity)."""
    ny = lfy.shape[0]
    nx = ny - 1
    nte = te.shape[0]
    lh = np.empty(nte)
    Vy = lfy.copy()
    Vyy = lfyy.copy()
    for c in range(nte):
        lh[c] = lam_te[c] + te[c] / mu_te[c]
        for a in range(ny):
            Vy[a] += tey[c, a] * lh[c]
            for b in range(ny):
                Vyy[a, b] += tey[c, a] * tey[c, b] / mu_te[c]
    Vy[nx] *= s
    for a in range(ny):
        Vyy[nx, a] *= s
    for a in range(ny):
        Vyy[a, nx] *= s
    p = Vy.copy()
    if has_next:
        m = J.shape[0]
        for a in range(nx):
            acc = 0.0
            accp = 0.0
            for j in range(m):
                acc += J[j, a] * Vx0[j]
                accp += J[j, a] * px0[j]
            Vy[a] += acc
            p[a] += accp
        for a in range(nx):
            for b in range(nx):
                acc = 0.0
                for j in range(m):
                    t = 0.0
                    for q in range(m):
                        t += Vxx0[j, q] * J[q, b]
                    acc += J[j, a] * t
                if use_H:
                    for j in range(m):
                        acc += Vx0[j] * H[j, a, b]
                Vyy[a, b] += acc
    return Vy, Vyy, p, lh


@nb.njit(cache=True, error_model="numpy")
def phase_sweep(
    raw,
    off,
    tx,
    tu,
    tg,
    ng,
    nh,
    g,
    h,
    hz_extra,
    lam_eq,
    lam_in,
    mu_eq,
    mu_in,
    s,
    margin,
    eq_h,
    gw,
    hw,
    use_w,
    lfy,
    lfyy,
    te,
    tey,
    lam_te,
    mu_te,
    has_next,
    J,
    H,
    use_H,
    Vx0,
    Vxx0,
    px0,
    exact,
    reg,
    k,
    K,
    lo,
    hi,
    has_box,
    gap,
    has_gap,
    W,
    hard,
    Y,
    T,
    t_min,
    t_max,
    free,
):
    """One phase of the backward pass in one compiled call: :func:`assemble_stage` on the packed casadi
    output ``raw`` (column offsets ``off``: fz, lz, lzz, gz, hz, fzz or -1, gzz or -1), the phase-end value
    :func:`phase_end_value`, the sweep :func:`backward_phase` and :func:`eliminate_duration`, with the
    same arguments as those (``exact``: full DDP, used where the dynamics tensor is given).  Returns
    ``(fail, fz, Lz, lam_hat_eq, lam_hat_in, h_z, lam_hat_te, p0, dV1, dV2, grad_u_max, sg, sq, kT, KTx,
    Vx0, Vxx0, dV1_T, dV2_T)``; after a failure (``fail >= 0``) the duration terms are zeros."""
    with_fzz = off[5] >= 0
    fz, Lz, Lzz, fzz, lh_eq, lh_in, gz, gzz, hz = assemble_stage(
        raw,
        off[0],
        off[1],
        off[2],
        off[3],
        off[4],
        max(off[5], 0),
        tx,
        tu,
        ng,
        nh,
        g,
        h,
        hz_extra,
        lam_eq,
        lam_in,
        mu_eq,
        mu_in,
        s,
        with_fzz,
        margin,
        off[6] if eq_h else -1,
        gw,
        hw,
        use_w,
    )
    Vy, Vyy, p, lh_te = phase_end_value(
        lfy, lfyy, te, tey, lam_te, mu_te, s, has_next, J, H, use_H, Vx0, Vxx0, px0
    )
    fail, Vy0, Vyy0, p0, d1, d2, gm, sg, sq = backward_phase(
        fz,
        Lz,
        Lzz,
        fzz,
        exact and with_fzz,
        Vy,
        Vyy,
        p,
        reg,
        tx,
        tu,
        tg,
        k,
        K,
        lo,
        hi,
        has_box,
        gap,
        has_gap,
        W,
        gz,
        g,
        hard,
        Y,
        gzz,
        eq_h,
        lh_eq,
    )
    nx = len(tx)
    kT, KTx, Vxn, Vxxn, d1T, d2T = 0.0, np.zeros(nx), np.zeros(nx), np.zeros((nx, nx)), 0.0, 0.0
    if fail < 0:
        kT, KTx, Vxn, Vxxn, d1T, d2T = eliminate_duration(Vy0, Vyy0, T, t_min, t_max, free, reg)
    return fail, fz, Lz, lh_eq, lh_in, hz, lh_te, p0, d1, d2, gm, sg, sq, kT, KTx, Vxn, Vxxn, d1T, d2T
