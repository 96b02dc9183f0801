"""Multi-phase optimal control problem of Section V (Eq. 9): phases, reset maps, action-model interface.

Conventions used throughout the solver
--------------------------------------
* A phase ``i`` has ``N_i`` running knots ``k = 0..N_i-1`` and a terminal knot ``N_i``; its time step is
  ``dt_i = T_i / N_i`` where ``T_i`` is the phase duration (fixed, or free in ``[t_min, t_max]``).
* Running cost ``l(x_k, u_k, dt)``, dynamics ``x_{k+1} = f(x_k, u_k, dt)``, equality ``g(x_k, u_k, dt) = 0``
  and inequality ``h(x_k, u_k, dt) <= 0`` path constraints and the control bounds ``u_lb <= u_k <= u_ub``
  are enforced at the running knots ``k = 0..N_i-1`` of every phase.  The terminal cost
  ``l_f(x_N, dt)`` and the optional terminal equality ``terminal_eq(x_N, dt) = 0`` act at knot ``N_i``.
* Between phase ``i`` and ``i+1`` an optional reset map ``x_0^{i+1} = Delta(x_N^i)`` (impact); without one
  the state is continuous and both phases must have the same ``nx``.
* Stage derivatives are taken w.r.t. ``z = (x, dt, u)`` (this order), see :class:`StageDerivatives`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from ._fast import Fast


@dataclass
class StageDerivatives:
    """Derivatives of one phase at all running knots, ``z = (x, dt, u)``, ``nz = nx + 1 + nu``.

    ``lzz`` is the Hessian of the cost, or of the stage Lagrangian ``l + w . [g; h] + w_dyn . f`` when
    multipliers are passed; ``c = [g; h]`` and ``cz`` stack the path rows (equalities first).
    ``fzz`` is the dynamics tensor ``d2 f_i / dz dz`` (``None`` unless requested, or affine dynamics).
    """

    f: np.ndarray  # (N, nx)
    fz: np.ndarray  # (N, nx, nz)
    l: np.ndarray  # noqa: E741  (N,) running cost
    lz: np.ndarray  # (N, nz)
    lzz: np.ndarray  # (N, nz, nz)
    g: np.ndarray  # (N, ng)
    gz: np.ndarray  # (N, ng, nz)
    h: np.ndarray  # (N, nh)
    hz: np.ndarray  # (N, nh, nz)
    c: np.ndarray | None = None  # (N, ng + nh)
    cz: np.ndarray | None = None  # (N, ng + nh, nz)
    fzz: np.ndarray | None = None  # (N, nx, nz, nz)

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """``(c, cz)``: the path rows ``[g; h]`` and their Jacobians."""
        if self.c is None:
            return np.concatenate([self.g, self.h], 1), np.concatenate([self.gz, self.hz], 1)
        return self.c, self.cz


@dataclass
class TerminalDerivatives:
    """Terminal cost / terminal equality derivatives w.r.t. ``y = (x, dt)``."""

    lf: float
    lfy: np.ndarray  # (ny,)
    lfyy: np.ndarray  # (ny, ny) Hessian of lf + w_te . te
    te: np.ndarray  # (nte,)
    tey: np.ndarray  # (nte, ny)


class ActionModel(ABC):
    """Interface the solver sees (Crocoddyl-like ``calc``/``calcDiff`` split, batched over knots).

    Implementations must return *exact* derivatives; :mod:`expert.solver.derivcheck` checks them.
    """

    name: str
    nx: int
    nu: int
    ng: int
    nh: int
    nte: int

    @abstractmethod
    def calc_diff(
        self,
        X: np.ndarray,
        U: np.ndarray,
        dt: float,
        w_eq: np.ndarray,
        w_ineq: np.ndarray,
        second_order: bool,
    ) -> StageDerivatives:
        """Derivatives at knots ``X[:N], U`` (``X`` may have ``N+1`` rows; the last is ignored); ``lzz``
        the Hessian of ``l + w_eq . g + w_ineq . h``, ``fzz`` the dynamics tensor if ``second_order``."""

    @abstractmethod
    def terminal_diff(self, xN: np.ndarray, dt: float, w_te: np.ndarray) -> TerminalDerivatives:
        """Terminal cost / equality derivatives at ``xN``."""

    @abstractmethod
    def evaluate(self, X: np.ndarray, U: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
        """``(f, l, g, h)`` at the running knots, and nothing else (no derivatives)."""

    def lagrangian_diff(
        self,
        X: np.ndarray,
        U: np.ndarray,
        dt: float,
        w_eq: np.ndarray,
        w_ineq: np.ndarray,
        w_dyn: np.ndarray,
    ) -> StageDerivatives:
        """First derivatives with ``lzz`` the Hessian of the whole stage Lagrangian ``l + w_eq . g +
        w_ineq . h + w_dyn . f`` (``w_dyn`` (N, nx), the multipliers of the dynamics rows) and no ``fzz``.
        Default: from the tensor of :meth:`calc_diff`; a model may compute it directly (cheaper)."""
        d = self.calc_diff(X, U, dt, w_eq, w_ineq, True)
        if d.fzz is None:
            return d
        return replace(d, lzz=d.lzz + np.einsum("ki,kiab->kab", np.asarray(w_dyn, float), d.fzz), fzz=None)

    def stage_derivatives(self, X, U, dt, w_rows=None, w_dyn=None) -> StageDerivatives:
        """What the solver asks for: ``lzz`` the Hessian of the cost (no weights: Gauss-Newton) or of the
        stage Lagrangian with ``w_rows`` (N, ng + nh) on ``[g; h]`` and ``w_dyn`` (N, nx) on ``f``."""
        n = U.shape[0]
        if w_rows is None and w_dyn is None:
            return self.calc_diff(X, U, dt, np.zeros((n, self.ng)), np.zeros((n, self.nh)), False)
        w_rows = np.zeros((n, self.ng + self.nh)) if w_rows is None else w_rows
        w_dyn = np.zeros((n, self.nx)) if w_dyn is None else w_dyn
        return self.lagrangian_diff(X, U, dt, w_rows[:, : self.ng], w_rows[:, self.ng :], w_dyn)

    def row_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        """Sparsity of the rows' Jacobian w.r.t. ``z = (x, dt, u)`` in CSR form ``(row_ptr, columns)``,
        columns ascending (default: dense)."""
        nr, nz = self.ng + self.nh, self.nx + 1 + self.nu
        return np.arange(nr + 1, dtype=np.int64) * nz, np.tile(np.arange(nz, dtype=np.int64), nr)

    def step(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """``f(x, u, dt)`` at one knot (an open-loop rollout)."""
        return np.array(self.evaluate(np.asarray(x, float)[None], np.asarray(u, float)[None], dt)[0])[0]

    def terminal_value(self, xN: np.ndarray, dt: float) -> tuple[float, np.ndarray]:
        """``(lf, te)`` at ``xN`` (default: from :meth:`terminal_diff`)."""
        d = self.terminal_diff(xN, dt, np.zeros(self.nte))
        return d.lf, d.te

    def evaluate_rows(self, X: np.ndarray, U: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
        """``(f, l, c)`` with the path rows ``c = [g; h]`` stacked."""
        f, lc, g, h = self.evaluate(X, U, dt)
        return f, lc, np.concatenate([g, h], 1)


class ResetMap:
    """Reset (impact) map ``x+ = Delta(x-)`` between two phases.

    Either casadi: ``ResetMap(x=SX.sym, x_plus=expr)`` (exact Jacobian and Hessian by AD), or plain
    callables: ``ResetMap(fn=f, jac=J, hess=H, nx_in=.., nx_out=..)`` where ``J(x)`` returns
    ``(nx_out, nx_in)`` and the optional ``H(x)`` returns ``(nx_out, nx_in, nx_in)``.  A callable map
    without ``hess`` may only be used with ``SolverOptions(hessian="gauss_newton")`` (checked at solve).
    """

    def __init__(
        self,
        x=None,
        x_plus=None,
        name: str = "reset",
        *,
        fn: Callable | None = None,
        jac: Callable | None = None,
        hess: Callable | None = None,
        nx_in: int | None = None,
        nx_out: int | None = None,
    ) -> None:
        self.name = name
        self.is_casadi = x is not None
        if self.is_casadi:
            if x_plus is None:
                raise ValueError(f"ResetMap '{name}': x_plus expression is required with x")
            x_plus = ca.vec(x_plus)
            self.nx_in, self.nx_out = int(x.numel()), int(x_plus.numel())
            J = ca.jacobian(x_plus, x)
            Hs = ca.jacobian(ca.vec(J), x)
            self._x_sym, self._x_plus = x, x_plus
            self.casadi_function = ca.Function(f"{name}_reset", [x], [x_plus])
            dense = ca.densify
            self._fast = Fast(ca.Function(f"{name}_reset_d", [x], [dense(x_plus), dense(J), dense(Hs)]))
            self._fast_val = Fast(ca.Function(f"{name}_reset_v", [x], [dense(x_plus)]))
            self.has_hessian = True
        else:
            if fn is None or jac is None or nx_in is None or nx_out is None:
                raise ValueError(
                    f"ResetMap '{name}': give either (x, x_plus) casadi or fn, jac, nx_in, nx_out"
                )
            self.nx_in, self.nx_out = int(nx_in), int(nx_out)
            self._fn, self._jac, self._hess = fn, jac, hess
            self.casadi_function = None
            self.has_hessian = hess is not None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.is_casadi:
            return self._fast_val(x)[0].copy()
        out = np.asarray(self._fn(x), dtype=float).reshape(-1)
        if out.shape != (self.nx_out,):
            raise ValueError(
                f"ResetMap '{self.name}': fn returned shape {out.shape}, expected ({self.nx_out},)"
            )
        return out

    def diff(self, x: np.ndarray, second_order: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(x_plus, J, H)`` with ``J`` of shape ``(nx_out, nx_in)`` and ``H`` ``(nx_out, nx_in, nx_in)``."""
        if self.is_casadi:
            xp, J, Hs = self._fast(x)
            no, ni = self.nx_out, self.nx_in
            H = Hs.reshape(ni, ni, no).transpose(2, 1, 0).copy() if second_order else None
            return xp.copy(), J.reshape(ni, no).T.copy(), H
        xp = self(x)
        J = np.asarray(self._jac(x), dtype=float)
        if J.shape != (self.nx_out, self.nx_in):
            raise ValueError(
                f"ResetMap '{self.name}': jac returned shape {J.shape}, "
                f"expected ({self.nx_out}, {self.nx_in})"
            )
        H = None
        if second_order:
            if self._hess is None:
                raise ValueError(
                    f"ResetMap '{self.name}': hess is required for second-order (exact) DDP; "
                    "pass hess= or use SolverOptions(hessian='gauss_newton')"
                )
            H = np.asarray(self._hess(x), dtype=float)
            if H.shape != (self.nx_out, self.nx_in, self.nx_in):
                raise ValueError(
                    f"ResetMap '{self.name}': hess returned shape {H.shape}, expected "
                    f"({self.nx_out}, {self.nx_in}, {self.nx_in})"
                )
        return xp, J, H


MIN_REMAINING = 1e-4
"""The least step (s) a shortened phase keeps per knot: a phase with less left is over."""


def _bound_vector(value, nu: int, default: float, field: str) -> np.ndarray:
    if value is None:
        return np.full(nu, default)
    arr = (
        np.broadcast_to(np.asarray(value, dtype=float), (nu,)).copy()
        if np.ndim(value) == 0
        else np.asarray(value, dtype=float).reshape(-1)
    )
    if arr.shape != (nu,):
        raise ValueError(f"Phase.{field}: expected shape ({nu},), got {np.shape(value)}")
    if np.any(np.isnan(arr)):
        raise ValueError(f"Phase.{field}: contains NaN")
    return arr


class Phase:
    """One phase: model, knot count, duration (free iff ``t_min < t_max``) and control bounds.

    ``duration`` is the initial guess when free.  ``t_min``/``t_max`` of ``None`` (or equal) means fixed.
    Control bounds act at running knots, as inequality rows with slacks and barrier multipliers.
    """

    def __init__(
        self,
        model: ActionModel,
        n_knots: int,
        duration: float,
        t_min: float | None = None,
        t_max: float | None = None,
        u_lb=None,
        u_ub=None,
        name: str | None = None,
    ) -> None:
        self.model = model
        self.name = name or getattr(model, "name", "phase")
        if int(n_knots) != n_knots or n_knots < 1:
            raise ValueError(f"Phase '{self.name}'.n_knots: must be a positive integer, got {n_knots}")
        self.n_knots = int(n_knots)
        if not np.isfinite(duration) or duration <= 0:
            raise ValueError(f"Phase '{self.name}'.duration: must be finite and > 0, got {duration}")
        self.duration = float(duration)
        if (t_min is None) != (t_max is None):
            raise ValueError(f"Phase '{self.name}'.t_min/t_max: give both or neither")
        if t_min is not None:
            if not (np.isfinite(t_min) and np.isfinite(t_max)):
                raise ValueError(f"Phase '{self.name}'.t_min/t_max: must be finite")
            if t_min > t_max:
                raise ValueError(f"Phase '{self.name}'.t_min: t_min={t_min} > t_max={t_max}")
            if t_min <= 0:
                raise ValueError(f"Phase '{self.name}'.t_min: must be > 0, got {t_min}")
            if not (t_min <= duration <= t_max):
                raise ValueError(
                    f"Phase '{self.name}'.duration: {duration} outside [t_min, t_max] = [{t_min}, {t_max}]"
                )
        self.t_min = float(t_min) if t_min is not None else self.duration
        self.t_max = float(t_max) if t_max is not None else self.duration
        self.free = self.t_min < self.t_max
        nu = model.nu
        self.u_lb = _bound_vector(u_lb, nu, -np.inf, "u_lb")
        self.u_ub = _bound_vector(u_ub, nu, np.inf, "u_ub")
        if np.any(self.u_lb > self.u_ub):
            raise ValueError(
                f"Phase '{self.name}'.u_lb: u_lb > u_ub at indices "
                f"{np.nonzero(self.u_lb > self.u_ub)[0].tolist()}"
            )
        self.lb_idx = np.nonzero(np.isfinite(self.u_lb))[0]
        self.ub_idx = np.nonzero(np.isfinite(self.u_ub))[0]
        self.nb = len(self.lb_idx) + len(self.ub_idx)

    @property
    def nx(self) -> int:
        return self.model.nx

    @property
    def nu(self) -> int:
        return self.model.nu

    def bound_residual(self, U: np.ndarray) -> np.ndarray:
        """Control bounds as inequalities ``[u - u_ub; u_lb - u] <= 0`` (finite entries only), (N, nb)."""
        return np.concatenate(
            [U[:, self.ub_idx] - self.u_ub[self.ub_idx], self.u_lb[self.lb_idx] - U[:, self.lb_idx]], axis=1
        )

    def bound_jacobian(self) -> np.ndarray:
        """Constant Jacobian of :meth:`bound_residual` w.r.t. ``z = (x, dt, u)``, shape (nb, nz)."""
        nx, nu = self.nx, self.nu
        Jb = np.zeros((self.nb, nx + 1 + nu))
        for r, j in enumerate(self.ub_idx):
            Jb[r, nx + 1 + j] = 1.0
        for r, j in enumerate(self.lb_idx):
            Jb[len(self.ub_idx) + r, nx + 1 + j] = -1.0
        return Jb


class Problem:
    """Multi-phase problem (Eq. 9): initial state, phases and the reset maps between them.

    ``resets[i]`` maps the end of phase ``i`` to the start of phase ``i+1`` (``nx_i -> nx_{i+1}``;
    ``None`` = continuous state), so it has ``len(phases) - 1`` entries; a list of ``len(phases)``
    entries whose last is ``None`` (nothing follows the last phase) is accepted too, e.g.
    ``resets=[None, impact, None]`` for three phases puts the impact between phases 2 and 3.
    """

    def __init__(self, x0, phases: Sequence[Phase], resets: Sequence[ResetMap | None] | None = None) -> None:
        phases = list(phases)
        if not phases:
            raise ValueError("Problem.phases: at least one phase is required")
        self.phases = phases
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.shape != (phases[0].nx,):
            raise ValueError(f"Problem.x0: expected shape ({phases[0].nx},), got {x0.shape}")
        if not np.all(np.isfinite(x0)):
            raise ValueError("Problem.x0: contains NaN or inf")
        self.x0 = x0
        n = len(phases)
        resets = [None] * (n - 1) if resets is None else list(resets)
        if len(resets) == n and resets[-1] is None:
            resets = resets[:-1]
        if len(resets) != n - 1:
            raise ValueError(
                f"Problem.resets: expected {n - 1} entries (one between each pair of phases), "
                f"got {len(resets)}"
            )
        for i, r in enumerate(resets):
            a, b = phases[i], phases[i + 1]
            if r is None:
                if a.nx != b.nx:
                    raise ValueError(
                        f"Problem.resets[{i}]: phases '{a.name}' (nx={a.nx}) and '{b.name}' "
                        f"(nx={b.nx}) differ in state dimension; a ResetMap is required"
                    )
                continue
            if not isinstance(r, ResetMap):
                raise ValueError(f"Problem.resets[{i}]: expected ResetMap or None, got {type(r).__name__}")
            if r.nx_in != a.nx or r.nx_out != b.nx:
                raise ValueError(
                    f"Problem.resets[{i}] ('{r.name}'): maps {r.nx_in} -> {r.nx_out} but phases "
                    f"need {a.nx} -> {b.nx}"
                )
        self.resets = resets

    @property
    def n_phases(self) -> int:
        return len(self.phases)

    def durations(self) -> np.ndarray:
        return np.array([p.duration for p in self.phases])

    def with_x0(self, x0) -> Problem:
        """Same phases and resets, new initial state (receding horizon)."""
        return Problem(x0, self.phases, self.resets)

    def tail(
        self,
        phase: int,
        knots: int,
        x0,
        durations,
        free_current: bool = False,
        free_later: bool = False,
    ) -> Problem:
        """What is left ``knots`` knots into phase ``phase`` of a plan with ``durations``, from ``x0``, on
        the plan's own time grid: the phases before it dropped, its first ``knots`` knots dropped and its
        duration the rest of the plan's, ``(N - knots) T / N`` (the step ``dt`` kept); the later phases
        at the plan's durations. ``free_current`` / ``free_later``: those durations free within what is
        left of their bounds instead of fixed.

        With every duration fixed, the plan's tail is exactly a solution of this problem (the principle of
        optimality holds on a fixed grid; a free ``T`` scales every knot of its phase, elapsed ones too)."""
        if not 0 <= phase < self.n_phases:
            raise ValueError(f"Problem.tail: phase must be in [0, {self.n_phases - 1}], got {phase}")
        ph = self.phases[phase]
        if int(knots) != knots or not 0 <= knots < ph.n_knots:
            raise ValueError(f"Problem.tail: knots must be an integer in [0, {ph.n_knots - 1}], got {knots}")
        durations = np.asarray(durations, dtype=float)
        if durations.shape != (self.n_phases,) or not np.all(np.isfinite(durations) & (durations > 0)):
            raise ValueError(f"Problem.tail: durations must be {self.n_phases} finite values > 0")
        knots = int(knots)
        left = ph.n_knots - knots
        T = float(durations[phase]) * left / ph.n_knots
        bounds = (None, None)
        if free_current and ph.free:
            elapsed = float(durations[phase]) - T
            lo, hi = max(ph.t_min - elapsed, MIN_REMAINING * left), ph.t_max - elapsed
            if lo < hi:
                bounds, T = (lo, hi), min(max(T, lo), hi)
        first = Phase(ph.model, left, T, *bounds, u_lb=ph.u_lb, u_ub=ph.u_ub, name=ph.name)
        later = []
        for q, T in zip(self.phases[phase + 1 :], durations[phase + 1 :], strict=True):
            bounds = (q.t_min, q.t_max) if free_later and q.free else (None, None)
            T = min(max(float(T), q.t_min), q.t_max)
            later.append(Phase(q.model, q.n_knots, T, *bounds, u_lb=q.u_lb, u_ub=q.u_ub, name=q.name))
        return Problem(x0, [first, *later], self.resets[phase:])

    def remaining(self, elapsed: float, x0, phase: int = 0) -> Problem:
        """What is left ``elapsed`` seconds into phase ``phase``, from the state ``x0`` (a shrinking
        horizon): the phases before it dropped, its duration (or, free, its bounds) shortened by
        ``elapsed``, its knot count kept (the step ``dt`` shrinks with it)."""
        if not 0 <= phase < self.n_phases:
            raise ValueError(f"Problem.remaining: phase must be in [0, {self.n_phases - 1}], got {phase}")
        ph = self.phases[phase]
        if not (np.isfinite(elapsed) and elapsed >= 0):
            raise ValueError(f"Problem.remaining: elapsed must be finite and >= 0, got {elapsed}")
        least = MIN_REMAINING * ph.n_knots
        if ph.t_max - elapsed < least:
            raise ValueError(
                f"Problem.remaining: phase '{ph.name}' ends by {ph.t_max:.4g} s; {elapsed:.4g} s into it "
                "nothing is left (start the next phase)"
            )
        t_min, t_max = max(ph.t_min - elapsed, least), ph.t_max - elapsed
        T = min(max(ph.duration - elapsed, t_min), t_max)
        bounds = (t_min, t_max) if ph.free and t_min < t_max else (None, None)
        first = Phase(ph.model, ph.n_knots, T, *bounds, u_lb=ph.u_lb, u_ub=ph.u_ub, name=ph.name)
        return Problem(x0, [first, *self.phases[phase + 1 :]], self.resets[phase:])
