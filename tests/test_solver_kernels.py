"""The Riccati step (factorisation + right-hand-side solve across phases, resets and a free duration) equals
the solution of the same KKT system assembled densely and solved by LAPACK: an independent reference; and
the compiled sweeps over all phases (``SolverOptions.compiled``) give the iterates of the phase-by-phase
reference path."""

import numpy as np
import pytest

from expert.solver import FTCDDP, SolverOptions
from expert.solver.examples import double_integrator_free_time, impact_problem, pendulum_problem
from expert.solver.iterate import bound_rows
from expert.solver.newton import Factorization, Residuals, local_models


def _dense_step(problem, it, models, mu, delta, rho, res):
    """Primal step and dynamics multipliers of the condensed KKT system, assembled variable by variable."""
    phases = problem.phases
    idx, n = [], 0  # per phase: (x slices, u slices, T index)
    for ph in phases:
        xs = [slice(n + k * ph.nx, n + (k + 1) * ph.nx) for k in range(ph.n_knots + 1)]
        n += (ph.n_knots + 1) * ph.nx
        us = [slice(n + k * ph.nu, n + (k + 1) * ph.nu) for k in range(ph.n_knots)]
        n += ph.n_knots * ph.nu
        idx.append((xs, us, n))
        n += 1
    H, g = np.zeros((n, n)), np.zeros(n)
    rows, rhs = [], []
    for i, (ph, pm) in enumerate(zip(phases, models, strict=True)):
        xs, us, ti = idx[i]
        N, nx, ng = ph.n_knots, ph.nx, ph.model.ng
        s = 1.0 / N
        c, cz = pm.d.rows()
        ub, lb = bound_rows(ph)
        for k in range(N):
            z_idx = np.r_[np.arange(xs[k].start, xs[k].stop), ti, np.arange(us[k].start, us[k].stop)]
            sc = np.ones(z_idx.size)
            sc[nx] = s
            Hk = pm.d.lzz[k] * np.outer(sc, sc)
            gk = pm.d.lz[k] * sc
            C = cz[k] * sc
            W = np.r_[np.full(ng, 1 / delta), (it.z[i][k] / it.s[i][k])[: ph.model.nh]]
            G = np.r_[
                it.lam[i][k] + res.g[i][k] / delta,
                (it.z[i][k] / it.s[i][k] * res.r[i][k] + mu / it.s[i][k])[: ph.model.nh],
            ]
            Hk += C.T @ (W[:, None] * C)
            gk += C.T @ G
            for j, col in enumerate(np.r_[ub, lb]):  # bound rows
                r = ph.model.nh + j
                w = it.z[i][k, r] / it.s[i][k, r]
                gr = w * res.r[i][k, r] + mu / it.s[i][k, r]
                sign = 1.0 if j < ub.size else -1.0
                Hk[nx + 1 + col, nx + 1 + col] += w
                gk[nx + 1 + col] += sign * gr
            Hk[np.arange(nx), np.arange(nx)] += rho
            Hk[nx + 1 + np.arange(ph.nu), nx + 1 + np.arange(ph.nu)] += rho
            H[np.ix_(z_idx, z_idx)] += Hk
            g[z_idx] += gk
            # dynamics: dx_{k+1} - A dx_k - a dT - B du_k = d_k
            F = pm.d.fz[k] * sc
            A = np.zeros((nx, n))
            A[:, xs[k + 1]] = np.eye(nx)
            A[:, z_idx] -= F
            rows.append(A)
            rhs.append(res.d[i][k])
        y_idx = np.r_[np.arange(xs[N].start, xs[N].stop), ti]
        sc = np.ones(nx + 1)
        sc[nx] = s
        tey = pm.td.tey * sc
        H[np.ix_(y_idx, y_idx)] += pm.td.lfyy * np.outer(sc, sc) + tey.T @ tey / delta
        g[y_idx] += pm.td.lfy * sc + tey.T @ (it.lam_te[i] + res.te[i] / delta)
        if ph.free:
            sig = it.zT[i] / it.sT[i]
            GT = sig * res.rT[i] + mu / it.sT[i]
            H[ti, ti] += sig.sum() + rho
            g[ti] += GT[0] - GT[1]
        if pm.Hr is not None:
            H[xs[N], xs[N]] += pm.Hr
        # the phase start: x0 = x0_problem + gap (phase 0), or the reset map of the previous end
        A = np.zeros((nx, n))
        A[:, xs[0]] = np.eye(nx)
        if i:
            A[:, idx[i - 1][0][-1]] -= models[i - 1].J
        rows.append(A)
        rhs.append(res.gap[i])
    for i, ph in enumerate(phases):
        if not ph.free:  # a fixed duration: dT = 0
            A = np.zeros((1, n))
            A[0, idx[i][2]] = 1.0
            rows.append(A)
            rhs.append(np.zeros(1))
    D, d = np.vstack(rows), np.concatenate(rhs)
    m = D.shape[0]
    K = np.block([[H, D.T], [D, np.zeros((m, m))]])
    sol = np.linalg.solve(K, np.r_[-g, d])
    w = sol[:n]
    out = []
    for i in range(len(phases)):
        xs, us, ti = idx[i]
        out.append((np.array([w[sl] for sl in xs]), np.array([w[sl] for sl in us]), w[ti]))
    return out


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("three", [False, True])
def test_riccati_step_equals_dense_kkt_solve(three, compiled):
    problem = impact_problem((12, 10, 8) if three else (12, 10), three_phases=three)
    it = FTCDDP().initial_iterate(problem, None)
    rng = np.random.default_rng(0)
    for i in range(len(problem.phases)):  # a generic point: perturbed states (defects), random duals
        it.X[i] = it.X[i] + 0.05 * rng.normal(size=it.X[i].shape)
        it.lam[i] = rng.normal(size=it.lam[i].shape)
        it.z[i] = rng.uniform(0.1, 2.0, size=it.z[i].shape)
        it.s[i] = rng.uniform(0.05, 1.0, size=it.s[i].shape)
        it.lam_te[i] = rng.normal(size=it.lam_te[i].shape)
        it.pi[i] = rng.normal(size=it.pi[i].shape)
    from expert.solver.iterate import evaluate

    it.values = evaluate(problem, it.X, it.U, it.T)
    models = local_models(problem, it, exact=True)
    mu, delta, rho = 0.05, 1e-3, 1e-2
    fact = Factorization(problem, it, models, mu, delta, rho, compiled)
    assert fact.ok
    res = Residuals.of(problem, it)
    st = fact.step(res)
    ref = _dense_step(problem, it, models, mu, delta, rho, res)
    for i in range(problem.n_phases):
        dX, dU, dT = ref[i]
        np.testing.assert_allclose(st.dX[i], dX, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(st.dU[i], dU, rtol=1e-8, atol=1e-10)
        assert st.dT[i] == pytest.approx(dT, rel=1e-8, abs=1e-12)
    assert any(abs(t) > 1e-6 for t in st.dT)  # the free durations really moved


def test_compiled_sweeps_give_the_reference_paths_iterates():
    """One phase: the same arithmetic in the same order, bit for bit. A reset and free durations (the coupling
    the compiled sweep computes in its own loops, the reference with numpy): the same iterations and the same
    solution to 1e-10 (the three-phase impact problem's agree to 3e-10: round-off through ``1/delta``)."""
    one_phase = (pendulum_problem(tau_max=2.0, omega_max=6.0, power_eq=True), double_integrator_free_time())
    for problem in one_phase:
        ref = FTCDDP(SolverOptions(compiled=False)).solve(problem)
        fast = FTCDDP(SolverOptions(compiled=True)).solve(problem)
        assert ref.converged and fast.iterations == ref.iterations
        assert [h.cost for h in fast.history] == [h.cost for h in ref.history]
        for a, b in zip(fast.xs + fast.us, ref.xs + ref.us, strict=True):
            np.testing.assert_array_equal(a, b)
    problem = impact_problem((12, 10))
    ref = FTCDDP(SolverOptions(compiled=False)).solve(problem)
    fast = FTCDDP(SolverOptions(compiled=True)).solve(problem)
    assert ref.converged and fast.converged and fast.iterations == ref.iterations
    for a, b in zip(fast.xs + fast.us, ref.xs + ref.us, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.durations, ref.durations, rtol=0, atol=1e-10)
