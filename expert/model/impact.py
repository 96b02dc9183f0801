"""Colliding (Section IV-A, Eq. 3–4): an impact map between the approach and the rolling phase.

The palm is driven by the manipulator (``m_r, σ_r → ∞``), so its velocity does not jump. The object
receives the exchanged momentum ``ρ`` at the struck point ``C_o`` (the palm's leading top edge ``C_r``
touches the object's +x face there). The change of the contact velocity is ``Δv = W ρ`` (Eq. 3) with
the inverse inertia matrix ``W = E/m_o + (r_o^⊥ r_o^⊥ᵀ)/σ_o`` and the object's spatial velocity jumps by
``M ρ`` with ``M = [1/m_o; r_o×/σ_o]`` (Eq. 4).

We take the impact as *plastic* (the struck point leaves with the palm's velocity, no restitution, as
the MuJoCo scene with its soft, damped contacts behaves) and *sticking* if the impulse lies inside the
friction cone ``|ρ_t| ≤ μ ρ_n``; otherwise it slides with ``ρ_t = ±μ ρ_n`` and only the normal
velocity is matched. Everything is a casadi expression of the pre-impact state (``if_else`` selects
the sticking or sliding branch), so the reset map has exact derivatives.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import spatial as sp
from .dynamics import G_O, NQ, X_O, Z_O, TwoBody


def impulse(body: TwoBody, x):
    """``(ρ, r_o, sticking)``: the exchanged momentum (world frame, on the object), the lever ``C_o − B_o``
    and a 0/1 flag, for the pre-impact state ``x``."""
    q, v = x[:NQ], x[NQ:]
    m, sig, mu = body.obj.mass, body.obj.inertia, body.obj.friction
    ox, oz = sp.rotate(q[G_O], body.object_contact_local)
    vr = body.palm_point_velocity(q, v, body.palm_contact_local)
    vo = body.object_point_velocity(q, v, body.object_contact_local)
    dvx, dvz = vr[0] - vo[0], vr[1] - vo[1]
    # W (Eq. 3): Δv = W ρ,  W = E/m + r⊥ r⊥ᵀ/σ  with r⊥ = (−r_z, r_x)
    px, pz = -oz, ox
    w11, w12, w22 = 1 / m + px * px / sig, px * pz / sig, 1 / m + pz * pz / sig
    det = w11 * w22 - w12 * w12
    rho_x = (w22 * dvx - w12 * dvz) / det
    rho_z = (-w12 * dvx + w11 * dvz) / det
    # contact frame: n = inward normal of the struck face (object body +z), t = object body +x
    nx_, nz_ = sp.rotate(q[G_O], (0.0, 1.0))
    tx_, tz_ = sp.rotate(q[G_O], (1.0, 0.0))
    rn = rho_x * nx_ + rho_z * nz_
    rt = rho_x * tx_ + rho_z * tz_
    # sliding branch: ρ = ρ_n (n + s μ t) with s = sign of the sticking ρ_t; match the normal velocity
    s = ca.sign(rt) if sp._is_ca(rt) else np.sign(rt)
    dx, dz = nx_ + s * mu * tx_, nz_ + s * mu * tz_
    wdx, wdz = w11 * dx + w12 * dz, w12 * dx + w22 * dz
    dvn = dvx * nx_ + dvz * nz_
    rn_slide = dvn / (nx_ * wdx + nz_ * wdz)
    stick = ca.fabs(rt) <= mu * rn if sp._is_ca(rt) else float(abs(rt) <= mu * rn)
    if sp._is_ca(rt):
        rho_x = ca.if_else(stick, rho_x, rn_slide * dx)
        rho_z = ca.if_else(stick, rho_z, rn_slide * dz)
    elif not stick:
        rho_x, rho_z = rn_slide * dx, rn_slide * dz
    return (rho_x, rho_z), (ox, oz), stick


def impact_map(body: TwoBody, x):
    """``x⁺ = Δ(x⁻)`` (Eq. 4): positions and palm velocity unchanged, ``v̂_o⁺ = v̂_o⁻ + M ρ``."""
    (rx, rz), (ox, oz), _ = impulse(body, x)
    m, sig = body.obj.mass, body.obj.inertia
    dw = sp.cross2((ox, oz), (rx, rz)) / sig
    if sp._is_ca(x):
        return ca.vertcat(x[: NQ + X_O], x[NQ + X_O] + rx / m, x[NQ + Z_O] + rz / m, x[NQ + G_O] + dw)
    x = np.asarray(x, float).copy()
    x[NQ + X_O] += rx / m
    x[NQ + Z_O] += rz / m
    x[NQ + G_O] += dw
    return x


def impact_casadi_function(body: TwoBody) -> ca.Function:
    x = ca.SX.sym("x", 2 * NQ)
    (rx, rz), _, stick = impulse(body, x)
    return ca.Function(
        "impact", [x], [impact_map(body, x), ca.vertcat(rx, rz), stick], ["x"], ["x_plus", "rho", "stick"]
    )
