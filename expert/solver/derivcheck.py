"""Finite-difference checker for any :class:`ActionModel` and :class:`ResetMap` (central differences).

Checks the first derivatives of dynamics, cost, constraints and terminal terms, the cost/constraint
Hessian (with random multiplier weights) and the dynamics tensor against differences of the model's
own values / first derivatives.  Returns the largest relative error per quantity.
"""

from __future__ import annotations

import numpy as np

from .problem import ActionModel, ResetMap


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / (1.0 + np.max(np.abs(b)))) if a.size else 0.0


def check_action_model(
    model: ActionModel, x: np.ndarray, u: np.ndarray, dt: float, eps: float = 1e-6, seed: int = 0
) -> dict[str, float]:
    """Largest relative error of every derivative at ``(x, u, dt)``; ``z = (x, dt, u)`` ordering."""
    rng = np.random.default_rng(seed)
    nx, _nu = model.nx, model.nu
    wg, wh, wte = rng.normal(size=(1, model.ng)), rng.normal(size=(1, model.nh)), rng.normal(size=model.nte)
    wf = rng.normal(size=(1, nx))  # dynamics-row multipliers of lagrangian_diff
    z0 = np.concatenate([x, [dt], u])

    def split(z):
        return z[:nx][None], z[nx + 1 :][None], float(z[nx])

    def values(z):
        X, U, d = split(z)
        f, lc, g, h = model.evaluate(X, U, d)
        return f[0], np.atleast_1d(lc)[0], g[0], h[0]

    def derivs(z, second=True):
        X, U, d = split(z)
        return model.calc_diff(X, U, d, wg, wh, second)

    D = derivs(z0)
    nz = z0.size
    num = {
        "fz": np.zeros((nx, nz)),
        "lz": np.zeros(nz),
        "gz": np.zeros((model.ng, nz)),
        "hz": np.zeros((model.nh, nz)),
        "lzz": np.zeros((nz, nz)),
        "fzz": np.zeros((nx, nz, nz)),
        "lzz_lagrangian": np.zeros((nz, nz)),
    }
    for j in range(nz):
        e = np.zeros(nz)
        e[j] = eps
        fp, lp, gp, hp = values(z0 + e)
        fm, lm, gm, hm = values(z0 - e)
        num["fz"][:, j] = (fp - fm) / (2 * eps)
        num["lz"][j] = (lp - lm) / (2 * eps)
        num["gz"][:, j] = (gp - gm) / (2 * eps)
        num["hz"][:, j] = (hp - hm) / (2 * eps)
        Dp, Dm = derivs(z0 + e), derivs(z0 - e)
        lag_p = Dp.lz[0] + wg[0] @ Dp.gz[0] + wh[0] @ Dp.hz[0]
        lag_m = Dm.lz[0] + wg[0] @ Dm.gz[0] + wh[0] @ Dm.hz[0]
        num["lzz"][:, j] = (lag_p - lag_m) / (2 * eps)
        num["fzz"][:, :, j] = (Dp.fz[0] - Dm.fz[0]) / (2 * eps)
        num["lzz_lagrangian"][:, j] = (lag_p + wf[0] @ Dp.fz[0] - lag_m - wf[0] @ Dm.fz[0]) / (2 * eps)
    f, lc, g, h = values(z0)
    out = {
        "f": _rel(D.f[0], f),
        "l": _rel(np.atleast_1d(D.l[0]), np.atleast_1d(lc)),
        "g": _rel(D.g[0], g),
        "h": _rel(D.h[0], h),
    }
    for key in ("fz", "lz", "gz", "hz", "lzz"):
        out[key] = _rel(getattr(D, key)[0], num[key])
    # a model may return fzz=None for affine dynamics: then the numerical tensor must vanish
    out["fzz"] = _rel(np.zeros_like(num["fzz"]) if D.fzz is None else D.fzz[0], num["fzz"])
    # the Hessian of the whole stage Lagrangian (dynamics rows weighted by wf), and its first derivatives
    X0, U0, d0 = split(z0)
    L = model.lagrangian_diff(X0, U0, d0, wg, wh, wf)
    out["lzz_lagrangian"] = _rel(L.lzz[0], num["lzz_lagrangian"])
    out["lz_lagrangian"] = max(_rel(L.lz[0], num["lz"]), _rel(L.fz[0], num["fz"]))
    # terminal terms w.r.t. y = (x, dt)
    y0 = np.concatenate([x, [dt]])
    T0 = model.terminal_diff(x, dt, wte)
    ny = nx + 1
    n_lfy, n_tey, n_H = np.zeros(ny), np.zeros((model.nte, ny)), np.zeros((ny, ny))
    for j in range(ny):
        e = np.zeros(ny)
        e[j] = eps
        Tp = model.terminal_diff((y0 + e)[:nx], float((y0 + e)[nx]), wte)
        Tm = model.terminal_diff((y0 - e)[:nx], float((y0 - e)[nx]), wte)
        n_lfy[j] = (Tp.lf - Tm.lf) / (2 * eps)
        n_tey[:, j] = (Tp.te - Tm.te) / (2 * eps)
        n_H[:, j] = (Tp.lfy + Tp.tey.T @ wte - Tm.lfy - Tm.tey.T @ wte) / (2 * eps)
    out["lfy"] = _rel(T0.lfy, n_lfy)
    out["tey"] = _rel(T0.tey, n_tey)
    out["lfyy"] = _rel(T0.lfyy, n_H)
    return out


def check_reset_map(reset: ResetMap, x: np.ndarray, eps: float = 1e-6) -> dict[str, float]:
    """Largest relative error of the reset map's Jacobian and Hessian tensor at ``x``."""
    xp, J, H = reset.diff(x, second_order=reset.has_hessian)
    nJ = np.zeros_like(J)
    nH = np.zeros((reset.nx_out, reset.nx_in, reset.nx_in))
    for j in range(reset.nx_in):
        e = np.zeros(reset.nx_in)
        e[j] = eps
        nJ[:, j] = (reset(x + e) - reset(x - e)) / (2 * eps)
        if reset.has_hessian:
            nH[:, :, j] = (reset.diff(x + e, False)[1] - reset.diff(x - e, False)[1]) / (2 * eps)
    out = {"x_plus": _rel(xp, reset(x)), "jac": _rel(J, nJ)}
    if reset.has_hessian:
        out["hess"] = _rel(H, nH)
    return out
