"""Linkage and contact constraints of Section IV (Eq. 5–8) and the non-penetration of the bodies.

Contacts between palm and object use the object's struck face: its inward normal ``n`` (object body
+z, pointing from the palm into the object) and tangent ``t`` (object body +x, along the face). A
contact force is given by its components ``f_C = (f_n, f_t)`` in that frame ("described with respect
to the object frame", Eq. 8).

* **Motion linkage (Eq. 5).** Rolling (Case II, ``N_c`` = 1 point in the plane, the paper's two points
  along the palm's edge): ``C_r = C_o``. Catching/grasping (Case III, the face lying on the palm,
  the paper's four points are the face's two end corners in the plane): ``C_{r,1} = C_{o,1}`` and the
  normal gap at the second corner is zero. (Requiring ``C_{r,2} = C_{o,2}`` in both components as well
  would repeat a constraint, the distance between two points of a rigid body, and break the
  constraint qualification the solvers rely on.) The linkage is imposed at position level on the
  *next* knot, ``(C_r − C_o)(q_{n+1}) / Δt = 0``, so it is a mixed state-control constraint of knot n
  that does not drift; velocity and acceleration linkage follow from it.
* **Force linkage (Eq. 7).** ``f̂_o = G f_C``: the object's wrench (moment about ``B_o``) is the sum of
  the contact forces at their points.
* **Friction cone with normal-force bounds (Eq. 8).** Per contact, ``N_iᵀ f_{C,i} ≤ b_i``:
  ``f_t − μ f_n ≤ 0``, ``−f_t − μ f_n ≤ 0``, ``f^L − f_n ≤ 0``, ``f_n − f^R ≤ 0``.
* **Non-penetration.** The palm's bottom corners and the object's corners stay above the table; while
  rolling the object's face stays on the palm's side of its top surface and in front of its leading face:
  ``0 ≤ γ_o − γ_r ≤ π/2 + margin``. In flight the palm's edge ``C_r`` also stays outside the face's line.
* **Landing guard (flight).** The flight ends with the struck point on the palm's edge, the two moving
  together, ``C_r = C_o``, ``ṙ_{C_r} = ṙ_{C_o}``, and the face flat on the palm turning with it,
  ``γ_o = γ_r``, ``γ̇_o = γ̇_r`` (the state Case III starts from); the landing and touchdown funnels bound
  the relative spin and closing speed on the way there.
"""

from __future__ import annotations

import math

import casadi as ca

from . import spatial as sp
from .dynamics import G_O, G_R, TwoBody

NORMAL_FORCE_MIN = 0.1
"""``f^L`` of Eq. 8 (N): the contact stays loaded (a zero-force "contact" would be free flight with the
palm merely following the object)."""
NORMAL_FORCE_MAX = 40.0
"""``f^R`` of Eq. 8 (N): what the palm may press on the object with."""
ROLL_ANGLE_MARGIN = 0.05
"""Slack on the upper relative-angle bound (rad): the palm may meet the object tilted back a little."""


def contact_frame(q):
    """``(n, t)`` of the object's struck face in world coordinates."""
    return sp.rotate(q[G_O], (0.0, 1.0)), sp.rotate(q[G_O], (1.0, 0.0))


def contact_force_world(q, fc):
    n, t = contact_frame(q)
    return (fc[0] * n[0] + fc[1] * t[0], fc[0] * n[1] + fc[1] * t[1])


def grasp_map_wrench(body: TwoBody, q, contacts):
    """Eq. 7, ``G f_C``: wrench on the object (moment about ``B_o``, world axes) of contact forces
    ``contacts = [(local_point_on_object, (f_n, f_t)), ...]``."""
    n_tot, fx_tot, fz_tot = 0.0, 0.0, 0.0
    for local, fc in contacts:
        r = sp.rotate(q[G_O], local)
        f = contact_force_world(q, fc)
        n_tot = n_tot + sp.cross2(r, f)
        fx_tot = fx_tot + f[0]
        fz_tot = fz_tot + f[1]
    return [n_tot, fx_tot, fz_tot]


def force_linkage(body: TwoBody, q, f_o, contacts):
    """Eq. 7 residual ``f̂_o − G f_C`` (3 entries)."""
    w = grasp_map_wrench(body, q, contacts)
    return ca.vertcat(*[f_o[i] - w[i] for i in range(3)])


def motion_linkage_roll(body: TwoBody, q):
    """Eq. 5 for rolling: ``C_r − C_o`` (2 entries, metres)."""
    cr = body.palm_point(q, body.palm_contact_local)
    co = body.object_point(q, body.object_contact_local)
    return ca.vertcat(cr[0] - co[0], cr[1] - co[1])


def second_corner_palm_local(body: TwoBody):
    """Where the face's far corner lies on the palm's top surface when the face is flat on it."""
    d = body.obj.length - body.contact_height
    return (d, body.palm.thickness)


def motion_linkage_stick(body: TwoBody, q):
    """Eq. 5 for sticking face contact: ``C_{r,1} − C_{o,1}`` (2) and the normal gap at corner 2 (1)."""
    c1 = motion_linkage_roll(body, q)
    cr2 = body.palm_point(q, second_corner_palm_local(body))
    co2 = body.object_point(q, body.object_far_corner_local)
    nr = sp.rotate(q[G_R], (0.0, 1.0))  # palm top normal
    gap = (co2[0] - cr2[0]) * nr[0] + (co2[1] - cr2[1]) * nr[1]
    return ca.vertcat(c1, gap)


def friction_cone(fc, mu, f_lo=NORMAL_FORCE_MIN, f_hi=NORMAL_FORCE_MAX):
    """Eq. 8 for one planar contact, ``N_iᵀ f_{C,i} − b_i ≤ 0`` (4 entries)."""
    fn, ft = fc[0], fc[1]
    return ca.vertcat(ft - mu * fn, -ft - mu * fn, f_lo - fn, fn - f_hi)


PALM_REAR_CLEARANCE = 0.003
"""Height (m) the palm's rear bottom corner keeps above the table: the servos track to 1–3 mm, and a
plan that grazes the table with zero margin scrapes it in simulation (measured)."""


def palm_above_table(
    body: TwoBody, q, rear_clearance: float = PALM_REAR_CLEARANCE, front_clearance: float = 0.0
):
    """``−z + front_clearance ≤ 0`` for the palm's leading bottom corner, ``−z + rear_clearance ≤ 0`` for its
    rear one."""
    (front, rear) = body.palm_bottom_corners_local
    return ca.vertcat(
        -body.palm_point(q, front)[1] + front_clearance, -body.palm_point(q, rear)[1] + rear_clearance
    )


def object_above_table(body: TwoBody, q, clearance: float = 0.0):
    """``−z + clearance ≤ 0`` for the object's four corners."""
    return ca.vertcat(*[-body.object_point(q, p)[1] + clearance for p in body.object_corners_local])


def palm_edge_outside_face(body: TwoBody, q, gap: float = 0.0, opening: float = 0.05, closing: float = 0.3):
    """``(P − C_o) · n + g ≤ 0`` for both ends ``P`` of the palm's front face (its edge ``C_r`` and its
    leading bottom corner): the palm on the outer side of the struck face's line (``n`` the face's inward
    normal), at least ``g = gap · tanh((π/2 − γ_o)/opening) · tanh(φ/closing)`` from it.

    The margin opens as the struck object turns away from upright and closes as the face comes down onto
    the palm (``φ = γ_o − γ_r`` → 0 at the landing guard)."""
    co = body.object_point(q, body.object_contact_local)
    n, _ = contact_frame(q)
    g = gap * ca.tanh((math.pi / 2 - q[G_O]) / opening) * ca.tanh((q[G_O] - q[G_R]) / closing) if gap else 0.0
    rows = []
    for local in (body.palm_contact_local, body.palm_bottom_corners_local[0]):  # the palm's front face's ends
        p = body.palm_point(q, local)
        rows.append((p[0] - co[0]) * n[0] + (p[1] - co[1]) * n[1] + g)
    return ca.vertcat(*rows)


def landing_funnel(q, v, spin0: float, slope: float, curvature: float = 0.0):
    """``|γ̇_o − γ̇_r| ≤ spin0 + slope · φ + curvature · φ²`` (2 entries): the relative spin shrinks with the
    relative angle ``φ = γ_o − γ_r`` as the face comes down onto the palm, so it is small over the last part
    of the approach, not only at the contact (the env measures a landing's spin once ``φ`` is below its
    ``landing_angle``)."""
    phi, dphi = q[G_O] - q[G_R], v[G_O] - v[G_R]
    bound = spin0 + slope * phi + curvature * phi * phi
    return ca.vertcat(dphi - bound, -dphi - bound)


def touchdown_funnel(body: TwoBody, q, v, speed0: float, rate: float, eps: float = 1e-4):
    """``−ḋ ≤ speed0 + rate · d`` (1 entry), ``d = |C_o − C_r|``: the struck point may close in on the palm's
    edge only as fast as it is far from it, so a millimetre's error meets it at millimetres per second, not
    at the flight's speed. Written ``−Δ·Δ̇ ≤ (speed0 + rate d) d`` with ``d = √(Δ·Δ + eps²)``; separating
    (``ḋ > 0``) is free."""
    cr = body.palm_point(q, body.palm_contact_local)
    co = body.object_point(q, body.object_contact_local)
    vr = body.palm_point_velocity(q, v, body.palm_contact_local)
    vo = body.object_point_velocity(q, v, body.object_contact_local)
    dx, dz, dvx, dvz = co[0] - cr[0], co[1] - cr[1], vo[0] - vr[0], vo[1] - vr[1]
    d = ca.sqrt(dx * dx + dz * dz + eps * eps)
    return ca.vertcat(-(dx * dvx + dz * dvz) - (speed0 + rate * d) * d)


def landing_match(body: TwoBody, q, v):
    """The landing guard at the end of a flight (6 entries): :func:`touchdown_match` and the face flat on
    the palm, turning with it, ``γ_o − γ_r = 0``, ``γ̇_o − γ̇_r = 0`` (the state Case III starts from)."""
    return ca.vertcat(touchdown_match(body, q, v), q[G_O] - q[G_R], v[G_O] - v[G_R])


def touchdown_match(body: TwoBody, q, v):
    """The touchdown guard at the end of a flight (4 entries): the struck point ``C_o`` arrives on the palm's
    edge ``C_r`` moving with it, ``C_r − C_o = 0`` and ``ṙ_{C_r} − ṙ_{C_o} = 0``, the state the pinned roll
    (Eq. 5) starts from."""
    vr = body.palm_point_velocity(q, v, body.palm_contact_local)
    vo = body.object_point_velocity(q, v, body.object_contact_local)
    return ca.vertcat(motion_linkage_roll(body, q), vr[0] - vo[0], vr[1] - vo[1])


def roll_angle_bounds(q, margin=ROLL_ANGLE_MARGIN, lower: float = 0.0):
    """``lower ≤ φ = γ_o − γ_r ≤ π/2 + margin`` as two ``≤ 0`` entries."""
    phi = q[G_O] - q[G_R]
    return ca.vertcat(lower - phi, phi - (math.pi / 2 + margin))
