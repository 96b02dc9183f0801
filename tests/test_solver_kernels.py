"""Compiled helper kernels equal the numpy expressions they replace (NaN and inf included)."""

from __future__ import annotations

import numpy as np

from expert.solver.backward import size_tag
from expert.solver.forward import _absmax, _comp_max, _maxval


def _same(x: float, y: float) -> bool:
    return bool((np.isnan(x) and np.isnan(y)) or x == y)


def test_reductions_match_numpy():
    rng = np.random.default_rng(0)
    for _ in range(3000):
        n = int(rng.integers(1, 8))
        a, b = rng.normal(size=n), rng.normal(size=n)
        if rng.random() < 0.2:
            a[rng.integers(n)] = np.nan
        if rng.random() < 0.2:
            b[rng.integers(n)] = np.nan
        if rng.random() < 0.1:
            a[:] = 0.0
        if rng.random() < 0.1:
            a[rng.integers(n)] = rng.choice([-np.inf, np.inf])
        assert _same(_absmax(a), np.max(np.abs(a)))
        assert _same(_maxval(a), np.max(a))
        assert _same(_comp_max(a, b), np.max(np.abs(np.minimum(-a, b))))


def test_size_tag():
    assert size_tag(0) == () and size_tag(3) == (0, 0, 0)
    assert size_tag(2) is size_tag(2)


def _unfused(a: dict):
    """The separate calls :func:`phase_sweep` fuses, as the solver made them before."""
    from expert.solver.backward import assemble_stage, backward_phase, eliminate_duration, phase_end_value

    off = a["off"]
    fz, Lz, Lzz, fzz, lh_eq, lh_in, gz, gzz, hz = assemble_stage(
        a["raw"], *off[:5], max(off[5], 0), size_tag(a["nx"]), size_tag(a["nu"]), a["ng"], a["nh"],
        a["g"], a["h"], a["hz_extra"], a["lam_eq"], a["lam_in"], a["mu_eq"], a["mu_in"], a["s"],
        off[5] >= 0, a["margin"], off[6] if a["eq_h"] else -1, a["gw"], a["hw"], a["use_w"],
    )  # fmt: skip
    Vy, Vyy, p, lh_te = phase_end_value(
        a["lfy"], a["lfyy"], a["te"], a["tey"], a["lam_te"], a["mu_te"], a["s"], a["has_next"], a["J"],
        a["H"], a["use_H"], a["Vx0"], a["Vxx0"], a["px0"],
    )  # fmt: skip
    k, K = a["k"].copy(), a["K"].copy()
    Y = a["Y"].copy()
    W = a["W"].copy()
    hard = a["hard"]
    out = backward_phase(
        fz, Lz, Lzz, fzz, a["exact"] and off[5] >= 0, Vy, Vyy, p, a["reg"], size_tag(a["nx"]),
        size_tag(a["nu"]), size_tag(a["ng"] if hard else 0), k, K, a["lo"], a["hi"], a["has_box"], a["gap"],
        a["has_gap"], W, gz if hard else np.zeros((1, 0, 1)), a["g"] if hard else np.zeros((1, 0)), hard, Y,
        gzz if a["eq_h"] else np.zeros((1, 0, 1, 1)), a["eq_h"], lh_eq if hard else np.zeros((1, 0)),
    )  # fmt: skip
    fail, Vy0, Vyy0, p0, d1, d2, gm, sg, sq = out
    el = None
    if fail < 0:
        el = eliminate_duration(Vy0, Vyy0, a["T"], a["t_min"], a["t_max"], a["free"], a["reg"])
    return (fail, fz, Lz, lh_eq, lh_in, hz, lh_te, p0, d1, d2, gm, sg, sq, el, k, K, Y, W)


def _fused(a: dict):
    from expert.solver.backward import phase_sweep

    k, K, Y, W = a["k"].copy(), a["K"].copy(), a["Y"].copy(), a["W"].copy()
    r = phase_sweep(
        a["raw"], a["off"], size_tag(a["nx"]), size_tag(a["nu"]), size_tag(a["ng"] if a["hard"] else 0),
        a["ng"], a["nh"], a["g"], a["h"], a["hz_extra"], a["lam_eq"], a["lam_in"], a["mu_eq"], a["mu_in"],
        a["s"], a["margin"], a["eq_h"], a["gw"], a["hw"], a["use_w"], a["lfy"], a["lfyy"], a["te"], a["tey"],
        a["lam_te"], a["mu_te"], a["has_next"], a["J"], a["H"], a["use_H"], a["Vx0"], a["Vxx0"], a["px0"],
        a["exact"], a["reg"], k, K, a["lo"], a["hi"], a["has_box"], a["gap"], a["has_gap"], W, a["hard"], Y,
        a["T"], a["t_min"], a["t_max"], a["free"],
    )  # fmt: skip
    el = r[13:] if r[0] < 0 else None
    return (*r[:13], el, k, K, Y, W)


def _random_phase(model, rng, *, hard: bool, box: bool, gap: bool, exact: bool, has_next: bool) -> dict:
    N, nx, nu, ng, nh, nte = 12, model.nx, model.nu, model.ng, model.nh, model.nte
    ny, nz = nx + 1, nx + 1 + model.nu
    X, U, dt = rng.normal(size=(N + 1, nx)), 0.5 * rng.normal(size=(N, nu)), 0.02
    eq_h = hard and exact
    raw, off = model.calc_diff_raw(X, U, dt, rng.normal(size=(N, ng)), rng.random((N, nh)), exact, eq_h)
    td = model.terminal_diff(X[-1], dt, rng.normal(size=nte))
    M = rng.normal(size=(nx, nx))
    H = rng.normal(size=(nx, nx, nx))
    return dict(
        raw=raw.copy(), off=off if len(off) == 7 else (*off, -1), nx=nx, nu=nu, ng=ng, nh=nh,
        g=0.1 * rng.normal(size=(N, ng)), h=rng.normal(size=(N, nh)), hz_extra=np.zeros((0, nz)),
        lam_eq=rng.normal(size=(N, ng)), lam_in=rng.random((N, nh)), mu_eq=np.full((N, ng), 0.1),
        mu_in=np.full((N, nh), 0.1), s=1.0 / N, margin=0.0, eq_h=eq_h, gw=np.zeros((1, 1)),
        hw=np.zeros((1, 1)), use_w=False, lfy=td.lfy, lfyy=td.lfyy, te=td.te, tey=td.tey,
        lam_te=rng.normal(size=nte), mu_te=np.full(nte, 0.1), has_next=has_next,
        J=np.eye(nx) + 0.1 * M if has_next else np.zeros((0, 0)),
        H=H + H.transpose(0, 2, 1) if has_next else np.zeros((0, 0, 0)), use_H=has_next,
        Vx0=rng.normal(size=nx) if has_next else np.zeros(0),
        Vxx0=M @ M.T + np.eye(nx) if has_next else np.zeros((0, 0)),
        px0=rng.normal(size=nx) if has_next else np.zeros(0), exact=exact, reg=1e-3,
        k=np.zeros((N, nu)), K=np.zeros((N, nu, ny)),
        lo=-rng.uniform(0.05, 1.0, (N, nu)) if box else np.zeros((1, 1)),
        hi=rng.uniform(0.05, 1.0, (N, nu)) if box else np.zeros((1, 1)), has_box=box,
        gap=0.01 * rng.normal(size=(N, nx)) if gap else np.zeros((1, 1)), has_gap=gap,
        W=np.zeros((N + 1, nx, ny)) if gap else np.zeros((1, 1, 1)), hard=hard,
        Y=np.zeros((N, ng)) if hard else np.zeros((1, 0)), T=0.24, t_min=0.1, t_max=0.5, free=True,
    )  # fmt: skip


def test_fused_phase_sweep_equals_separate_kernels():
    """phase_sweep (one compiled call per phase) gives exactly the results of the four separate kernels."""
    import expert.solver.examples as ex

    rng = np.random.default_rng(3)
    cases = [
        (ex.pendulum_problem(N=12, power_eq=True).phases[0].model, dict(hard=True, box=False)),
        (ex.pendulum_problem(N=12, tau_max=4.0, omega_max=3.0).phases[0].model, dict(hard=False, box=True)),
        (ex.impact_problem((12, 12)).phases[0].model, dict(hard=False, box=False)),
    ]
    n = 0
    for model, kw in cases:
        for exact in (True, False):
            for gap in (False, True):
                for has_next in (False, True):
                    a = _random_phase(model, rng, exact=exact, gap=gap, has_next=has_next, **kw)
                    ref, got = _unfused(a), _fused(a)
                    assert ref[0] == got[0]
                    n += ref[0] < 0
                    for x, y in zip(ref[1:], got[1:], strict=True):
                        if x is None or y is None:
                            assert x is None and y is None
                            continue
                        for u, v in zip(x, y, strict=True) if isinstance(x, tuple) else [(x, y)]:
                            assert np.array_equal(np.asarray(u), np.asarray(v))
    assert n >= 12  # most random phases sweep to the start
