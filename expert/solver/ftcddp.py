"""FT-CDDP: free-terminal-time, constrained, multi-phase DDP (Section V, Eq. 9-17, Algorithm 1).

Every iteration is one primal-dual Newton step on the multiple-shooting transcription of Eq. (9):
  1. local models of every phase (:func:`.newton.local_models`): exact derivatives, batched over the knots;
  2. the backward pass: per knot the constrained QP of Eq. (14-15) with its dual blocks eliminated,
     value derivatives in time ``V_t, V_tx, V_tt`` (Eq. 16) and the duration step of Eq. (17) at each
     phase start (:class:`.newton.Factorization`), factorised once an iteration in the common case;
  3. the forward pass: the linear rollout of the step (states, controls, durations, costates, the
     multipliers of Eq. 14 and the slacks), tried at full length with second-order corrections;
  4. the globalisation: one Levenberg-Marquardt term on the backward pass, inertia correction and trust
     region at once (:class:`.TrustRegion`), IPOPT's progress test on infeasibility and barrier
     objective (:class:`.Acceptance`), and Mehrotra's probing barrier parameter, safeguarded where the
     factorisation is regularised (:class:`.ProbingBarrier`).
Equality rows keep a small proximal dual regularisation ``delta`` (Eq. 15's ``-mu_E I`` block); inequality
rows ``h + s = 0, s >= 0`` are treated by a primal-dual barrier (its ``-mu_I I`` block becomes ``-S/Z``).
Converged when the iterate is feasible to ``tol_feasibility``, its multipliers certify stationarity and
complementarity to ``tol_stationarity``, and the cost changed by at most ``tol_cost max(1, |J|)``
(Algorithm 1's ``|J_n - J_{n-1}| < eps``, relative).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from . import lq
from .iterate import Iterate, barrier_cost, bound_rows, evaluate, n_ineq, rollout, violations
from .newton import Factorization, PhaseModel, Residuals, Step, local_models
from .problem import Problem
from .result import IterationRecord, SolverResult, SolverStatus
from .strategies import Acceptance, ProbingBarrier, TrustRegion, fraction_to_boundary

KAPPA_SIGMA = 1e10  # IPOPT's safeguard of the inequality multipliers around mu / s
SLACK_PUSH = 1e-2  # the least initial slack (IPOPT's bound_push)


@dataclass
class SolverOptions:
    """What a user sets; the defaults are what :func:`expert.plan.plan` uses."""

    max_iterations: int = 200
    tol_feasibility: float = 1e-6
    tol_stationarity: float = 1e-6
    tol_cost: float = 1e-9  # relative: |J - J_prev| <= tol_cost max(1, |J|)
    hessian: str = "exact"  # "exact" (Newton on the Lagrangian) or "gauss_newton" (cost Hessian only)
    delta: float = 1e-8  # proximal dual regularisation of the equality rows
    barrier: ProbingBarrier = field(default_factory=ProbingBarrier)
    trust_region: TrustRegion = field(default_factory=TrustRegion)
    acceptance: Acceptance = field(default_factory=Acceptance)
    max_corrections: int = 4  # second-order corrections of a rejected step
    compiled: bool = True  # the step's sweeps over all phases in one numba call each (False: per phase)
    verbose: bool = False

    def __post_init__(self) -> None:
        if self.hessian not in ("exact", "gauss_newton"):
            raise ValueError(f"SolverOptions.hessian: 'exact' or 'gauss_newton', got {self.hessian!r}")
        for name in ("tol_cost", "tol_feasibility", "tol_stationarity", "delta"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SolverOptions.{name}: must be > 0, got {getattr(self, name)!r}")
        if int(self.max_iterations) != self.max_iterations or self.max_iterations < 1:
            raise ValueError(f"SolverOptions.max_iterations: a positive integer, got {self.max_iterations!r}")
        if int(self.max_corrections) != self.max_corrections or self.max_corrections < 0:
            raise ValueError(f"SolverOptions.max_corrections: an integer >= 0, got {self.max_corrections!r}")


@dataclass
class KKT:
    """Optimality measures at an iterate."""

    feasibility: float  # max of defects, |g|, |te|, [h]_+, bound violation and |h + s|
    dual: float  # max |dL/du|, |dL/dT| at the costates that zero dL/dx
    complementarity: float  # max |s z|
    theta: float  # the 1-norm of every equality residual (the acceptance test's infeasibility)

    @property
    def stationarity(self) -> float:
        return max(self.dual, self.complementarity)


class FTCDDP:
    """Free-terminal constrained multi-phase DDP.  ``FTCDDP(options).solve(problem, init)``.

    ``callbacks``: functions called with every :class:`IterationRecord` (``verbose=True`` adds one that
    prints the iteration table to stderr).
    """

    def __init__(self, options: SolverOptions | None = None, callbacks: list[Callable] | None = None) -> None:
        self.options = options or SolverOptions()
        self.callbacks = list(callbacks or [])
        lq.warm_up()

    # ------------------------------------------------------------------ the outer loop
    def solve(self, problem: Problem, init=None) -> SolverResult:
        """Solve ``problem`` from ``init`` (see :meth:`_initial`).  A warm start (``init`` a
        :class:`SolverResult`) that ends infeasible or stalled is restarted once from its states and
        controls with fresh duals and slacks (as a cold start would begin), within the same iteration
        budget; the result's message says so."""
        r = self._solve(problem, init, self.options.max_iterations)
        restart = r.status in (SolverStatus.INFEASIBLE, SolverStatus.DIVERGED) and r.iterations > 0
        if not (isinstance(init, SolverResult) and restart and r.iterations < self.options.max_iterations):
            return r
        r2 = self._solve(problem, (init.xs, init.us), self.options.max_iterations - r.iterations)
        return replace(
            r2,
            message=f"warm start {r.status.value} after {r.iterations} iterations ({r.message}); "
            f"restarted from its states and controls: {r2.message}",
            iterations=r.iterations + r2.iterations,
            factorizations=r.factorizations + r2.factorizations,
            solve_time_s=r.solve_time_s + r2.solve_time_s,
            history=r.history + r2.history,
        )

    def _factorize(self, problem, it: Iterate, models, mu: float, rho: float) -> Factorization:
        self._factorizations += 1
        return Factorization(problem, it, models, mu, self.options.delta, rho, self.options.compiled)

    def _solve(self, problem: Problem, init, max_iterations: int) -> SolverResult:
        o, t0 = self.options, time.perf_counter()
        self._factorizations = 0
        exact = o.hessian == "exact"
        self._check_problem(problem, exact)
        it, mu = self._initial(problem, init)
        mu_min = min(o.tol_feasibility, o.tol_stationarity) / 10.0
        # a warm start is near a solution: no trust-region term to begin with
        rho = o.trust_region.rho_min if isinstance(init, SolverResult) else o.trust_region.start()
        inertia = 0.0  # the largest rho of the wrong inertia lately (decaying)
        callbacks = self.callbacks + ([IterationPrinter()] if o.verbose else [])
        history: list[IterationRecord] = []
        status, message, alpha, J_prev = SolverStatus.MAX_ITERATIONS, "", 0.0, None
        for n in range(max_iterations + 1):
            models = local_models(problem, it, exact)
            kkt = self._kkt(problem, it, models)
            history.append(self._record(n, it, mu, kkt, alpha, rho, t0))
            for cb in callbacks:
                cb(history[-1])
            if self._converged(kkt, it.cost, J_prev):
                status, message = SolverStatus.CONVERGED, f"converged in {n} iterations"
                break
            if n == max_iterations:
                message = (
                    f"max_iterations ({n}) reached: feasibility {kkt.feasibility:.1e}, "
                    f"KKT {kkt.stationarity:.1e}"
                )
                break
            found = self._step(problem, it, models, rho, mu_min, kkt)
            if found is None:  # no step lowers the infeasibility or the barrier objective
                infeasible = kkt.feasibility > o.tol_feasibility
                status = SolverStatus.INFEASIBLE if infeasible else SolverStatus.DIVERGED
                message = (
                    f"{'infeasible: the violation ' if infeasible else 'stalled: '}{kkt.feasibility:.1e} "
                    f"{'cannot be reduced' if infeasible else 'feasible, but'}: no acceptable step up to the "
                    f"largest trust-region term ({o.trust_region.rho_max:.0e}); KKT {kkt.stationarity:.1e}"
                )
                break
            J_prev = it.cost
            it, alpha, rho, mu, failed = found
            inertia, rho = o.trust_region.next_start(rho, inertia, failed)
        return self._result(problem, it, mu, models, rho, status, message, history, t0)

    # ------------------------------------------------------------------ named steps
    def _converged(self, kkt: KKT, J: float, J_prev: float | None) -> bool:
        o = self.options
        return (
            J_prev is not None
            and abs(J - J_prev) <= o.tol_cost * max(1.0, abs(J))
            and kkt.feasibility <= o.tol_feasibility
            and kkt.stationarity <= o.tol_stationarity
        )

    def _step(self, problem, it: Iterate, models, rho: float, mu_min: float, kkt: KKT):
        """A step accepted by the progress test: ``(iterate, alpha, rho for the next iteration, mu, failed)``
        with ``failed`` the largest rho of the wrong inertia in this iteration (0: none); None past the
        largest regularisation.

        One factorisation serves the iteration: the KKT matrix does not depend on ``mu`` (only the
        right-hand side does), so the barrier probe's affine step (``mu = 0``) and the step itself are two
        solves of the factorisation at ``rho``. ``rho`` is at once the inertia correction (IPOPT's
        ``delta_w``) and the trust region: it starts from the last iteration's (divided by ``decrease``
        after a full step), and grows by ``increase`` on wrong inertia or a rejected step, the only cases
        that factorise again."""
        o = self.options
        tr = o.trust_region
        theta0 = theta = kkt.theta
        mu, failed = None, 0.0
        while rho <= tr.rho_max:
            fact = self._factorize(problem, it, models, 0.0, rho)
            if not fact.ok:
                failed = max(failed, rho)
                rho = tr.grow(rho)
                continue
            if mu is None:
                mu = self._probe(it, fact, mu_min, kkt)
            fact.mu = mu
            step = fact.step()
            tau = o.barrier.tau(mu)
            a_p = fraction_to_boundary(it.s + it.sT, step.ds + step.dsT, tau)
            a_z = fraction_to_boundary(it.z + it.zT, step.dz + step.dzT, tau)
            phi = barrier_cost(it, mu)
            dphi = step.slope_cost - mu * float(
                sum(np.sum(d / s) for d, s in zip(step.ds + step.dsT, it.s + it.sT, strict=True))
            )
            trial = self._trial(problem, it, step, a_p, a_z, mu)
            if trial is not None and o.acceptance.accepts(trial[0], trial[1], theta, phi, dphi, a_p, theta0):
                return trial[2], a_p, tr.after(rho, a_p > 0.5), mu, failed
            if trial is not None and trial[0] >= theta:
                for cand in self._corrections(problem, it, fact, a_p, trial[2], tau):
                    if o.acceptance.accepts(cand[0], cand[1], theta, phi, dphi, a_p, theta0):
                        return cand[2], a_p, tr.after(rho, a_p > 0.5), mu, failed
            rho = tr.grow(rho)
        return None

    def _probe(self, it: Iterate, fact: Factorization, mu_min: float, kkt: KKT) -> float:
        """The barrier parameter from the affine-scaling step (``mu = 0``) of the iteration's factorisation
        and the iterate's KKT error (:class:`.ProbingBarrier`)."""
        fact.mu = 0.0
        aff = fact.step()
        o = self.options
        return o.barrier.choose(
            it.s + it.sT, it.z + it.zT, aff.ds + aff.dsT, aff.dz + aff.dzT, mu_min, rho=fact.rho,
            error=max(kkt.dual, kkt.feasibility), infeasible=kkt.feasibility > o.tol_feasibility,
        )  # fmt: skip

    def _corrections(
        self, problem, it: Iterate, fact: Factorization, alpha: float, first: Iterate, tau: float
    ):
        """Second-order corrections of a rejected step (IPOPT's A-5.7): steps of the same factorisation that
        remove ``c_soc = alpha c(w) + c(w + alpha dw)``, accumulated up to ``max_corrections`` times while
        the infeasibility keeps falling by 1 %."""
        c_soc = Residuals.of(problem, it).combine(alpha, Residuals.of(problem, first))
        theta_old = violations(problem, first).theta
        for _ in range(self.options.max_corrections):
            st = fact.step(c_soc)
            a = fraction_to_boundary(it.s + it.sT, st.ds + st.dsT, tau)
            cand = self._trial(
                problem, it, st, a, fraction_to_boundary(it.z + it.zT, st.dz + st.dzT, tau), fact.mu
            )
            if cand is None:
                return
            yield cand
            if cand[0] > 0.99 * theta_old:
                return
            c_soc, theta_old = c_soc.combine(a, Residuals.of(problem, cand[2])), cand[0]

    def _trial(self, problem, it: Iterate, st: Step, a: float, a_z: float, mu: float):
        """``(theta, phi_mu, iterate)`` at primal step ``a`` and dual step ``a_z``; None if not finite."""
        T = it.T + a * st.dT
        X = [x + a * d for x, d in zip(it.X, st.dX, strict=True)]
        U = [u + a * d for u, d in zip(it.U, st.dU, strict=True)]
        values = evaluate(problem, X, U, T)
        if values is None:
            return None
        s = [x + a * d for x, d in zip(it.s, st.ds, strict=True)]
        sT = [x + a * d for x, d in zip(it.sT, st.dsT, strict=True)]
        trial = Iterate(
            X,
            U,
            T,
            s,
            [p + a * (q - p) for p, q in zip(it.pi, st.pi, strict=True)],
            [v + a * d for v, d in zip(it.lam, st.dlam, strict=True)],
            [_dual_trial(zi, dz, a_z, si, mu) for zi, dz, si in zip(it.z, st.dz, s, strict=True)],
            [v + a * d for v, d in zip(it.lam_te, st.dlam_te, strict=True)],
            sT,
            [_dual_trial(zi, dz, a_z, si, mu) for zi, dz, si in zip(it.zT, st.dzT, sT, strict=True)],
            values,
        )
        return violations(problem, trial).theta, barrier_cost(trial, mu), trial

    def _kkt(self, problem: Problem, it: Iterate, models: list[PhaseModel]) -> KKT:
        v = violations(problem, it)
        dual = _stationarity(problem, it, models)
        compl = max(
            float(np.abs(s * z).max(initial=0.0)) for s, z in zip(it.s + it.sT, it.z + it.zT, strict=True)
        )
        return KKT(max(v.feasibility, v.slack), dual, compl, v.theta)

    def _record(self, n, it, mu, kkt: KKT, alpha, rho, t0) -> IterationRecord:
        return IterationRecord(
            iteration=n,
            cost=it.cost,
            merit=barrier_cost(it, mu),
            feasibility=kkt.feasibility,
            stationarity=kkt.stationarity,
            step=alpha,
            penalty=mu,
            regularization=rho,
            second_order=self.options.hessian == "exact",
            durations=it.T.copy(),
            time_s=time.perf_counter() - t0,
            gap=max(float(np.abs(v.start - x[0]).max()) for v, x in zip(it.values, it.X, strict=True)),
            factorizations=self._factorizations,
        )

    # ------------------------------------------------------------------ start and end
    def initial_iterate(self, problem: Problem, init=None) -> Iterate:
        """The iterate :meth:`solve` starts from (see :meth:`_initial`): its ``X``, ``U``, ``T``."""
        return self._initial(problem, init)[0]

    def _check_problem(self, problem: Problem, exact: bool) -> None:
        for i, r in enumerate(problem.resets):
            if r is not None and exact and not r.has_hessian:
                raise ValueError(
                    f"Problem.resets[{i}] ('{r.name}'): hess is required for the exact Hessian; "
                    "pass hess= or "
                    "use SolverOptions(hessian='gauss_newton')"
                )

    def _initial(self, problem: Problem, init) -> tuple[Iterate, float]:
        """The first iterate from ``init``: None (zero controls, rolled out), ``(X, U)`` (``X`` None: U
        rolled out; else the states are the iterate, defects and all) or a :class:`SolverResult` (primal,
        duals and slacks: a warm start)."""
        phases = problem.phases
        T = problem.durations()
        pi = [np.zeros((p.n_knots + 1, p.nx)) for p in phases]
        lam = [np.zeros((p.n_knots, p.model.ng)) for p in phases]
        z = [np.ones((p.n_knots, n_ineq(p))) for p in phases]
        lam_te = [np.zeros(p.model.nte) for p in phases]
        zT = [np.ones(2) if p.free else np.zeros(0) for p in phases]
        s, X, mu = None, None, 0.1
        if init is None:
            U = [np.clip(np.zeros((p.n_knots, p.nu)), p.u_lb, p.u_ub) for p in phases]
        elif isinstance(init, SolverResult):
            U, X, T, s, mu = self._warm(init, problem, lam, z, lam_te, pi, zT)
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
                X = [
                    _check_array(x, (p.n_knots + 1, p.nx), f"init X[{i}]")
                    for i, (x, p) in enumerate(zip(Xg, phases, strict=True))
                ]
        if X is None:
            X = rollout(problem, U, T)
        values = evaluate(problem, X, U, T)
        if values is None:
            raise ValueError("init: the initial iterate is not finite (NaN/inf states, costs or constraints)")
        # slacks consistent with the rows (h + s = 0 where h < 0), at least the warm start's own (s z = mu
        # with its multipliers: a slack raised to mu where the optimum left it at 1e-12 would break that
        # by 1e5) or the cold start's push away from the bound
        if s is None:
            floor = SLACK_PUSH
            s = [np.maximum(-v.cI, floor) for v in values]
        else:
            floor = mu
            s = [np.maximum(-v.cI, np.where(sw > 0.0, sw, mu)) for v, sw in zip(values, s, strict=True)]
        sT = [np.maximum(-v.cT, floor * (p.t_max - p.t_min)) for v, p in zip(values, phases, strict=True)]
        z = [_safeguard(zi, si, mu) for zi, si in zip(z, s, strict=True)]
        zT = [_safeguard(zi, si, mu) for zi, si in zip(zT, sT, strict=True)]
        return Iterate(X, U, T, s, pi, lam, z, lam_te, sT, zT, values), mu

    @staticmethod
    def _warm(init: SolverResult, problem: Problem, lam, z, lam_te, pi, zT):
        """Primal, duals and slacks of a previous result (checked against the problem's shapes)."""
        phases = problem.phases
        if len(init.us) != len(phases):
            raise ValueError(f"init.us: result has {len(init.us)} phases, problem has {len(phases)}")
        U = [_check_array(init.us[i], (p.n_knots, p.nu), f"init.us[{i}]") for i, p in enumerate(phases)]
        X = [_check_array(init.xs[i], (p.n_knots + 1, p.nx), f"init.xs[{i}]") for i, p in enumerate(phases)]
        d = _check_array(init.durations, (len(phases),), "init.durations")
        T = np.array(
            [
                min(max(float(t), p.t_min), p.t_max) if p.free else p.duration
                for t, p in zip(d, phases, strict=True)
            ]
        )
        s = None
        for i, p in enumerate(phases):
            N, nh = p.n_knots, p.model.nh
            lam[i] = _check_array(init.eq_multipliers[i], (N, p.model.ng), f"init.eq_multipliers[{i}]")
            z[i][:, :nh] = _check_array(init.ineq_multipliers[i], (N, nh), f"init.ineq_multipliers[{i}]")
            if init.bound_multipliers:
                z[i][:, nh:] = _check_array(
                    init.bound_multipliers[i], (N, p.nb), f"init.bound_multipliers[{i}]"
                )
            lam_te[i] = _check_array(
                init.terminal_multipliers[i], (p.model.nte,), f"init.terminal_multipliers[{i}]"
            )
            if init.costates:
                pi[i] = _check_array(init.costates[i], (N + 1, p.nx), f"init.costates[{i}]")
            if init.duration_multipliers and p.free:
                zT[i] = _check_array(init.duration_multipliers[i], (2,), f"init.duration_multipliers[{i}]")
        if init.slacks:
            s = [
                _check_array(init.slacks[i], (p.n_knots, n_ineq(p)), f"init.slacks[{i}]")
                for i, p in enumerate(phases)
            ]
        return U, X, T, s, max(float(init.penalty), 1e-9)

    def _result(self, problem, it, mu, models, rho, status, message, history, t0) -> SolverResult:
        fact, r = self._factorize(problem, it, models, mu, 0.0), 0.0
        while (
            not fact.ok and r < self.options.trust_region.rho_max
        ):  # the gains of the least regularised step
            r = self.options.trust_region.grow(r)
            fact = self._factorize(problem, it, models, mu, r)
        step = fact.step() if fact.ok else None
        if status == SolverStatus.CONVERGED:
            it = self._snap_durations(problem, it)
        v = violations(problem, it)
        P = problem.phases
        return SolverResult(
            status=status,
            message=message,
            xs=[x.copy() for x in it.X],
            us=[u.copy() for u in it.U],
            k=step.k if step else [np.zeros((p.n_knots, p.nu)) for p in P],
            K=step.K if step else [np.zeros((p.n_knots, p.nu, p.nx + 1)) for p in P],
            durations=it.T.copy(),
            eq_multipliers=[lam.copy() for lam in it.lam],
            ineq_multipliers=[z[:, : p.model.nh].copy() for z, p in zip(it.z, P, strict=True)],
            terminal_multipliers=[v_.copy() for v_ in it.lam_te],
            cost=it.cost,
            max_eq_violation=max(v.eq, v.defect),
            max_ineq_violation=v.ineq,
            stationarity=history[-1].stationarity,
            iterations=len(history) - 1,
            solve_time_s=time.perf_counter() - t0,
            penalty=mu,
            history=history,
            duration_gains=step.KT if step else [np.zeros(p.nx) for p in P],
            bound_multipliers=[z[:, p.model.nh :].copy() for z, p in zip(it.z, P, strict=True)],
            costates=[p.copy() for p in it.pi],
            slacks=[s.copy() for s in it.s],
            duration_slacks=[s.copy() for s in it.sT],
            duration_multipliers=[z.copy() for z in it.zT],
            factorizations=self._factorizations,
        )

    def _snap_durations(self, problem: Problem, it: Iterate) -> Iterate:
        """A converged duration within ``tol_feasibility`` of a bound is put on it: the barrier leaves it
        ``mu / z`` inside; the bound is active (Algorithm 1 clamps ``t_N`` to ``[t_min, t_max]``)."""
        T = it.T.copy()
        for i, p in enumerate(problem.phases):
            if p.free and it.sT[i].size:
                if it.sT[i][0] <= self.options.tol_feasibility:
                    T[i] = p.t_max
                elif it.sT[i][1] <= self.options.tol_feasibility:
                    T[i] = p.t_min
        if np.array_equal(T, it.T):
            return it
        values = evaluate(problem, it.X, it.U, T)
        if values is None:
            return it
        return replace(it, T=T, values=values)


def _check_array(a, shape: tuple[int, ...], field_: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{field_}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field_}: contains NaN or inf")
    return arr


def _dual_trial(z: np.ndarray, dz: np.ndarray, a: float, s: np.ndarray, mu: float) -> np.ndarray:
    """``_safeguard(z + a dz, s, mu)`` in one kernel call."""
    out = np.empty_like(z)
    if z.size:
        n = len(z)
        z2, dz2, s2 = z.reshape(n, -1), dz.reshape(n, -1), s.reshape(n, -1)
        lq.dual_trial(z2, dz2, a, s2, mu, KAPPA_SIGMA, out.reshape(n, -1))
    return out


def _safeguard(z: np.ndarray, s: np.ndarray, mu: float) -> np.ndarray:
    """IPOPT's bound on the inequality multipliers: ``z`` within a factor ``KAPPA_SIGMA`` of ``mu / s``."""
    return np.clip(z, mu / (KAPPA_SIGMA * s), KAPPA_SIGMA * mu / s)


def _stationarity(problem: Problem, it: Iterate, models: list[PhaseModel]) -> float:
    """``max(|dL/du|, |dL/dT|)`` of the Lagrangian at the iterate's multipliers and the costates of the
    adjoint sweep (which zero ``dL/dx``)."""
    dual = 0.0
    pi0 = None
    for i in range(problem.n_phases - 1, -1, -1):
        ph, pm = problem.phases[i], models[i]
        nx, s = ph.nx, 1.0 / ph.n_knots
        td = pm.td
        piN = td.lfy[:nx] + td.tey[:, :nx].T @ it.lam_te[i]
        if pi0 is not None:
            piN = piN + pm.J.T @ pi0
        ub, lb = bound_rows(ph)
        _, cz = pm.d.rows()
        lam = np.concatenate([it.lam[i], it.z[i]], axis=1)
        pi0, gu, gT = lq.adjoint(pm.d.fz, pm.d.lz, cz, lam, ub, lb, s, piN)
        if ph.free:
            gT += s * (td.lfy[nx] + td.tey[:, nx] @ it.lam_te[i]) + it.zT[i][0] - it.zT[i][1]
            dual = max(dual, abs(gT))
        dual = max(dual, gu)
    return dual


class IterationPrinter:
    """Prints the iteration table to a stream (stderr), ProxDDP-style."""

    HEAD = f"{'it':>4} {'cost':>14} {'phi_mu':>14} {'feas':>8} {'KKT':>8} {'alpha':>7} {'mu':>7} {'rho':>7}"

    def __init__(self, stream=None) -> None:
        self.stream = stream or sys.stderr

    def __call__(self, r: IterationRecord) -> None:
        if r.iteration % 25 == 0:
            print(self.HEAD, file=self.stream)
        print(
            f"{r.iteration:4d} {r.cost:14.8g} {r.merit:14.8g} {r.feasibility:8.1e} {r.stationarity:8.1e} "
            f"{r.step:7.3g} {r.penalty:7.1e} {r.regularization:7.1e}",
            file=self.stream,
        )


__all__ = ["FTCDDP", "SolverOptions", "IterationPrinter"]
