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
