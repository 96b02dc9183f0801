"""The FT-CDDP policy's feedback gains on the approach, applied through the palm's position servo.

FT-CDDP's backward pass returns, per knot ``k`` of a phase, the locally optimal policy
``δu_k = K_k [δx; δT]`` (Eq. 16: ``K[..., :nx]`` on the state, the last column on the phase's duration
change). :class:`ApproachGains` evaluates it on the palm's x channel in the approach: ``δx`` is the observed
palm x and x velocity minus the nominal (the plan on the tracker's clock, shifted to the object, with the
start offset the tracker blends in), ``δT = 0`` (the tracker keeps the plan's clock). The force correction
``δu`` (the palm wrench of Eq. 3: moment, ``f_x``, ``f_z``) enters through the palm's x servo, whose force is
``k_p (ref − x) + k_v (v_ref − v)``: moving the reference by ``δf_x / k_p`` adds ``δf_x``. The z and tilt
channels are left out: the tracker departs from the plan's z and tilt on purpose (it strikes flat,
skimming; :mod:`expert.policy`), so their deviations are not errors to feed back.

Time: the tracker replays the approach at ``approach_speed`` s (plan time τ = s t), so a velocity in plan
units is the real one ÷ s, and a force in plan time is the real one ÷ s² (same mass, x(t) = X(s t)).
"""

from __future__ import annotations

import numpy as np

from .solver import SolverResult

X, XDOT = 0, 6  # palm x and its velocity in the model's state (Eq. 3: q = palm x, z, γ_r, object x, z, γ_o)
FX = 1  # f_x in the palm wrench u = (moment, f_x, f_z) of the approach (Case I)


class ApproachGains:
    """``δu = K_k [δx; 0]`` of the FT-CDDP solution ``result``'s approach phase (Eq. 16) on the palm's x.

    Args:
        result: a :class:`~expert.solver.SolverResult` (its ``xs[0]``, ``us[0]``, ``K[0]``, ``durations[0]``).
        tau0: plan time of the result's first knot (a receding-horizon re-solve starts later than 0).
    """

    def __init__(self, result: SolverResult, tau0: float = 0.0) -> None:
        self.xs = np.asarray(result.xs[0], float)
        self.K = np.asarray(result.K[0], float)[:, :, [X, XDOT]]
        self.n = self.K.shape[0]
        self.duration = float(result.durations[0])
        self.h = self.duration / self.n
        self.tau0 = float(tau0)
        self.t_knots = self.tau0 + np.linspace(0.0, self.duration, self.n + 1)
        self.reset()

    def reset(self) -> None:
        """New episode: forget the episode's peaks."""
        self.peak_du = 0.0  # largest |δf_x| (N) of the episode, for reports

    def nominal(self, tau: float) -> tuple[float, float]:
        """The solution's palm x and x velocity (plan units) at plan time ``tau`` (linear between knots)."""
        return (
            float(np.interp(tau, self.t_knots, self.xs[:, X])),
            float(np.interp(tau, self.t_knots, self.xs[:, XDOT])),
        )

    def force(self, dx: float, dxdot: float, tau: float, speed: float) -> np.ndarray:
        """The wrench correction (N m, N, N; real time) for the palm x deviation ``dx`` (m) and ``dxdot``
        (m/s, real time) observed at plan time ``tau`` on a clock at ``speed``; zero outside the approach."""
        i = int(np.floor((tau - self.tau0) / self.h + 1e-9))
        if not 0 <= i < self.n:
            return np.zeros(self.K.shape[1])
        du = speed * speed * (self.K[i] @ np.array([dx, dxdot / speed]))
        self.peak_du = max(self.peak_du, abs(float(du[FX])))
        return du
