"""Small strategy objects of FT-CDDP (the variants a user may swap, as in Crocoddyl's and Aligator's
solvers): the barrier parameter, the trust region and the step acceptance.  The barrier and acceptance
rules and constants are IPOPT's (Wachter & Biegler 2006, Sections 2.1-2.3, 3.1; Nocedal, Wachter & Waltz
2009 for the probing barrier)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import lq


@dataclass
class ProbingBarrier:
    """Mehrotra's probing rule for the barrier parameter, safeguarded where the probe is not to be trusted.

    The probe: with the affine-scaling step (``mu = 0``) and its largest steps to the boundary,
    ``mu_p = (mu_aff / mu_avg)^3 mu_avg`` where ``mu_avg = s.z / m`` and ``mu_aff`` the same after the
    affine step.  The step's factorisation carries the trust region's ``rho``; a large ``rho`` shortens
    the affine step and drives ``mu_aff``, and with it ``mu_p``, to zero whatever the iterate.  So from a
    factorisation regularised by more than ``trusted_rho``, ``mu`` is kept
    * at least ``min(mu_avg, E / kkt_ratio)``, ``E`` the KKT error (feasibility, dual residual): the barrier
      problem is not made much easier to satisfy than the iterate is close to optimal (IPOPT's monotone
      rule ``E_mu <= kappa_eps mu``, with a loose ``kappa_eps``);
    * while the iterate is infeasible, at least LOQO's centring value ``sigma mu_avg``, ``sigma = 0.1
      min(0.05 (1 - xi) / xi, 2)^3`` with ``xi = min(s z) / mu_avg`` (Vanderbei & Shanno 1999).
    Clipped to ``[mu_min, mu_max]``."""

    mu_max: float = 1e5
    tau_min: float = 0.99
    trusted_rho: float = 1e-4
    kkt_ratio: float = 1e5

    def choose(
        self, s: list[np.ndarray], z: list[np.ndarray], ds, dz, mu_min: float, rho: float = 0.0,
        error: float = 0.0, infeasible: bool = False,
    ) -> float:  # fmt: skip
        m = sum(x.size for x in s)
        if m == 0:
            return mu_min
        sz = np.concatenate([(a * b).ravel() for a, b in zip(s, z, strict=True)])
        mu_avg = float(sz.sum()) / m
        a_p = fraction_to_boundary(s, ds, 1.0)
        a_d = fraction_to_boundary(z, dz, 1.0)
        mu_aff = (
            sum(
                float(np.dot((a + a_p * da).ravel(), (b + a_d * db).ravel()))
                for a, b, da, db in zip(s, z, ds, dz, strict=True)
            )
            / m
        )
        mu = (mu_aff / mu_avg) ** 3 * mu_avg
        if rho > self.trusted_rho:
            mu = max(mu, min(mu_avg, error / self.kkt_ratio))
            if infeasible:
                xi = float(sz.min()) / mu_avg
                spread = 0.05 * (1.0 - xi) / xi if xi > 0.0 else 2.0  # xi = 0: s z underflowed somewhere
                mu = max(mu, 0.1 * min(spread, 2.0) ** 3 * mu_avg)
        return float(np.clip(mu, mu_min, self.mu_max))

    def tau(self, mu: float) -> float:
        """Fraction-to-the-boundary parameter."""
        return max(self.tau_min, 1.0 - mu)


def fraction_to_boundary(v: list[np.ndarray], dv: list[np.ndarray], tau: float) -> float:
    """The largest ``alpha <= 1`` with ``v + alpha dv >= (1 - tau) v``."""
    a = 1.0
    for x, d in zip(v, dv, strict=True):
        if x.size:
            a = lq.fraction_to_boundary(x.reshape(len(x), -1), d.reshape(len(x), -1), tau, a)
    return a


@dataclass
class TrustRegion:
    """Levenberg-Marquardt regularisation ``rho I`` on every ``Q_xx``, ``Q_uu`` and ``V_TT``: at once the
    inertia correction (IPOPT's ``delta_w``) and the trust region of the step.  A step is tried at its
    full length; of the wrong inertia or rejected, ``rho`` grows by ``increase``; accepted at (nearly)
    full length, it shrinks by ``decrease`` for the next iteration, but not below ``inertia_margin``
    times the largest ``rho`` of the wrong inertia lately (which decays by ``inertia_decay`` per
    iteration): the factorisation is then right the first time in the common case."""

    rho0: float = 1e-6
    rho_min: float = 1e-10
    rho_max: float = 1e12
    increase: float = 8.0
    decrease: float = 3.0
    inertia_margin: float = 1.2
    inertia_decay: float = 0.5

    def start(self) -> float:
        return self.rho0

    def grow(self, rho: float) -> float:
        return max(rho * self.increase, 1e-8)

    def after(self, rho: float, full: bool) -> float:
        return max(rho / self.decrease, self.rho_min) if full else rho

    def next_start(self, rho: float, inertia: float, failed: float) -> tuple[float, float]:
        """``(inertia, rho)`` for the next iteration from this one's ``rho`` (after :meth:`after`), the
        remembered ``inertia`` and the largest ``rho`` that ``failed`` the inertia test in it (0: none)."""
        inertia = max(inertia * self.inertia_decay, failed)
        return inertia, max(rho, self.inertia_margin * inertia)


@dataclass
class Acceptance:
    """IPOPT's sufficient-progress test of a trial ``(theta, phi)`` against the iterate's: a step that
    lowers the infeasibility ``theta`` or the barrier objective ``phi`` enough, or (the switching
    condition: an iterate nearly feasible and a step of descent) an Armijo decrease of ``phi``."""

    gamma_theta: float = 1e-5
    gamma_phi: float = 1e-8
    delta: float = 1.0
    s_theta: float = 1.1
    s_phi: float = 2.3
    eta_phi: float = 1e-8
    theta_max_factor: float = 1e4
    theta_min_factor: float = 1e-4

    def accepts(
        self, th: float, ph: float, theta: float, phi: float, dphi: float, alpha: float, theta0: float
    ) -> bool:
        if th > self.theta_max_factor * max(1.0, theta0):
            return False
        noise = 10.0 * np.finfo(float).eps * max(1.0, abs(phi))  # a change below round-off is no change
        switching = dphi < 0.0 and alpha * (-dphi) ** self.s_phi > self.delta * theta**self.s_theta
        armijo = ph <= phi + self.eta_phi * alpha * dphi + noise
        if switching and theta <= self.theta_min_factor * max(1.0, theta0):
            return armijo
        return th <= (1.0 - self.gamma_theta) * theta or ph <= phi - self.gamma_phi * theta + noise
