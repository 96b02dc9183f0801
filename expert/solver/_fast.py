"""Zero-copy casadi evaluation through ``Function.buffer()``."""

from __future__ import annotations

import casadi as ca
import numpy as np


class Fast:
    """Zero-copy evaluation of a casadi Function through its buffer API (no DM conversions).

    Arguments are written column-major into preallocated buffers; a per-knot (N, m) C-ordered numpy
    array is exactly the column-major (m, N) casadi matrix.  Arguments smaller than the buffer are
    broadcast over knots (scalars, per-phase vectors).  Returns views of the output buffers.

    ``memo=True``: a call whose arguments equal those of the previous call returns the previous outputs
    without evaluating (casadi functions are pure; the outputs must then not be modified by the caller).
    The solver re-evaluates its derivatives at an unchanged iterate after a rejected line search or an
    outer AL update; this makes those calls free.
    """

    def __init__(self, fun: ca.Function, memo: bool = False) -> None:
        self.fun = fun
        self.memo = memo
        self._valid = False  # the output buffers hold the function's value at the input buffers
        self.evaluations = 0  # calls that evaluated the function (memo hits do not count)
        self._buf, self._eval = fun.buffer()
        self._ins = [np.zeros(fun.nnz_in(i)) for i in range(fun.n_in())]
        self._outs = [np.zeros(fun.nnz_out(i)) for i in range(fun.n_out())]
        self._scalar: list[float | None] = [None] * fun.n_in()  # the Python scalar an input was filled with
        for i, a in enumerate(self._ins):
            if fun.nnz_in(i) != fun.numel_in(i):
                raise ValueError(f"casadi function {fun.name()}: input {i} must be dense")
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._outs):
            self._buf.set_res(i, memoryview(a))

    def holds(self, *args) -> bool:
        """Whether the output buffers hold the function's value at exactly these arguments."""
        if not self._valid:
            return False
        for i, (a, v) in enumerate(zip(self._ins, args, strict=True)):
            if a.size and not self._equal(i, a, v):
                return False
        return True

    def _equal(self, i: int, a: np.ndarray, v) -> bool:
        """Whether input buffer ``a`` (number ``i``) holds the argument ``v`` (broadcast as in a call)."""
        if isinstance(v, (float, int)):
            s = self._scalar[i]
            return s is not None and s == v  # (the buffer was last filled with the scalar s)
        v = np.asarray(v, dtype=float).reshape(-1)
        dst = a if v.size == a.size else a.reshape(-1, v.size)
        return bool((dst == v).all())

    def __call__(self, *args) -> list[np.ndarray]:
        same = self.memo and self._valid
        scalar = self._scalar
        for i, (a, v) in enumerate(zip(self._ins, args, strict=True)):
            if a.size == 0:
                continue
            if same and not self._equal(i, a, v):  # (NaN never compares equal: evaluated again)
                same = False
            if same:
                continue
            if isinstance(v, (float, int)):  # a scalar (np.float64 too): fill (broadcast over knots)
                a.fill(v)
                scalar[i] = v
                continue
            v = np.asarray(v, dtype=float).reshape(-1)
            if v.size == a.size:
                a[:] = v
            else:
                a.reshape(-1, v.size)[:] = v
            scalar[i] = None
        if not same:
            self._valid = False  # (if the evaluation raises, the buffers are not trusted again)
            self._eval()
            self.evaluations += 1
            self._valid = True
        return self._outs
