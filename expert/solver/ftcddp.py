"""FT-CDDP: free-terminal-time constrained multi-phase DDP (Section V, Algorithm 1).

Outer loop (Algorithm 1) around
  1. derivatives of every phase, batched over its knots (one casadi ``map`` call per phase);
  2. backward pass: per knot the PDAL QP of Eq. (14-15) in condensed form (:mod:`.backward`), value
     derivatives in time ``V_t, V_tx, V_tt`` (Eq. 16) and the duration update of Eq. (17) at each
     phase start, clamped to ``[t_min, t_max]``; phases are processed last to first through the reset
     maps, so a later phase's duration is eliminated before the earlier phase is processed;
  3. forward pass: nonlinear rollout with the feedback law, backtracking line search on the
     augmented-Lagrangian merit (the step scales the duration change too);
  4. outer AL updates, bound-constrained-Lagrangian (BCL) schedule: once the merit is stationary to
     ``omega`` the multipliers take their first-order update ``lam <- [lam + c/mu]`` if the violation is
     below ``eta``; otherwise the AL parameter ``mu`` is decreased (the penalty ``1/mu`` grows).

Second-order terms: ``hessian="exact"`` (default) is full DDP -- the dynamics tensor ``f_zz`` contracted
with ``V_x'``, the reset-map Hessian with ``V_x`` of the next phase and the constraint curvature weighted
by the multiplier estimates are all included.  ``hessian="gauss_newton"`` (iLQR) drops exactly those
three terms.  In exact mode an iteration whose second-order terms make some ``Q_uu`` indefinite is
redone in its Gauss-Newton form before any regularisation is added; this is a choice of Newton model,
not of derivatives (those are always exact), and ``history[i].second_order`` records it per iteration.

Control bounds (``Phase.u_lb/u_ub``): ``control_bounds="box"`` (default) solves the control part of the
knot QP as a box-QP by projected Newton (as Crocoddyl's BoxDDP), with zero feedback rows for clamped
controls, and the rollout clips the controls, so bounds hold exactly at every iterate;
``control_bounds="al"`` treats them as AL inequalities like ``h``.

Multiple shooting (``multiple_shooting=True``, FDDP): an ``init=(X, U)`` state guess is the first iterate
with its defects; the backward pass, rollout and merit model account for them (:mod:`.forward`,
:func:`_expected_change`) until a full step closes them.  Without a state guess it changes nothing.

Linear rollout (``rollout="linear"``, multiple-shooting SQP): the forward pass never rolls the nonlinear
dynamics out; the trial is the linear prediction of the gapped Riccati sweep (:func:`.forward.linear_phase`),
the defects stay in the iterate and in an l1 term of the merit (:meth:`FTCDDP._linear_search`).

Path constraints ``g``, ``h`` and the bounds are enforced at the running knots ``0..N-1`` of every phase,
``terminal_eq`` at knot ``N`` of its phase.

Stopping: ``|J_n - J_{n-1}| < tol_cost`` AND ``max(max|g|, max[h]_+) <= tol_feasibility`` AND
``KKT <= tol_stationarity`` where KKT is the larger of the exact gradient of the Lagrangian w.r.t. all
controls and the free durations (projected on the duration bounds) and the complementarity residual
``max |min(-h, lam)|``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from .backward import (
    al_stage_terms,
    backward_phase,
    eliminate_duration,
    phase_end_value,
    phase_sweep,
    size_tag,
)
from .casadi_model import CasadiActionModel
from .forward import (
    Gains,
    Multipliers,
    Trajectory,
    complementarity,
    gapped_trajectory,
    l1_gaps,
    lagrangian_gradient,
    linear_phase,
    merit,
    rollout,
    violations,
)
from .polish import MAX_NEWTON_STEPS, newton_polish
from .problem import Problem
from .result import IterationRecord, SolverResult, SolverStatus


@dataclass
class SolverOptions:
    """Tolerances and schedules of FT-CDDP (all configurable)."""

    max_iterations: int = 200
    tol_cost: float = 1e-9
    tol_feasibility: float = 1e-6
    tol_stationarity: float = 1e-6
    hessian: str = "exact"  # "exact" (full DDP) or "gauss_newton" (iLQR)
    control_bounds: str = "box"  # "box": box-QP in the backward pass + clipping; "al": AL inequalities
    mu0: float = 1e-2  # initial AL parameter mu of Eq. (11-13); penalty weight is 1/mu
    mu_factor: float = 0.1
    mu_min: float = 1e-9
    # bound-constrained-Lagrangian schedule (Conn-Gould-Toint, as in ProxDDP): inner tolerance
    # omega = omega0 mu, feasibility target eta = eta0 mu^alpha_eta, tightened by mu^beta_eta on success
    omega0: float = 1.0
    bcl_eta0: float = 1.0
    bcl_alpha_eta: float = 0.1
    bcl_beta_eta: float = 0.9
    # outer schedule: "bcl" (above) or "powell" (multipliers updated at every outer step, mu decreased
    # by mu_factor when the violation fell by less than powell_decrease since the previous outer step)
    al_schedule: str = "bcl"
    powell_decrease: float = 0.25
    outer_reset_reg: bool = False  # powell: restart the regularisation at reg0 after each outer step
    max_inner_iterations: int = 1000  # forces an outer update after this many steps with fixed multipliers
    # the inner (fixed-multiplier) loop also ends when it stalls: an accepted step changes the merit by
    # less than inner_stall_tol (relative), or the regularisation has reached inner_stall_reg
    inner_stall_tol: float = 1e-12
    inner_stall_reg: float = 1e6
    # inequality rows with ``lam + h/mu > -active_margin`` (active or about to be) enter the Hessian of
    # the merit model; the gradient keeps the exact [.]_+ (0 = the plain generalised Hessian)
    active_margin: float = 0.0
    reg0: float = 0.0
    reg_min: float = 1e-10
    reg_max: float = 1e10
    reg_factor: float = 10.0
    ls_c1: float = 1e-4
    ls_factor: float = 0.5
    ls_min_step: float = 1e-4
    ls_small_step: float = 0.1  # accepted steps below this raise the regularisation
    reg_bump: float = 1e-6
    # multiple shooting (FDDP, Mastalli et al. 2020): an ``init=(X, U)`` state guess is kept with its
    # defects instead of being replaced by the rollout of U; the backward pass sees the gaps
    # (V_x + V_xx gap at the next knot), the rollout closes them by the fraction alpha of the step, and
    # the line search uses the FDDP model of the merit change (which may be an increase while gaps
    # close: accepted if the merit rises by less than ls_accept_increase times the model)
    multiple_shooting: bool = False
    ls_accept_increase: float = 2.0
    # rollout="linear" (multiple-shooting SQP, as the linear rollout of ProxDDP/Aligator or the GNMS of
    # Giftthaler et al. 2018): no nonlinear rollout; the trial states are the Riccati sweep's linear
    # prediction x + dx (dx_{n+1} = A dx_n + B du_n + alpha gap_{n+1}), the defects stay equality rows
    # (costates = their multipliers) measured in the l1 merit AL + nu sum|gap|; nu is raised so that the
    # step is a descent direction with slope <= -l1_rho nu sum|gap| (Byrd-Nocedal, Nocedal-Wright 18.3).
    # "nonlinear" (default): the closed-loop rollout of Algorithm 1.
    rollout: str = "nonlinear"
    # path equalities g(x, u) = 0: "al" (AL terms of Eq. 11-12 only), or "qp": at every knot where g_u has
    # full row rank (and the phase has no box bounds) the knot QP also satisfies the linearised equality
    # exactly (Eq. 14-15 with a zero dual block for these rows) and the rows' multipliers take the QP's
    # multiplier at every accepted step (SQP-like); the AL terms stay in the merit.  Nonlinear rollout only.
    path_equality: str = "qp"
    # path_equality="qp" in phases with box bounds (control_bounds="box"): the knot QP keeps the equality
    # exact and the controls in their box by a primal-dual active set (knots where it has no exact solution
    # keep the rows as AL terms only); False (default): such phases keep the AL treatment (measured on the
    # Table I OCPs: the linkage rows then hold exactly, but the cold starts end no better)
    path_equality_box: bool = False
    # path_equality="qp": the rollout's projection drives each row to "zero" (g = 0) or, "linear", to what the
    # linearised step of length alpha leaves, (1 - alpha) gbar (a second-order correction that keeps the
    # line search's short steps short; "zero" restores all of the equality at any alpha)
    project_target: str = "zero"
    # AL restart (powell schedule): once the iterate is feasible (tol_feasibility) while some row's penalty
    # has reached 1/restart_mu, the multipliers are reset to zero and every penalty to 1/mu0, and the inner
    # and outer loops start again from the current iterate (at most max_restarts times).  At penalties of
    # 1e8-1e9 the estimates lam + c/mu are round-off and the inner problems are too ill-conditioned to
    # certify stationarity; from a feasible point a fresh schedule builds the multipliers up at moderate
    # penalties.  None: off.
    restart_mu: float | None = None
    max_restarts: int = 3
    restart_mu0: float | None = None  # the AL parameter of every row after a restart (None: mu0)
    restart_keep_multipliers: bool = False  # keep the multipliers held (True) instead of zeroing them
    l1_rho: float = 0.1
    l1_nu0: float = 0.0
    # inner model of the inequality rows: "al" (default): the generalised Hessian of the AL merit at the
    # current point (the rows with lam + h/mu > 0 are held like equalities for one step); "active_set": the
    # step minimises the piecewise-quadratic model sum mu/2 [lam + (h + h_z dz)/mu]_+^2 of the penalty
    # exactly, by a primal-dual active-set loop on the LQ subproblem (semismooth Newton on the model:
    # Riccati sweep on one piece, linear prediction of h, re-identified piece, until it repeats; at most
    # active_set_max sweeps per iteration, no new derivatives), so the step already knows which rows it
    # will activate or release; tried at the full step, the default step if the merit rejects it there
    # (replaces active_margin; measured: fewer iterations, not less time -- README "Solver: FT-CDDP")
    inner_model: str = "al"
    active_set_max: int = 3
    # Newton-KKT polish (:mod:`.polish`, ALTRO's second stage): when the loop above stops without
    # converging at a violation <= polish_feasibility, Newton's method on the KKT conditions of the
    # multiple-shooting transcription on the identified active set; its KKT point (stationarity checked
    # again by the solver's adjoint) replaces the AL iterate and the status becomes CONVERGED, otherwise
    # the AL iterate is returned and the message says why the polish failed; it starts from the end point
    # or, if that is not within polish_feasibility, from the last AL iterate that was; polish_max_iterations
    # bounds its Newton steps and its working-set changes each (catch-high from the AL's iteration 1000:
    # 122 steps, 67 changes; from 900: 190 steps)
    polish: bool = False
    polish_feasibility: float = 1e-5
    polish_max_iterations: int = MAX_NEWTON_STEPS
    # warm start (init a SolverResult, e.g. res.shifted(1)) with polish on: the polish is tried first, from
    # the warm start's states, controls, durations and multipliers (an SQP warm start); the AL loop runs
    # only if it fails.  Measured (benchmarks/plan_warm_resolve.py): catch-high, grasp-high, catch-exp
    # re-solves one knot later in 0.4-1.5 s (median 0.4-0.55 s); the AL loop's took 6-46 s and stalled on
    # one of the three tasks in each of two runs (README "Planning"); polish_warm_max_iterations bounds
    # that attempt (a re-solve that needs more is left to the AL loop)
    polish_warm: bool = True
    polish_warm_max_iterations: int = 50
    verbose: bool = False

    def __post_init__(self) -> None:
        if self.control_bounds not in ("box", "al"):
            raise ValueError(f"SolverOptions.control_bounds: 'box' or 'al', got {self.control_bounds!r}")
        if self.al_schedule not in ("bcl", "powell"):
            raise ValueError(f"SolverOptions.al_schedule: 'bcl' or 'powell', got {self.al_schedule!r}")
        if self.path_equality not in ("al", "qp"):
            raise ValueError(f"SolverOptions.path_equality: 'al' or 'qp', got {self.path_equality!r}")
        if self.project_target not in ("zero", "linear"):
            raise ValueError(f"SolverOptions.project_target: 'zero' or 'linear', got {self.project_target!r}")
        if self.inner_model not in ("al", "active_set"):
            raise ValueError(f"SolverOptions.inner_model: 'al' or 'active_set', got {self.inner_model!r}")
        if self.rollout not in ("nonlinear", "linear"):
            raise ValueError(f"SolverOptions.rollout: 'nonlinear' or 'linear', got {self.rollout!r}")
        if self.rollout == "linear" and self.multiple_shooting:
            raise ValueError("SolverOptions: rollout='linear' keeps the gaps itself; multiple_shooting: off")
        if not 0 < self.l1_rho < 1:
            raise ValueError("SolverOptions.l1_rho: must be in (0, 1)")
        if self.hessian not in ("exact", "gauss_newton"):
            raise ValueError(f"SolverOptions.hessian: 'exact' or 'gauss_newton', got {self.hessian!r}")
        for name in ("tol_cost", "tol_feasibility", "tol_stationarity", "mu0", "mu_min"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SolverOptions.{name}: must be > 0")
        if not 0 < self.mu_factor < 1:
            raise ValueError("SolverOptions.mu_factor: must be in (0, 1)")
        if self.max_iterations < 0:
            raise ValueError("SolverOptions.max_iterations: must be >= 0")


_V0 = np.zeros(0)
_EYE0 = np.zeros((0, 0))
_H0 = np.zeros((0, 0, 0))
_GAP0 = np.zeros((1, 1))
_W0 = np.zeros((1, 1, 1))
_GZ0 = np.zeros((1, 0, 1))
_G0 = np.zeros((1, 0))
_GZZ0 = np.zeros((1, 0, 1, 1))
_ACT0 = np.zeros((1, 1))


_HZ_NONE: dict[int, np.ndarray] = {}


def _hz_none(nz: int) -> np.ndarray:
    """An empty (0, nz) Jacobian of AL control-bound rows (shared, never written)."""
    a = _HZ_NONE.get(nz)
    if a is None:
        a = _HZ_NONE[nz] = np.zeros((0, nz))
    return a


@dataclass
class _Backward:
    gains: Gains
    dV1: float
    dV2: float
    grad_max: float
    lam_hat: Multipliers
    # multiple shooting: sum (V_x + V_xx gap).gap and sum gap.V_xx gap over all knots, and per phase
    # the rows V_yy[:nx, :] of every knot (knot 0: the value after the duration is eliminated)
    sg: float = 0.0
    sq: float = 0.0
    W: list[np.ndarray] | None = None
    # linear rollout: per phase the Jacobians fz (w.r.t. (x, T, u)), the merit gradients Lz and the
    # terminal merit gradient on (x, T), and the reset Jacobian to the next phase (None for the last)
    fz: list[np.ndarray] | None = None
    Lz: list[np.ndarray] | None = None
    tg: list[np.ndarray] | None = None
    J: list[np.ndarray | None] | None = None
    # path_equality="qp": per phase the QP multiplier correction of the equality rows (None: AL rows)
    eq_y: list[np.ndarray | None] | None = None
    # inner_model="active_set": per phase the inequality Jacobians h_z (w.r.t. (x, T, u)) and the penalty
    # piece (0/1 per row) the model was expanded on
    hz: list[np.ndarray] | None = None
    act: list[np.ndarray] | None = None

    @staticmethod
    def with_multipliers(bw: _Backward, mult: Multipliers) -> _Backward:
        """``bw`` reporting ``mult`` as its multiplier estimates (the result after a Newton-KKT polish)."""
        return replace(bw, lam_hat=mult)


def _full_mu(mult: Multipliers, mu: float) -> Multipliers:
    """One AL parameter ``mu`` for every constraint row (arrays shaped like the multipliers)."""
    return Multipliers(
        [np.full(a.shape, mu) for a in mult.eq],
        [np.full(a.shape, mu) for a in mult.ineq],
        [np.full(a.shape, mu) for a in mult.te],
    )


def _row_violations(traj: Trajectory, mult: Multipliers) -> Multipliers:
    """``|g|``, ``|te|`` and ``[h]_+`` per row (the shapes of the multipliers)."""
    return Multipliers(
        [np.abs(g) for g in traj.g],
        [np.maximum(h, 0.0) for h in traj.h],
        [np.abs(t) for t in traj.te],
    )


def _expected_change(bw: _Backward, traj: Trajectory, cand: Trajectory, alpha: float) -> float:
    """Model of the merit change of the step ``alpha`` (negative: a decrease).

    Single shooting: ``alpha dV1 + alpha^2 dV2`` (``dV1 = sum Q_u k``, ``dV2 = sum k Q_uu k / 2``).  With
    gaps (FDDP, Mastalli et al. 2020): ``alpha (dV1 + sg) + alpha^2 (dV2 - sq/2) - (1 - alpha) sv`` with
    ``sg = sum (V_x + V_xx gap).gap``, ``sq = sum gap.V_xx gap`` and ``sv = sum gap.V_yy dy`` for the
    deviation ``dy = (x - xbar, T - Tbar)`` of the trial rollout at every knot.  This is exact on a
    linear-quadratic problem for every ``alpha`` (there ``dy = alpha dy*``; a test checks it); Crocoddyl's
    ``expectedImprovement`` puts ``sv`` where this has ``sv / alpha`` (equal only at ``alpha = 1``),
    which on such a problem predicts a rise of the cost for steps that lower it.
    """
    e = alpha * bw.dV1 + alpha * alpha * bw.dV2
    if traj.gaps is None:
        return e
    sv = 0.0
    for i, (W, G) in enumerate(zip(bw.W, traj.gaps, strict=True)):
        dY = np.empty((W.shape[0], W.shape[2]))
        nx = G.shape[1]
        dY[:, :nx] = cand.X[i] - traj.X[i]
        dY[:, nx] = cand.T[i] - traj.T[i]
        sv += float(np.einsum("ni,nia,na->", G, W, dY))
    return e + alpha * bw.sg - 0.5 * alpha * alpha * bw.sq - (1.0 - alpha) * sv


def _check_array(a, shape: tuple[int, ...], field: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{field}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: contains NaN or inf")
    return arr


class FTCDDP:
    """Free-terminal constrained multi-phase DDP.  ``FTCDDP(options).solve(problem, init)``."""

    def __init__(self, options: SolverOptions | None = None) -> None:
        self.options = options or SolverOptions()

    def _hard_eq(self, phase) -> bool:
        """``path_equality="qp"`` applies to this phase: equality rows, no more than controls (and no box,
        unless ``path_equality_box``)."""
        o = self.options
        box = phase.nb > 0 and o.control_bounds == "box"
        return (
            o.path_equality == "qp"
            and o.rollout == "nonlinear"
            and 0 < phase.model.ng <= phase.nu
            and (not box or o.path_equality_box)
        )

    def _nb_al(self, phase) -> int:
        return phase.nb if self.options.control_bounds == "al" else 0

    # ------------------------------------------------------------------ initial guess
    def _polish(self, problem: Problem, X, U, T, mult, mus, reg: float, max_iterations: int | None = None):
        """The Newton-KKT polish (:mod:`.polish`) from ``(X, U, T, mult)``: ``(result, bw, note)``, ``bw``
        a Gauss-Newton backward pass at the polished point for its feedback gains (regularised as the loop
        would until every Q_uu is positive definite; ``None`` if the polish failed or no pass succeeds),
        reporting the polish's multipliers."""
        o = self.options
        pr = newton_polish(
            problem,
            [np.asarray(x, float) for x in X],
            [np.asarray(u, float) for u in U],
            np.asarray(T, float),
            mult,
            tol_feasibility=o.tol_feasibility,
            tol_stationarity=o.tol_stationarity,
            max_iterations=max_iterations or o.polish_max_iterations,
            max_active_changes=max_iterations or o.polish_max_iterations,
            verbose=o.verbose,
        )
        note = (
            f"Newton-KKT polish: {pr.message} ({pr.iterations} Newton steps, {pr.active_changes} "
            f"active-set changes, feasibility {pr.feasibility:.1e}, KKT {pr.stationarity:.1e})"
        )
        bw, r = None, max(reg, o.reg_min)
        while pr.converged and bw is None and r <= o.reg_max:
            bw = self._backward(problem, pr.traj, pr.mult, mus, r, False, None)
            r = max(r * o.reg_factor, o.reg_bump)
        return pr, (_Backward.with_multipliers(bw, pr.mult) if bw is not None else None), note

    def _initial(self, problem: Problem, init):
        phases = problem.phases
        T = problem.durations()
        mult = Multipliers(
            [np.zeros((p.n_knots, p.model.ng)) for p in phases],
            [np.zeros((p.n_knots, p.model.nh + self._nb_al(p))) for p in phases],
            [np.zeros(p.model.nte) for p in phases],
        )
        mu = self.options.mu0
        Xbar = [np.zeros((p.n_knots + 1, p.nx)) for p in phases]
        K = [np.zeros((p.n_knots, p.nu, p.nx + 1)) for p in phases]
        if init is None:
            U = [np.clip(np.zeros((p.n_knots, p.nu)), p.u_lb, p.u_ub) for p in phases]
        elif isinstance(init, SolverResult):
            if len(init.us) != len(phases):
                raise ValueError(f"init.us: result has {len(init.us)} phases, problem has {len(phases)}")
            U = [_check_array(init.us[i], (p.n_knots, p.nu), f"init.us[{i}]") for i, p in enumerate(phases)]
            Xbar = [
                _check_array(init.xs[i], (p.n_knots + 1, p.nx), f"init.xs[{i}]") for i, p in enumerate(phases)
            ]
            K = [
                _check_array(init.K[i], (p.n_knots, p.nu, p.nx + 1), f"init.K[{i}]")
                for i, p in enumerate(phases)
            ]
            T = np.array(
                [
                    min(max(float(d), p.t_min), p.t_max) if p.free else p.duration
                    for d, p in zip(
                        _check_array(init.durations, (len(phases),), "init.durations"), phases, strict=False
                    )
                ]
            )
            for i in range(len(phases)):
                mult.eq[i] = _check_array(
                    init.eq_multipliers[i], mult.eq[i].shape, f"init.eq_multipliers[{i}]"
                )
                mult.ineq[i] = _check_array(
                    init.ineq_multipliers[i], mult.ineq[i].shape, f"init.ineq_multipliers[{i}]"
                )
                mult.te[i] = _check_array(
                    init.terminal_multipliers[i], mult.te[i].shape, f"init.terminal_multipliers[{i}]"
                )
            mu = max(float(init.penalty), self.options.mu_min)
        else:
            try:
                Xg, Ug = init
            except (TypeError, ValueError):
                raise ValueError(
                    "init: expected None, a SolverResult or a tuple (X, U) of per-phase lists"
                ) from None
            if len(Ug) != len(phases) or (Xg is not None and len(Xg) != len(phases)):
                raise ValueError(f"init: expected per-phase lists of length {len(phases)}")
            U = [_check_array(Ug[i], (p.n_knots, p.nu), f"init U[{i}]") for i, p in enumerate(phases)]
            if Xg is not None:
                # single shooting: X is validated, the first rollout is open loop from x0;
                # multiple shooting: (X, U) is the first iterate, with its gaps
                Xc = [
                    _check_array(x, (p.n_knots + 1, p.nx), f"init X[{i}]")
                    for i, (x, p) in enumerate(zip(Xg, phases, strict=True))
                ]
                linear = self.options.rollout == "linear"
                if self.options.multiple_shooting or linear:  # the state guess is the iterate, gaps and all
                    traj = gapped_trajectory(problem, Xc, U, T, self.options.control_bounds == "box")
                    if traj.max_gap() == 0.0 and not linear:
                        traj.gaps = None
                    return traj, mult, mu
        gains = Gains(
            k=[np.zeros((p.n_knots, p.nu)) for p in phases],
            K=K,
            kT=np.zeros(len(phases)),
            KTx=[np.zeros(p.nx) for p in phases],
        )
        traj = rollout(problem, Xbar, U, T, gains, 0.0, self.options.control_bounds == "box")
        if traj is None:
            raise ValueError("init: the initial rollout is not finite (NaN/inf states)")
        if self.options.rollout == "linear":  # the iterate of the SQP carries its (here zero) defects
            traj.gaps = [np.zeros((p.n_knots + 1, p.nx)) for p in phases]
        return traj, mult, mu

    # ------------------------------------------------------------------ backward pass
    def _backward(
        self,
        problem: Problem,
        traj: Trajectory,
        mult: Multipliers,
        mus: Multipliers,
        reg: float,
        second: bool,
        act: list[np.ndarray] | None = None,
    ) -> _Backward | None:
        """``mus``: the AL parameter of every constraint row (shaped like the multipliers); ``act``: per phase
        the quadratic piece (0/1 per inequality row) of the penalty to expand (None: the current one)."""
        n = problem.n_phases
        ks, Ks, KTxs = [None] * n, [None] * n, [None] * n
        kT = np.zeros(n)
        lh_eq, lh_in, lh_te = [None] * n, [None] * n, [None] * n
        dV1 = dV2 = 0.0
        gmax = 0.0
        Vx0 = Vxx0 = px0 = None
        gaps = traj.gaps
        has_gap = gaps is not None
        Ws = [None] * n if has_gap else None
        sg = sq = 0.0
        fzs, Lzs, tgs, Jrs = [None] * n, [None] * n, [None] * n, [None] * n
        eq_y = [None] * n
        hzs = [None] * n
        for i in range(n - 1, -1, -1):
            ph = problem.phases[i]
            m = ph.model
            N, nx, nh = ph.n_knots, m.nx, m.nh
            ny = nx + 1
            dt = traj.T[i] / N
            mu_eq, mu_in, mu_te = mus.eq[i], mus.ineq[i], mus.te[i]
            v_in = mult.ineq[i] + traj.h[i] / mu_in
            w_in = np.maximum(v_in[:, :nh], 0.0)
            wts = None
            if act is not None:  # one quadratic piece of the penalty: gradient act v, curvature act / mu
                wts = (np.ascontiguousarray(act[i] * v_in), np.ascontiguousarray(act[i] / mu_in))
            has_box = ph.nb > 0 and self.options.control_bounds == "box"
            hard = self._hard_eq(ph)
            w_eq = mult.eq[i] + traj.g[i] / mu_eq
            eq_h = hard and second and hasattr(m, "calc_diff_raw")
            if eq_h:  # the rows' curvature is weighted in the backward pass (least-squares multiplier)
                w_eq = np.zeros_like(w_eq)
            if not second:  # Gauss-Newton: no constraint curvature either
                w_eq, w_in = np.zeros_like(w_eq), np.zeros_like(w_in)
            s = 1.0 / N
            nb_al = self._nb_al(ph)
            # terminal value of the phase: terminal cost + terminal-equality AL + next phase through reset
            lam_te_w = mult.te[i] + traj.te[i] / mu_te
            td = m.terminal_diff(traj.X[i][-1], dt, lam_te_w if second else np.zeros_like(lam_te_w))
            has_next = i < n - 1
            J = H = _EYE0
            use_H = False
            if has_next:
                r = problem.resets[i]
                if r is None:
                    J = np.eye(nx)
                else:
                    _, J, Hr = r.diff(traj.X[i][-1], second)
                    if second:
                        H, use_H = Hr, True
            Jrs[i] = J if has_next else None
            k = np.zeros((N, m.nu))
            K = np.zeros((N, m.nu, ny))
            Y = np.zeros((N, m.ng)) if hard else _G0  # the QP multiplier corrections (path_equality="qp")
            if has_box:
                lo, hi = ph.u_lb - traj.U[i], ph.u_ub - traj.U[i]
            else:
                lo = hi = np.zeros((1, 1))
            if has_gap:
                gap_i = np.ascontiguousarray(gaps[i][1:])
                W = np.zeros((N + 1, nx, ny))
            else:
                gap_i, W = _GAP0, _W0
            if hasattr(m, "calc_diff_raw"):  # compiled path: the whole phase in one call (phase_sweep)
                raw, off = m.calc_diff_raw(traj.X[i], traj.U[i], dt, w_eq, w_in, second, eq_h)
                hz_extra = ph.bound_jacobian() if nb_al else _hz_none(nx + 1 + m.nu)
                (
                    fail,
                    fz,
                    Lz,
                    lh_eq[i],
                    lh_in[i],
                    hzs[i],
                    lh_te[i],
                    p0,
                    d1,
                    d2,
                    gm,
                    sg_i,
                    sq_i,
                    kTi,
                    KTx,
                    Vx0,
                    Vxx0,
                    d1T,
                    d2T,
                ) = phase_sweep(
                    raw,
                    off if len(off) == 7 else (*off, -1),
                    size_tag(nx),
                    size_tag(m.nu),
                    size_tag(m.ng if hard else 0),
                    m.ng,
                    nh,
                    traj.g[i],
                    traj.h[i],
                    hz_extra,
                    mult.eq[i],
                    mult.ineq[i],
                    mu_eq,
                    mu_in,
                    s,
                    self.options.active_margin,
                    eq_h,
                    wts[0] if wts is not None else _ACT0,
                    wts[1] if wts is not None else _ACT0,
                    wts is not None,
                    td.lfy,
                    td.lfyy,
                    td.te,
                    td.tey,
                    mult.te[i],
                    mu_te,
                    has_next,
                    J,
                    H if use_H else _H0,
                    use_H,
                    Vx0 if has_next else _V0,
                    Vxx0 if has_next else _EYE0,
                    px0 if has_next else _V0,
                    second,
                    reg,
                    k,
                    K,
                    lo,
                    hi,
                    has_box,
                    gap_i,
                    has_gap,
                    W,
                    hard,
                    Y,
                    traj.T[i],
                    ph.t_min,
                    ph.t_max,
                    ph.free,
                )
                if fail >= 0:
                    return None
            else:  # any ActionModel: the same terms in numpy
                d = m.calc_diff(traj.X[i], traj.U[i], dt, w_eq, w_in, second)
                hz = d.hz
                if nb_al:
                    hz = np.concatenate(
                        [hz, np.broadcast_to(ph.bound_jacobian(), (N, ph.nb, hz.shape[2]))], axis=1
                    )
                Lz, Lzz, lh_eq[i], lh_in[i] = al_stage_terms(
                    d.lz,
                    d.lzz,
                    traj.g[i],
                    d.gz,
                    traj.h[i],
                    hz,
                    mult.eq[i],
                    mult.ineq[i],
                    mu_eq,
                    mu_in,
                    self.options.active_margin,
                    wts,
                )
                if act is not None:
                    hzs[i] = hz.copy()
                    hzs[i][:, :, nx] *= s
                # derivatives w.r.t. dt -> w.r.t. the duration T (dt = T / N)
                fz = d.fz
                fz[:, :, nx] *= s
                Lz[:, nx] *= s
                Lzz[:, nx, :] *= s
                Lzz[:, :, nx] *= s
                gzs, gzzs = d.gz.copy(), None
                gzs[:, :, nx] *= s
                use_fzz = second and d.fzz is not None
                if use_fzz:
                    fzz = d.fzz
                    fzz[:, :, nx, :] *= s
                    fzz[:, :, :, nx] *= s
                else:
                    fzz = np.zeros((1, 1, 1, 1))
                Vy, Vyy, p, lh_te[i] = phase_end_value(
                    td.lfy,
                    td.lfyy,
                    td.te,
                    td.tey,
                    mult.te[i],
                    mu_te,
                    s,
                    has_next,
                    J,
                    H if use_H else _H0,
                    use_H,
                    Vx0 if has_next else _V0,
                    Vxx0 if has_next else _EYE0,
                    px0 if has_next else _V0,
                )
                if hard:
                    gz_i, gv_i, lhe_i = np.ascontiguousarray(gzs), np.ascontiguousarray(traj.g[i]), lh_eq[i]
                else:
                    gz_i, gv_i, lhe_i = _GZ0, _G0, _G0
                gzz_i = gzzs if eq_h else _GZZ0
                fail, Vy0, Vyy0, p0, d1, d2, gm, sg_i, sq_i = backward_phase(
                    np.ascontiguousarray(fz),
                    Lz,
                    np.ascontiguousarray(Lzz),
                    np.ascontiguousarray(fzz),
                    use_fzz,
                    Vy,
                    np.ascontiguousarray(Vyy),
                    p,
                    reg,
                    size_tag(nx),
                    size_tag(m.nu),
                    size_tag(m.ng if hard else 0),
                    k,
                    K,
                    lo,
                    hi,
                    has_box,
                    gap_i,
                    has_gap,
                    W,
                    gz_i,
                    gv_i,
                    hard,
                    Y,
                    gzz_i,
                    eq_h,
                    lhe_i,
                )
                if fail >= 0:
                    return None
                kTi, KTx, Vx0, Vxx0, d1T, d2T = eliminate_duration(
                    Vy0, Vyy0, traj.T[i], ph.t_min, ph.t_max, ph.free, reg
                )
            if act is not None:
                fzs[i] = fz
            if self.options.rollout == "linear":  # (only the linear rollout reads these)
                tg = td.lfy + td.tey.T @ lh_te[i]
                tg[nx] *= s
                fzs[i], Lzs[i], tgs[i] = fz, Lz, tg
            if hard:  # the QP's multiplier of the rows: the estimate lam + g/mu plus the QP's correction
                lh_eq[i] = lh_eq[i] + Y
                eq_y[i] = Y
            if has_gap:  # the phase-start gap: the previous phase (or x0) sees V at the reached state
                g0 = gaps[i][0]
                W[0, :, :nx] = Vxx0
                Ws[i] = W
                Vx0 = Vx0 + Vxx0 @ g0
                sg += sg_i + float(Vx0 @ g0)
                sq += sq_i + float(g0 @ Vxx0 @ g0)
            px0 = p0[:nx]
            gmax = max(gmax, gm)
            if ph.free:
                gT = p0[nx]
                at_lo = traj.T[i] <= ph.t_min + 1e-12 and gT > 0
                at_hi = traj.T[i] >= ph.t_max - 1e-12 and gT < 0
                if not (at_lo or at_hi):
                    gmax = max(gmax, abs(gT))
            ks[i], Ks[i], KTxs[i], kT[i] = k, K, KTx, kTi
            dV1 += d1 + d1T
            dV2 += d2 + d2T
        return _Backward(
            Gains(ks, Ks, kT, KTxs),
            dV1,
            dV2,
            gmax,
            Multipliers(lh_eq, lh_in, lh_te),
            sg,
            sq,
            Ws,
            fzs,
            Lzs,
            tgs,
            Jrs,
            eq_y,
            hzs if act is not None else None,
            act,
        )

    # ------------------------------------------------------------------ active-set inner model
    @staticmethod
    def _piece(traj: Trajectory, mult: Multipliers, mus: Multipliers, H: list) -> list[np.ndarray]:
        """The penalty piece (1.0 where ``lam + h/mu > 0``, else 0.0) for inequality values ``H``."""
        return [
            np.ascontiguousarray(mult.ineq[i] + H[i] / mus.ineq[i] > 0.0, dtype=float) for i in range(len(H))
        ]

    def _predict_h(self, problem: Problem, traj: Trajectory, bw: _Backward) -> list[np.ndarray]:
        """``h + h_z dz`` along the full step of ``bw`` (linearised dynamics, the feedback law, clipping)."""
        box = self.options.control_bounds == "box"
        g = bw.gains
        out = []
        dxN = None
        for i, ph in enumerate(problem.phases):
            nx, N = ph.nx, ph.n_knots
            dx0 = np.zeros(nx) if i == 0 else bw.J[i - 1] @ dxN
            dT = 0.0
            if ph.free:
                dT = min(max(traj.T[i] + g.kT[i] + float(g.KTx[i] @ dx0), ph.t_min), ph.t_max) - traj.T[i]
            fz = bw.fz[i]
            dX, dU, _ = linear_phase(
                fz,
                g.k[i],
                g.K[i],
                traj.U[i],
                ph.u_lb,
                ph.u_ub,
                box and ph.nb > 0,
                np.ascontiguousarray(dx0),
                dT,
                1.0,
                np.zeros((N + 1, nx)),
                np.zeros((N, fz.shape[2])),
                np.zeros(nx + 1),
            )
            dxN = dX[-1]
            dz = np.concatenate([dX[:-1], np.full((N, 1), dT), dU], axis=1)
            out.append(traj.h[i] + np.einsum("ncz,nz->nc", bw.hz[i], dz))
        return out

    def _active_set_step(self, problem, traj, mult, mus, reg, second, bw: _Backward) -> _Backward:
        """Primal-dual active set on the LQ subproblem (``inner_model="active_set"``).

        ``bw`` is the sweep on the current piece; re-sweep on the piece the linear prediction of the step
        activates until it repeats (or ``active_set_max`` sweeps).  The stopping measures and multiplier
        estimates stay those of the current point (``bw``); gains and model change are the last sweep's."""
        act = bw.act
        cur = bw
        for _ in range(self.options.active_set_max):
            new = self._piece(traj, mult, mus, self._predict_h(problem, traj, cur))
            if all(np.array_equal(a, b) for a, b in zip(new, act, strict=True)):
                break
            nxt = self._backward(problem, traj, mult, mus, reg, second, new)
            if nxt is None:
                break
            cur, act = nxt, new
        if cur is not bw:
            cur.grad_max, cur.lam_hat = bw.grad_max, bw.lam_hat
        return cur

    # ------------------------------------------------------------------ linear rollout (SQP step)
    def _linear_trial(self, problem: Problem, traj: Trajectory, bw: _Backward, alpha: float):
        """The trial point ``(X + dX, U + dU, T + dT)`` of the linear rollout and the slope of the stage and
        terminal merit along it; ``None`` if it is not finite."""
        box = self.options.control_bounds == "box"
        g = bw.gains
        Xn, Un = [], []
        Tn = traj.T.copy()
        slope = 0.0
        dxN = None
        for i, ph in enumerate(problem.phases):
            G = traj.gaps[i]
            dx0 = alpha * G[0] if i == 0 else bw.J[i - 1] @ dxN + alpha * G[0]
            if ph.free:
                Tn[i] = min(max(traj.T[i] + alpha * g.kT[i] + float(g.KTx[i] @ dx0), ph.t_min), ph.t_max)
            dT = Tn[i] - traj.T[i]
            dX, dU, sl = linear_phase(
                bw.fz[i],
                g.k[i],
                g.K[i],
                traj.U[i],
                ph.u_lb,
                ph.u_ub,
                box and ph.nb > 0,
                np.ascontiguousarray(dx0),
                dT,
                alpha,
                G,
                bw.Lz[i],
                bw.tg[i],
            )
            slope += sl
            dxN = dX[-1]
            Xn.append(traj.X[i] + dX)
            Un.append(traj.U[i] + dU)
        if not all(np.isfinite(x).all() for x in Xn) or not np.isfinite(slope):
            return None, slope
        cand = gapped_trajectory(problem, Xn, Un, Tn, box)
        if not np.isfinite(cand.cost()) or not np.isfinite(l1_gaps(cand)):
            return None, slope
        return cand, slope

    def _linear_search(self, problem, traj, bw, mult, mus, nu, phi):
        """Backtracking on the l1 merit ``AL + nu sum|gap|`` along the linear rollout.

        The slope of the merit along the step is ``slope - nu sum|gap|`` (the linearised defects of the
        trial are ``(1 - alpha) gap``); ``nu`` is first raised, if needed, so that this is at most
        ``-l1_rho nu sum|gap|``.  Returns ``(accepted or None, alpha, nu, phi)`` with ``phi`` the merit of
        the current iterate at the (possibly new) ``nu``."""
        o = self.options
        c_cur = l1_gaps(traj)
        cand, slope = self._linear_trial(problem, traj, bw, 1.0)
        if c_cur > 0.0 and np.isfinite(slope):
            need = slope / ((1.0 - o.l1_rho) * c_cur)
            if need > nu:
                nu = need
                phi = merit(traj, mult, mus) + nu * c_cur
        alpha = 1.0
        while alpha >= o.ls_min_step:
            if alpha < 1.0:
                cand, slope = self._linear_trial(problem, traj, bw, alpha)
            if cand is not None:
                phi_c = merit(cand, mult, mus) + nu * l1_gaps(cand)
                # first-order model of the merit change of this trial (the clipped durations and controls
                # make the trial piecewise linear in alpha): its slope term is that of the trial itself
                ok = phi_c - phi <= o.ls_c1 * min(slope - alpha * nu * c_cur, 0.0)
                if np.isfinite(phi_c) and (ok or abs(phi_c - phi) <= 1e-14 * (1 + abs(phi))):
                    return (cand, phi_c), alpha, nu, phi
            alpha *= o.ls_factor
        return None, alpha, nu, phi

    # ------------------------------------------------------------------ main loop
    def solve(self, problem: Problem, init=None) -> SolverResult:
        """Algorithm 1.  ``init``: ``None``, a :class:`SolverResult` (warm start, e.g. ``res.shifted(1)``)
        or ``(X, U)`` per-phase lists (``X`` may be ``None``; kept with its gaps if ``multiple_shooting``)."""
        o = self.options
        if o.hessian == "exact":
            for i, r in enumerate(problem.resets):
                if r is not None and not r.has_hessian:
                    raise ValueError(
                        f"Problem.resets[{i}] ('{r.name}'): no hess given; exact DDP needs it "
                        "(or use SolverOptions(hessian='gauss_newton'))"
                    )
        t0 = time.perf_counter()
        traj, mult, mu = self._initial(problem, init)
        constrained = any(p.model.ng or p.model.nh or self._nb_al(p) or p.model.nte for p in problem.phases)
        reg = o.reg0
        eta = o.bcl_eta0 * mu**o.bcl_alpha_eta
        omega = o.omega0 * mu
        J_prev = np.inf
        mus = _full_mu(mult, mu)
        linear = o.rollout == "linear"
        has_in = not linear and any(p.model.nh + self._nb_al(p) for p in problem.phases)
        use_as = o.inner_model == "active_set" and has_in
        nu_l1 = o.l1_nu0  # l1 weight of the defects in the merit of the linear rollout
        phi = merit(traj, mult, mus) + nu_l1 * l1_gaps(traj)
        stalled_updates = 0
        restarts = 0
        inner_its = 0
        inner_stalled = False
        viol_outer = None
        box = o.control_bounds == "box"
        history: list[IterationRecord] = []
        # path_equality="qp": phases whose rollout projects the controls onto the path equality
        project = [self._hard_eq(p) and isinstance(p.model, CasadiActionModel) for p in problem.phases]
        project = project if any(project) else None
        status, message = SolverStatus.MAX_ITERATIONS, f"reached max_iterations={o.max_iterations}"
        bw = None
        alpha = 0.0
        it = 0
        kkt = np.inf
        warm = False  # a warm start solved by the polish alone (SolverOptions.polish_warm)
        polish_its = 0
        last_near = None  # (traj, lam_hat, it) of the last iterate within polish_feasibility (polish start)
        if o.polish and o.polish_warm and constrained and isinstance(init, SolverResult):
            pr, bw_p, note = self._polish(
                problem, init.xs, init.us, traj.T, mult, mus, reg, o.polish_warm_max_iterations
            )
            polish_its = pr.iterations
            if pr.converged and bw_p is not None:
                warm, traj, mult, bw, kkt = True, pr.traj, pr.mult, bw_p, pr.stationarity
                status, message = SolverStatus.CONVERGED, f"warm start: {note}"
        while not warm:
            # backward pass with increasing regularisation until every Q_uu is positive definite
            # (full DDP falls back to its Gauss-Newton part for this iteration when the second-order
            # terms make some Q_uu indefinite; recorded in the history as second_order=False)
            bw = None
            act = self._piece(traj, mult, mus, traj.h) if use_as and traj.gaps is None else None
            while bw is None:
                second = o.hessian == "exact"
                bw = self._backward(problem, traj, mult, mus, reg, second, act)
                if bw is None and second:
                    second = False
                    bw = self._backward(problem, traj, mult, mus, reg, second, act)
                if bw is None:
                    reg = max(reg * o.reg_factor, o.reg_bump)
                    if reg > o.reg_max:
                        break
            if bw is None:
                status, message = SolverStatus.DIVERGED, f"regularisation exceeded reg_max={o.reg_max}"
                break
            eq_v, in_v = violations(traj)
            feas = max(eq_v, in_v)
            if o.polish and feas <= o.polish_feasibility:
                last_near = (traj, bw.lam_hat, it)  # (iterates are never modified in place)
            comp = complementarity(traj, bw.lam_hat.ineq)
            kkt = max(bw.grad_max, comp)
            J = traj.cost()
            # (only where it can matter: the stopping test, an outer update that the complementarity
            # would trigger, the last iteration; the iterates are the same, history[i].kkt may be the
            # estimate's value elsewhere)
            inner_done_now = (
                bw.grad_max <= max(omega, o.tol_stationarity)
                or inner_its >= o.max_inner_iterations
                or inner_stalled
            )
            held_matters = (
                abs(J - J_prev) < o.tol_cost
                or (inner_done_now and comp > o.tol_stationarity)
                or it >= o.max_iterations
            )
            if constrained and feas <= o.tol_feasibility and kkt > o.tol_stationarity and held_matters:
                # the estimate lam + c/mu carries c/mu of round-off at a small mu: the multipliers held
                # may certify the KKT conditions where the estimate cannot (either pair is a certificate)
                comp_held = complementarity(traj, mult.ineq)
                kkt_held = max(lagrangian_gradient(problem, traj, mult, box), comp_held)
                if kkt_held < kkt:
                    kkt, comp = kkt_held, comp_held
            history.append(
                IterationRecord(
                    it,
                    J,
                    phi,
                    feas,
                    kkt,
                    alpha,
                    1.0 / mu,
                    reg,
                    second,
                    traj.T.copy(),
                    time.perf_counter() - t0,
                    traj.max_gap(),
                )
            )
            if o.verbose:
                print(
                    f"it {it:3d} J={J:.10g} merit={phi:.10g} feas={feas:.2e} kkt={kkt:.2e} "
                    f"alpha={alpha:.3g} mu={mu:.1e} reg={reg:.1e} 2nd={int(second)} gap={traj.max_gap():.1e} "
                    f"T={np.array2string(traj.T, precision=5)}"
                )
            if not np.isfinite(J):
                status, message = SolverStatus.DIVERGED, "cost is not finite"
                break
            if abs(J - J_prev) < o.tol_cost and feas <= o.tol_feasibility and kkt <= o.tol_stationarity:
                status, message = (
                    SolverStatus.CONVERGED,
                    (f"|dJ|={abs(J - J_prev):.1e} < {o.tol_cost:g}, feasibility {feas:.1e}, KKT {kkt:.1e}"),
                )
                break
            if it >= o.max_iterations:
                break
            # outer AL update once the merit is stationary enough (Algorithm 1 / Eq. 11-13 duals)
            inner_done = (
                bw.grad_max <= max(omega, o.tol_stationarity)
                or inner_its >= o.max_inner_iterations
                or inner_stalled
            )
            # the outer (AL) schedule judges the path constraints; the defects of the linear rollout are
            # the inner loop's (exact l1 penalty), so they neither trigger an update nor raise 1/mu
            feas_al = max(violations(traj, False)) if linear else feas
            if constrained and inner_done and o.restart_mu is not None and o.al_schedule == "powell":
                mu_rows = min([float(a.min()) for a in mus.eq + mus.ineq + mus.te if a.size] or [mu])
                restart = (
                    restarts < o.max_restarts and feas_al <= o.tol_feasibility and mu_rows <= o.restart_mu
                )
            else:
                restart = False
            if (
                constrained
                and inner_done
                and (feas_al > o.tol_feasibility or comp > o.tol_stationarity or restart)
            ):
                inner_its = 0
                inner_stalled = False
                if restart:
                    # AL restart from the (feasible) iterate: zero multipliers, every penalty back at 1/mu0
                    restarts += 1
                    mu = o.mu0 if o.restart_mu0 is None else o.restart_mu0
                    if not o.restart_keep_multipliers:
                        mult = Multipliers(
                            [np.zeros_like(a) for a in mult.eq],
                            [np.zeros_like(a) for a in mult.ineq],
                            [np.zeros_like(a) for a in mult.te],
                        )
                    mus = _full_mu(mult, mu)
                    viol_outer = None
                    stalled_updates = 0
                    omega = o.omega0 * mu
                    reg = o.reg0
                    phi = merit(traj, mult, mus) + nu_l1 * l1_gaps(traj)
                    if o.verbose:
                        print(
                            f"AL restart {restarts} at it {it}: feasibility {feas_al:.1e}, "
                            f"1/mu {1 / mu_rows:.0e}"
                        )
                    it += 1
                    alpha = 0.0
                    continue
                if o.al_schedule == "powell":
                    # Hestenes-Powell, row by row (as ALTRO): always take the first-order multiplier
                    # update; a row whose violation fell by less than powell_decrease since the previous
                    # outer step gets a stronger penalty of its own (a badly scaled row no longer forces
                    # the penalty of all the others up)
                    mult = bw.lam_hat
                    viol = _row_violations(traj, mult)
                    if viol_outer is None:
                        viol_outer = viol
                    stuck = True
                    for a, v, v0 in zip(
                        mus.eq + mus.ineq + mus.te,
                        viol.eq + viol.ineq + viol.te,
                        viol_outer.eq + viol_outer.ineq + viol_outer.te,
                        strict=True,
                    ):
                        if a.size:
                            bad = (v > o.tol_feasibility) & (v > o.powell_decrease * v0)
                            a[bad] = np.maximum(a[bad] * o.mu_factor, o.mu_min)
                            stuck &= not np.any(bad & (a > o.mu_min))
                    viol_outer = Multipliers(
                        [np.minimum(a, b) for a, b in zip(viol.eq, viol_outer.eq, strict=True)],
                        [np.minimum(a, b) for a, b in zip(viol.ineq, viol_outer.ineq, strict=True)],
                        [np.minimum(a, b) for a, b in zip(viol.te, viol_outer.te, strict=True)],
                    )
                    mu = min([float(a.min()) for a in mus.eq + mus.ineq + mus.te if a.size] or [mu])
                    if feas_al > o.tol_feasibility and stuck and mu <= o.mu_min:
                        stalled_updates += 1
                        if stalled_updates >= 5:
                            status, message = (
                                SolverStatus.INFEASIBLE,
                                f"violation {feas:.2e} does not decrease at the largest penalty "
                                f"1/mu={1 / mu:.1e}",
                            )
                            break
                    omega = max(omega * o.mu_factor, o.tol_stationarity)
                elif feas_al <= max(eta, o.tol_feasibility):
                    # BCL: constraints good enough for this penalty -> first-order multiplier update
                    mult = bw.lam_hat
                    eta = max(eta * mu**o.bcl_beta_eta, o.tol_feasibility)
                    omega = max(omega * mu, o.tol_stationarity)
                else:
                    # BCL: not feasible enough -> stronger penalty, looser targets
                    if mu <= o.mu_min:
                        stalled_updates += 1
                        if stalled_updates >= 5:
                            status, message = (
                                SolverStatus.INFEASIBLE,
                                (
                                    f"violation {feas:.2e} does not decrease at the largest penalty "
                                    f"1/mu={1 / mu:.1e}"
                                ),
                            )
                            break
                    mu = max(mu * o.mu_factor, o.mu_min)
                    eta = o.bcl_eta0 * mu**o.bcl_alpha_eta
                    omega = o.omega0 * mu
                if o.al_schedule != "powell":
                    mus = _full_mu(mult, mu)
                elif o.outer_reset_reg:
                    reg = o.reg0  # a new merit: the damping earned on the old one does not carry over
                phi = merit(traj, mult, mus) + nu_l1 * l1_gaps(traj)
                it += 1
                alpha = 0.0
                continue
            plain = None
            if act is not None:  # the step minimises the piecewise-quadratic model of the penalty exactly
                bw_as = self._active_set_step(problem, traj, mult, mus, reg, second, bw)
                if bw_as is not bw:  # tried at the full step only; if rejected there, the plain step
                    plain, bw = bw, bw_as
            # forward pass: backtracking line search on the AL merit (step scales the durations too)
            alpha = 1.0
            accepted = None
            inner_its += 1
            if linear:
                accepted, alpha, nu_l1, phi = self._linear_search(problem, traj, bw, mult, mus, nu_l1, phi)
            while not linear and alpha >= o.ls_min_step:
                gt = None
                if project is not None and o.project_target == "linear":
                    gt = [(1.0 - alpha) * g for g in traj.g]
                cand = rollout(problem, traj.X, traj.U, traj.T, bw.gains, alpha, box, traj.gaps, project, gt)
                if cand is not None:
                    phi_c = merit(cand, mult, mus)
                    expected = _expected_change(bw, traj, cand, alpha)
                    if traj.gaps is None or expected < 0.0:
                        ok = phi_c - phi <= o.ls_c1 * min(expected, 0.0)
                    else:  # closing gaps may cost merit: accept what the model predicts, within a factor
                        ok = phi_c - phi <= o.ls_accept_increase * expected
                    if np.isfinite(phi_c) and (ok or abs(phi_c - phi) <= 1e-14 * (1 + abs(phi))):
                        accepted = (cand, phi_c)
                        break
                if plain is not None:
                    bw, plain = plain, None
                    continue
                alpha *= o.ls_factor
            it += 1
            if accepted is None:
                alpha = 0.0
                reg = max(reg * o.reg_factor, o.reg_bump)
                if reg >= o.inner_stall_reg:
                    inner_stalled = True  # no step for these multipliers: update them (or the penalty)
                if reg > o.reg_max:
                    status, message = SolverStatus.DIVERGED, "line search failed at maximal regularisation"
                    break
                continue
            J_prev = J
            if abs(accepted[1] - phi) <= o.inner_stall_tol * (1.0 + abs(phi)) or reg >= o.inner_stall_reg:
                inner_stalled = True  # the merit no longer moves for these multipliers
            traj, phi = accepted
            if any(y is not None for y in bw.eq_y):
                # path_equality="qp": the equality rows' multipliers follow the QP step (SQP); merit with them
                for i, y in enumerate(bw.eq_y):
                    if y is not None:
                        mult.eq[i] = bw.lam_hat.eq[i] - (1.0 - alpha) * y
                phi = merit(traj, mult, mus)
            # Levenberg-Marquardt schedule: trust the quadratic model more after full steps, less after
            # strongly damped ones (the AL's active set changed along the step)
            if alpha >= 0.5:
                reg = reg / o.reg_factor if reg / o.reg_factor >= o.reg_min else 0.0
            elif alpha < o.ls_small_step and not linear:
                # (not with the linear rollout: damping the controls does not shorten the state step,
                # which the defects fix; measured on the pendulum with the power equality, 377 iterations
                # without the bump, INFEASIBLE at 1/mu = 1e9 with it)
                reg = min(max(reg * o.reg_factor, o.reg_bump), o.reg_max)
        eq_v, in_v = violations(traj)
        if o.polish and status != SolverStatus.CONVERGED and constrained and last_near is not None:
            # from the end point if it is within polish_feasibility, else from the last iterate that was
            # (catch-exp: the AL drifts from 4e-7 back to 4e-5 violation between iterations 1000 and 1200)
            start, base, where = traj, bw.lam_hat if bw is not None else mult, ""
            if max(eq_v, in_v) > o.polish_feasibility:
                start, base, k = last_near
                where = f" (from iteration {k})"
            pr, bw_p, note = self._polish(problem, start.X, start.U, start.T, base, mus, reg)
            note = note.replace("Newton-KKT polish:", f"Newton-KKT polish{where}:", 1)
            polish_its += pr.iterations
            if pr.converged:
                status, message = SolverStatus.CONVERGED, f"after {message}: {note}"
                traj, kkt, mult = pr.traj, pr.stationarity, pr.mult
                # gains of the polished point (the AL's, with the polish's multipliers, if no pass succeeds)
                bw = bw_p or (_Backward.with_multipliers(bw, mult) if bw is not None else None)
                eq_v, in_v = violations(traj)
            else:
                message = f"{message}; {note}"
        gains = bw.gains if bw is not None else None
        n = problem.n_phases
        return (
            SolverResult(
                status=status,
                message=message,
                xs=traj.X,
                us=traj.U,
                k=gains.k if gains else [np.zeros((p.n_knots, p.nu)) for p in problem.phases],
                K=gains.K if gains else [np.zeros((p.n_knots, p.nu, p.nx + 1)) for p in problem.phases],
                duration_gains=gains.KTx if gains else [np.zeros(p.nx) for p in problem.phases],
                durations=traj.T.copy(),
                eq_multipliers=bw.lam_hat.eq if bw else mult.eq,
                ineq_multipliers=bw.lam_hat.ineq if bw else mult.ineq,
                terminal_multipliers=bw.lam_hat.te if bw else mult.te,
                cost=traj.cost(),
                max_eq_violation=eq_v,
                max_ineq_violation=in_v,
                stationarity=float(kkt),
                iterations=it,
                solve_time_s=time.perf_counter() - t0,
                penalty=mu,
                history=history,
                polish_iterations=polish_its,
            )
            if n
            else None
        )
