"""A primal-dual iterate of the multiple-shooting transcription of Eq. (9) and its values.

Primal: per phase the states ``X`` (N+1, nx), controls ``U`` (N, nu), the duration ``T`` and the slacks
``s`` (N, nI) of the inequality rows (``h + s = 0``, ``s >= 0``; the model's ``h`` first, then the
finite upper and lower control bounds ``u - u_ub``, ``u_lb - u``).  Dual: the costates ``pi`` (N+1, nx)
-- ``pi[0]`` the multiplier of the phase's start (``x_0 = x0`` or the reset map), ``pi[k+1]`` of the
dynamics ``x_{k+1} = f(x_k, u_k, T/N)`` -- the equality multipliers ``lam`` (N, ng), the inequality ones
``z`` (N, nI) and the terminal ones ``lam_te`` (nte,).  A free duration has two more inequality rows,
``T - t_max`` and ``t_min - T``, with slacks ``sT`` and multipliers ``zT``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import lq
from .problem import Phase, Problem


@dataclass
class PhaseValues:
    """Values of one phase at an iterate (owned copies)."""

    f: np.ndarray  # (N, nx) dynamics f(x_k, u_k)
    l: np.ndarray  # noqa: E741  (N,) running costs
    c: np.ndarray  # (N, ng + nh) model rows [g; h]
    cI: np.ndarray  # (N, nI) inequality rows: h, then the bound rows
    lf: float
    te: np.ndarray  # (nte,)
    start: np.ndarray  # (nx,) what the phase must start from: x0, or the reset map of the previous end
    cT: np.ndarray  # duration bound rows [T - t_max, t_min - T] of a free phase, (0,) of a fixed one


@dataclass
class Iterate:
    X: list[np.ndarray]
    U: list[np.ndarray]
    T: np.ndarray
    s: list[np.ndarray]
    pi: list[np.ndarray]
    lam: list[np.ndarray]
    z: list[np.ndarray]
    lam_te: list[np.ndarray]
    sT: list[np.ndarray]  # slacks of the duration bound rows (2,) or (0,)
    zT: list[np.ndarray]  # their multipliers
    values: list[PhaseValues] = field(default_factory=list)
    cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    """What is computed from this iterate more than once (its cost, residuals, the factorisation's
    inputs); not carried over by ``dataclasses.replace``."""

    @property
    def cost(self) -> float:
        if "cost" not in self.cache:
            self.cache["cost"] = float(sum(float(np.sum(v.l)) + v.lf for v in self.values))
        return self.cache["cost"]

    def log_slacks(self) -> float:
        """``sum log s`` over every slack (path rows and duration rows; computed with :func:`violations`)."""
        if "log_slacks" not in self.cache:
            self.cache["log_slacks"] = float(
                sum(np.log(s).sum() for s in self.s) + sum(np.log(s).sum() for s in self.sT)
            )
        return self.cache["log_slacks"]


def bound_rows(ph: Phase) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the finite upper and lower control bounds (the bound rows)."""
    return ph.ub_idx.astype(np.int64), ph.lb_idx.astype(np.int64)


def n_ineq(ph: Phase) -> int:
    return ph.model.nh + ph.nb


def ineq_rows(ph: Phase, c: np.ndarray, U: np.ndarray) -> np.ndarray:
    """The inequality rows ``[h, u - u_ub, u_lb - u]`` (<= 0) at the running knots."""
    ub, lb = bound_rows(ph)
    return np.concatenate([c[:, ph.model.ng :], U[:, ub] - ph.u_ub[ub], ph.u_lb[lb] - U[:, lb]], axis=1)


def duration_rows(ph: Phase, T: float) -> np.ndarray:
    return np.array([T - ph.t_max, ph.t_min - T]) if ph.free else np.zeros(0)


def evaluate(problem: Problem, X, U, T) -> list[PhaseValues] | None:
    """Values of every phase at ``(X, U, T)``; ``None`` if any is not finite."""
    out = []
    start = problem.x0
    for i, ph in enumerate(problem.phases):
        m = ph.model
        dt = float(T[i]) / ph.n_knots
        f, lc, c = m.evaluate_rows(X[i], U[i], dt)
        lf, te = m.terminal_value(X[i][-1], dt)
        f, c = np.array(f), np.array(c)
        lc = np.array(lc, dtype=float).reshape(-1)
        if not (np.isfinite(f).all() and np.isfinite(lc).all() and np.isfinite(c).all()):
            return None
        if not (np.isfinite(lf) and np.isfinite(te).all()):
            return None
        out.append(
            PhaseValues(
                f, lc, c, ineq_rows(ph, c, U[i]), float(lf), te, start, duration_rows(ph, float(T[i]))
            )
        )
        if i + 1 < problem.n_phases:
            r = problem.resets[i]
            start = X[i][-1].copy() if r is None else r(X[i][-1])
            if not np.isfinite(start).all():
                return None
    return out


@dataclass
class Violations:
    """Constraint residuals at an iterate: the infinity norms and the 1-norm ``theta`` of every equality
    (defects, starts, ``g``, ``te``, ``h + s``)."""

    defect: float
    eq: float
    ineq: float  # max [h]_+ and bound violation (the true inequality violation, slacks aside)
    slack: float  # max |h + s|
    theta: float

    @property
    def feasibility(self) -> float:
        return max(self.defect, self.eq, self.ineq)


def violations(problem: Problem, it: Iterate) -> Violations:
    """The iterate's residuals (computed once per iterate, with its ``sum log s``)."""
    if "violations" in it.cache:
        return it.cache["violations"]
    theta = vd = veq = vin = vsl = logs = 0.0
    for i in range(problem.n_phases):
        v = it.values[i]
        th, d, e, h, r, lg = lq.phase_measures(
            v.f, it.X[i], v.start, v.c, problem.phases[i].model.ng, v.cI, it.s[i], v.te, v.cT, it.sT[i]
        )
        theta += th
        logs += lg
        vd, veq, vin, vsl = max(vd, d), max(veq, e), max(vin, h), max(vsl, r)
    it.cache["log_slacks"] = logs
    it.cache["violations"] = out = Violations(vd, veq, max(vin, 0.0), vsl, theta)
    return out


def barrier_cost(it: Iterate, mu: float) -> float:
    """``phi_mu = J - mu sum log s`` (the barrier objective of the progress test)."""
    return it.cost - mu * it.log_slacks()


def rollout(problem: Problem, U: list[np.ndarray], T: np.ndarray) -> list[np.ndarray]:
    """States of the open-loop rollout of ``U`` from ``x0`` through the resets (single shooting)."""
    Xs = []
    x = problem.x0.copy()
    for i, ph in enumerate(problem.phases):
        dt = float(T[i]) / ph.n_knots
        X = np.empty((ph.n_knots + 1, ph.nx))
        X[0] = x
        for k in range(ph.n_knots):
            X[k + 1] = ph.model.step(X[k], U[i][k], dt)
        Xs.append(X)
        if i + 1 < problem.n_phases:
            r = problem.resets[i]
            x = X[-1].copy() if r is None else r(X[-1])
    return Xs
