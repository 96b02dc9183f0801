"""Planar spatial vector algebra (Featherstone's 3-D "planar" spatial vectors).

Motion vectors are ``m = (ω, v_x, v_z)``, force vectors ``f = (n, f_x, f_z)``; both are expressed in
*absolute* (world-frame Plücker) coordinates at the world origin O unless a function says otherwise.
In absolute coordinates the spatial velocity of a rigid body is the same for every point, which is what
lets the Appendix write ``â_o = â_r + Δâ`` (Eq. 20) with ``Δâ = 0`` for sticking contact (Case III).

Every function works on casadi ``SX``/``MX`` and on numpy arrays (it only uses ``+ - * /``, ``sin``,
``cos`` and matrix literals built with :func:`_mat`), so the same code feeds the OCP and the tests.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


def _is_ca(*args) -> bool:
    return any(isinstance(a, (ca.SX, ca.MX, ca.DM)) for a in args)


def _mat(rows, like=()):
    """A matrix literal from nested lists of scalars (casadi if any entry or ``like`` is casadi)."""
    flat = [e for r in rows for e in r]
    if _is_ca(*flat, *like):
        return ca.vertcat(*[ca.horzcat(*r) for r in rows])
    return np.array(rows, dtype=float)


def _vec(items, like=()):
    if _is_ca(*items, *like):
        return ca.vertcat(*items)
    return np.array(items, dtype=float)


def _sin(a):
    return ca.sin(a) if _is_ca(a) else np.sin(a)


def _cos(a):
    return ca.cos(a) if _is_ca(a) else np.cos(a)


def rot(theta):
    """2×2 rotation matrix (counter-clockwise positive)."""
    c, s = _cos(theta), _sin(theta)
    return _mat([[c, -s], [s, c]], like=(theta,))


def rotate(theta, p):
    """``R(θ) p`` for a 2-vector ``p`` (given as a pair)."""
    c, s = _cos(theta), _sin(theta)
    return (c * p[0] - s * p[1], s * p[0] + c * p[1])


def cross2(a, b):
    """Planar cross product ``a × b`` (z-component)."""
    return a[0] * b[1] - a[1] * b[0]


def crm(v):
    """Motion cross-product operator ``v×`` for planar motion vectors (Featherstone's ``crm``)."""
    w, vx, vz = v[0], v[1], v[2]
    return _mat([[0, 0, 0], [vz, 0, -w], [-vx, w, 0]], like=(w, vx, vz))


def crf(v):
    """Force cross-product operator ``v×* = −(v×)ᵀ``."""
    w, vx, vz = v[0], v[1], v[2]
    return _mat([[0, -vz, vx], [0, 0, -w], [0, w, 0]], like=(w, vx, vz))


def mcI(m, c, inertia):
    """Planar spatial inertia of a body of mass ``m``, CoM at ``c = (c_x, c_z)`` and rotational inertia
    ``inertia`` about the CoM, expressed at the origin of the coordinates ``c`` is given in."""
    cx, cz = c[0], c[1]
    return _mat(
        [[inertia + m * (cx * cx + cz * cz), -m * cz, m * cx], [-m * cz, m, 0], [m * cx, 0, m]],
        like=(cx, cz),
    )


def xlt(r):
    """Plücker motion transform of a pure translation: from coordinates at O to coordinates at ``r``."""
    rx, rz = r[0], r[1]
    return _mat([[1, 0, 0], [rz, 1, 0], [-rx, 0, 1]], like=(rx, rz))


def wrench_at(point, force):
    """Spatial force at O of a planar ``force = (f_x, f_z)`` acting at ``point``."""
    return _vec([cross2(point, force), force[0], force[1]], like=(*point, *force))


def shift_wrench(n_p, point, force):
    """Spatial force at O of a wrench given as moment ``n_p`` about ``point`` plus ``force``."""
    return _vec([n_p + cross2(point, force), force[0], force[1]], like=(n_p, *point, *force))


def moment_about(f_hat, point):
    """Moment about ``point`` of a spatial force ``f_hat`` given at O."""
    return f_hat[0] - cross2(point, (f_hat[1], f_hat[2]))


def spatial_velocity(p, v, w):
    """Absolute spatial velocity of a body whose point ``p`` moves with ``v`` and which spins at ``w``.

    ``v_O = v_p − ω k × p`` is the velocity of the body-fixed point passing through O.
    """
    return _vec([w, v[0] + w * p[1], v[1] - w * p[0]], like=(*p, *v, w))


def point_velocity(v_hat, p):
    """Classical velocity of the body point currently at ``p``: ``v_O + ω k × p``."""
    w = v_hat[0]
    return (v_hat[1] - w * p[1], v_hat[2] + w * p[0])


def classical_acceleration(a_hat, v_hat, p, v_p):
    """Classical acceleration of body point ``p`` (velocity ``v_p``) from the absolute spatial
    acceleration ``a_hat`` (``d/dt`` of the spatial velocity): ``a_p = a_O + ω̇ k×p + ω k×v_p``."""
    dw, w = a_hat[0], v_hat[0]
    return (a_hat[1] - dw * p[1] - w * v_p[1], a_hat[2] + dw * p[0] + w * v_p[0])


def solve3(A, b):
    """``A⁻¹ b`` for 3×3 ``A`` (casadi or numpy)."""
    if _is_ca(A, b):
        return ca.solve(A, b) if not isinstance(A, ca.SX) else ca.mtimes(ca.inv(A), b)
    return np.linalg.solve(A, b)


def matvec(A, b):
    if _is_ca(A, b):
        return ca.mtimes(A, b)
    return np.asarray(A) @ np.asarray(b)
