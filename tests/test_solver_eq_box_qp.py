"""The knot QP of path_equality="qp" in a phase with box bounds (``SolverOptions(path_equality_box=True)``):
equality exact, controls in their box, KKT conditions of the convex QP to round-off."""

import numpy as np

from expert.solver.backward import _eq_box_qp


def _solve(H, q, Quy, G, g, lo, hi, reg=0.0):
    nu, ny, ng = H.shape[0], Quy.shape[1], G.shape[0]
    k, K, y = np.zeros(nu), np.zeros((nu, ny)), np.zeros(ng)
    ws = dict(
        st=np.zeros(nu, dtype=np.int64),
        idx=np.zeros(nu, dtype=np.int64),
        L=np.zeros((nu, nu)),
        Ls=np.zeros((ng, ng)),
        Xh=np.zeros((nu, ng)),
    )
    code = _eq_box_qp(
        H, q, Quy, reg, G, g, lo, hi, k, K, y, ws["st"], ws["idx"], ws["L"], ws["Ls"], ws["Xh"],
        np.zeros(nu), np.zeros(nu), np.zeros(nu), np.zeros(nu), np.zeros(ng), np.zeros(ng),
    )  # fmt: skip
    return code, k, K, y


def test_eq_box_qp_meets_the_kkt_conditions_with_bounds_active():
    rng = np.random.default_rng(0)
    n_active = 0
    for _ in range(200):
        nu, ng, ny = 6, 2, 3
        A = rng.normal(size=(nu, nu))
        H = A @ A.T + 0.1 * np.eye(nu)
        q = rng.normal(size=nu) * 3
        G = rng.normal(size=(ng, ny + nu))
        g = rng.normal(size=ng) * 0.3
        lo, hi = -rng.uniform(0.1, 1.0, nu), rng.uniform(0.1, 1.0, nu)
        code, k, K, y = _solve(H, q, rng.normal(size=(nu, ny)), G, g, lo, hi)
        if code != 0:
            continue
        Gu = G[:, ny:]
        assert np.all(k >= lo - 1e-12) and np.all(k <= hi + 1e-12)
        np.testing.assert_allclose(Gu @ k, -g, atol=1e-10)
        r = H @ k + q + Gu.T @ y  # = z_lo - z_hi: >= 0 at a lower bound, <= 0 at an upper one, 0 inside
        at_lo, at_hi = np.isclose(k, lo, atol=1e-12), np.isclose(k, hi, atol=1e-12)
        inside = ~(at_lo | at_hi)
        np.testing.assert_allclose(r[inside], 0.0, atol=1e-9)
        assert np.all(r[at_lo] >= -1e-9) and np.all(r[at_hi] <= 1e-9)
        assert np.all(K[~inside] == 0.0)  # clamped controls: no feedback
        n_active += int((~inside).sum() > 0)
    assert n_active > 50  # the test exercises the active set


def test_eq_box_qp_without_active_bounds_is_the_equality_qp():
    rng = np.random.default_rng(1)
    nu, ng, ny = 5, 2, 2
    A = rng.normal(size=(nu, nu))
    H = A @ A.T + np.eye(nu)
    q, G, g = rng.normal(size=nu) * 0.1, rng.normal(size=(ng, ny + nu)), rng.normal(size=ng) * 0.01
    Quy = rng.normal(size=(nu, ny))
    code, k, K, y = _solve(H, q, Quy, G, g, -np.full(nu, 1e3), np.full(nu, 1e3))
    assert code == 0
    Gu = G[:, ny:]
    M = np.block([[H, Gu.T], [Gu, np.zeros((ng, ng))]])
    sol = np.linalg.solve(M, np.concatenate([-q, -g]))
    np.testing.assert_allclose(k, sol[:nu], atol=1e-12)
    np.testing.assert_allclose(y, sol[nu:], atol=1e-10)
    for c in range(ny):
        s = np.linalg.solve(M, np.concatenate([-Quy[:, c], -G[:, c]]))
        np.testing.assert_allclose(K[:, c], s[:nu], atol=1e-12)
