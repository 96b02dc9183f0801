"""The two-body hybrid system of Section III-B and the Appendix (Eq. 18–21), planar.

State ``x = [q, q̇]`` with ``q = [x_r, z_r, γ_r, x_o, z_o, γ_o]`` (12 entries): the palm's reference
point is its frame on the *leading bottom edge* (as :mod:`dyngrasp_env.tasks` defines it), the
object's is its centroid ``B_o``. The paper's ``x̄ = [x_r, y_r, γ_r, γ_o]`` is ``q[[0, 1, 2, 5]]``.

Dynamics are written with planar spatial vectors in absolute coordinates (:mod:`.spatial`):

* Eq. 18  ``f̂_r = Î_r â_r + p̂_r + f̂_o``  (palm; ``f̂_r`` the robot's wrench, ``f̂_o`` the wrench the palm
  exerts on the object),
* Eq. 19  ``f̂_o = Î_o â_o + p̂_o``,
* Eq. 20  ``â_o = â_r + Δâ``  (``Δâ = 0`` in Case III; a pure rotation about the contact in Case II),

where ``p̂_j = v̂_j ×* Î_j v̂_j − f̂_{g,j}`` is the bias force including gravity. The three cases:

* **Case I** (separated, approach): the palm is free, ``f̂_o = 0``, and the object stands at rest on the
  table (the table's reaction cancels its weight), so ``â_o = 0``.
* **Flight** (``"F"``, the paper's separated case of Sec. IV-A, ``v_o⁺ > v_r⁺``): the palm is free as in
  Case I and the struck object flies, ``â_o`` gravity's alone (``f̂_o = 0``, no table contact).
* **Case II** (rolling) and **Case III** (catching/grasping): Eq. 18–19 with ``f̂_o`` a control; the
  motion linkage (Eq. 5) and the force linkage (Eq. 7) are equality constraints of the OCP
  (:mod:`.constraints`). :func:`articulated_case_iii` / :func:`articulated_case_ii` give the
  articulated-body form ``f̂_r = Î^A â_r + p̂^A`` and the force linkage of Eq. 6 that follows from it.

Controls as the paper has them: ``f̂_r = (τ_r, f_x, f_z)`` with the moment taken about the palm frame
(its leading bottom edge), ``f̂_o = (τ_o, f_x, f_z)`` with the moment about the object's centroid; both
use world-aligned axes. :func:`spatial_force_r` / :func:`spatial_force_o` move them to O.

Time discretisation (Eq. 1): semi-implicit Euler, ``q̇⁺ = q̇ + Δt q̈``, ``q⁺ = q + Δt q̇⁺``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from dyngrasp_env.tasks import IMPACT_X, ObjectSpec, PalmSpec, TaskSpec, get_object, upright_object_pose
from dyngrasp_env.vocabulary import GRAVITY

from . import spatial as sp

NQ = 6
NX = 12
X_R, Z_R, G_R, X_O, Z_O, G_O = range(NQ)
"""Entries of ``q`` (and of ``q̇ = x[NQ:]``): the palm's x, z and angle γ_r, the object's x, z and angle γ_o;
in the state ``x = [q, q̇]`` the rate of entry ``i`` is ``x[NQ + i]``."""
PALM, OBJECT = slice(X_R, G_R + 1), slice(X_O, G_O + 1)
"""The palm's and the object's pose ``(x, z, γ)`` in ``q`` (and their velocity in ``q̇``)."""
IDX_XBAR = (X_R, Z_R, G_R, G_O)
"""Indices of the paper's ``x̄ = [x_r, y_r, γ_r, γ_o]`` in ``q``."""


@dataclass(frozen=True)
class TwoBody:
    """Geometry and inertia of palm and object, from the task definitions the environment uses."""

    palm: PalmSpec
    obj: ObjectSpec
    strike_height: float | None = None
    """Height of the struck point ``C_o`` above the table (m); ``None``: the skimming palm's top edge,
    ``clearance + thickness``."""

    @classmethod
    def from_task(
        cls, task: TaskSpec, object_name: str | None = None, strike_height: float | None = None
    ) -> TwoBody:
        return cls(task.palm, get_object(task, object_name), strike_height)

    # ----------------------------------------------------------------- geometry (body-frame points)
    @property
    def palm_com_local(self) -> tuple[float, float]:
        """Palm centroid in the palm frame (origin on the leading bottom edge, plate towards +x)."""
        return (self.palm.length / 2.0, self.palm.thickness / 2.0)

    @property
    def palm_contact_local(self) -> tuple[float, float]:
        """``C_r``: the palm's leading *top* edge, the corner the object pivots on while rolling."""
        return (0.0, self.palm.thickness)

    @property
    def contact_height(self) -> float:
        """Height above the table at which ``C_r`` strikes the object (default: the palm skimming at
        ``clearance``)."""
        return self.palm.clearance + self.palm.thickness if self.strike_height is None else self.strike_height

    @property
    def object_contact_local(self) -> tuple[float, float]:
        """``C_o``: the struck point on the object's +x face, in the object frame (x along its length)."""
        return (-self.obj.length / 2.0 + self.contact_height, -self.obj.thickness / 2.0)

    @property
    def object_far_corner_local(self) -> tuple[float, float]:
        """The struck face's far end: the second corner of the face contact while caught (Case III)."""
        return (self.obj.length / 2.0, -self.obj.thickness / 2.0)

    @property
    def palm_bottom_corners_local(self) -> tuple[tuple[float, float], ...]:
        return ((0.0, 0.0), (self.palm.length, 0.0))

    @property
    def object_corners_local(self) -> tuple[tuple[float, float], ...]:
        a, b = self.obj.length / 2.0, self.obj.thickness / 2.0
        return ((-a, -b), (-a, b), (a, -b), (a, b))

    def object_rest_q(self) -> np.ndarray:
        return np.array(upright_object_pose(self.obj))

    def impact_palm_pose(self, gamma_r: float) -> tuple[float, float]:
        """Palm frame ``(x_r, z_r)`` for which ``C_r`` touches the upright object's face at
        ``(IMPACT_X, contact_height)`` with tilt ``gamma_r``."""
        cx, cz = self.palm_contact_local
        ox, oz = sp.rotate(gamma_r, (cx, cz))
        return (IMPACT_X - ox, self.contact_height - oz)

    # ----------------------------------------------------------------- kinematics
    @staticmethod
    def palm_point(q, local):
        ox, oz = sp.rotate(q[G_R], local)
        return (q[X_R] + ox, q[Z_R] + oz)

    @staticmethod
    def object_point(q, local):
        ox, oz = sp.rotate(q[G_O], local)
        return (q[X_O] + ox, q[Z_O] + oz)

    @staticmethod
    def palm_point_velocity(q, v, local):
        ox, oz = sp.rotate(q[G_R], local)
        return (v[X_R] - v[G_R] * oz, v[Z_R] + v[G_R] * ox)

    @staticmethod
    def object_point_velocity(q, v, local):
        ox, oz = sp.rotate(q[G_O], local)
        return (v[X_O] - v[G_O] * oz, v[Z_O] + v[G_O] * ox)

    def palm_com(self, q):
        return self.palm_point(q, self.palm_com_local)

    # ----------------------------------------------------------------- spatial quantities at O
    def spatial_inertia_r(self, q):
        return sp.mcI(self.palm.mass, self.palm_com(q), self.palm.inertia)

    def spatial_inertia_o(self, q):
        return sp.mcI(self.obj.mass, (q[X_O], q[Z_O]), self.obj.inertia)

    def spatial_velocity_r(self, q, v):
        return sp.spatial_velocity((q[X_R], q[Z_R]), (v[X_R], v[Z_R]), v[G_R])

    def spatial_velocity_o(self, q, v):
        return sp.spatial_velocity((q[X_O], q[Z_O]), (v[X_O], v[Z_O]), v[G_O])

    def bias_r(self, q, v):
        """``p̂_r = v̂_r ×* Î_r v̂_r − f̂_g``."""
        vh = self.spatial_velocity_r(q, v)
        g = sp.wrench_at(self.palm_com(q), (0.0 * q[X_R], -self.palm.mass * GRAVITY))
        return sp.matvec(sp.crf(vh), sp.matvec(self.spatial_inertia_r(q), vh)) - g

    def bias_o(self, q, v):
        vh = self.spatial_velocity_o(q, v)
        g = sp.wrench_at((q[X_O], q[Z_O]), (0.0 * q[X_O], -self.obj.mass * GRAVITY))
        return sp.matvec(sp.crf(vh), sp.matvec(self.spatial_inertia_o(q), vh)) - g

    @staticmethod
    def spatial_force_r(q, f_r):
        """``f̂_r`` (moment about the palm frame) at O."""
        return sp.shift_wrench(f_r[0], (q[X_R], q[Z_R]), (f_r[1], f_r[2]))

    @staticmethod
    def spatial_force_o(q, f_o):
        """``f̂_o`` (moment about the object centroid) at O."""
        return sp.shift_wrench(f_o[0], (q[X_O], q[Z_O]), (f_o[1], f_o[2]))

    # ----------------------------------------------------------------- accelerations
    def _qdd_palm(self, q, v, a_hat):
        ac = sp.classical_acceleration(a_hat, self.spatial_velocity_r(q, v), (q[X_R], q[Z_R]),
                                       (v[X_R], v[Z_R]))
        return [ac[0], ac[1], a_hat[0]]

    def _qdd_object(self, q, v, a_hat):
        ac = sp.classical_acceleration(a_hat, self.spatial_velocity_o(q, v), (q[X_O], q[Z_O]),
                                       (v[X_O], v[Z_O]))
        return [ac[0], ac[1], a_hat[0]]

    def accelerations(self, case: str, q, v, f_r, f_o=None):
        """``q̈`` (6 entries, a list) for Case ``"I"``, ``"F"`` (flight), ``"II"`` or ``"III"`` (Eq. 18–20)."""
        I_r = self.spatial_inertia_r(q)
        F_r = self.spatial_force_r(q, f_r)
        if case in ("I", "F"):
            a_r = sp.solve3(I_r, F_r - self.bias_r(q, v))
            zero = 0.0 * q[X_R]
            obj = [zero, zero, zero] if case == "I" else [zero, zero - GRAVITY, zero]
            return self._qdd_palm(q, v, a_r) + obj
        if case not in ("II", "III"):
            raise ValueError(f"unknown case {case!r}")
        F_o = self.spatial_force_o(q, f_o)
        a_r = sp.solve3(I_r, F_r - F_o - self.bias_r(q, v))  # Eq. 18
        a_o = sp.solve3(self.spatial_inertia_o(q), F_o - self.bias_o(q, v))  # Eq. 19
        return self._qdd_palm(q, v, a_r) + self._qdd_object(q, v, a_o)

    def state_derivative(self, case: str, x, f_r, f_o=None):
        """Eq. 21, ``ẋ = F(x, u)``."""
        q, v = x[:NQ], x[NQ:]
        qdd = self.accelerations(case, q, v, f_r, f_o)
        return ca.vertcat(v, *qdd) if sp._is_ca(x) else np.concatenate([np.asarray(v), np.array(qdd, float)])

    def step(self, case: str, x, f_r, f_o, dt):
        """Discrete dynamics ``x_{n+1} = f(x_n, u_n, Δt)`` (semi-implicit Euler)."""
        q, v = x[:NQ], x[NQ:]
        qdd = self.accelerations(case, q, v, f_r, f_o)
        if sp._is_ca(x, dt):
            v1 = v + dt * ca.vertcat(*qdd)
            return ca.vertcat(q + dt * v1, v1)
        v1 = np.asarray(v) + dt * np.array(qdd, float)
        return np.concatenate([np.asarray(q) + dt * v1, v1])

    # ----------------------------------------------------------------- articulated-body form
    def articulated_case_iii(self, q, v):
        """``(Î^A, p̂^A)`` of palm + rigidly attached object (``Δâ = 0``): ``Î_r + Î_o``, ``p̂_r + p̂_o``."""
        return (self.spatial_inertia_r(q) + self.spatial_inertia_o(q), self.bias_r(q, v) + self.bias_o(q, v))

    def joint_axis(self, q):
        """``ŝ``: the virtual revolute joint at ``C_r`` (rolling), a unit rotation about that point."""
        c = self.palm_point(q, self.palm_contact_local)
        return sp._vec([1.0, c[1], -c[0]], like=(q[X_R],))

    def articulated_case_ii(self, q, v):
        """``(Î^A, p̂^A)`` of the palm carrying the object through the pin at ``C_r`` (Featherstone's
        articulated-body inertia with an unactuated revolute joint ``ŝ``)."""
        I_o, p_o = self.spatial_inertia_o(q), self.bias_o(q, v)
        s = self.joint_axis(q)
        v_o = self.spatial_velocity_o(q, v)
        dphi = v[G_O] - v[G_R]
        c = sp.matvec(sp.crm(v_o), s) * dphi  # velocity-product term of â_o = â_r + ŝ φ̈ + ċ
        U = sp.matvec(I_o, s)
        D = float(np.dot(s, U)) if not sp._is_ca(q) else ca.dot(s, U)
        u_term = -(ca.dot(s, p_o) if sp._is_ca(q) else float(np.dot(s, p_o)))  # u = τ − ŝᵀ p̂_o, τ = 0
        if sp._is_ca(q):
            Ia = I_o - ca.mtimes(U, U.T) / D
        else:
            Ia = I_o - np.outer(U, U) / D
        pa = p_o + sp.matvec(Ia, c) + U * (u_term / D)
        return self.spatial_inertia_r(q) + Ia, self.bias_r(q, v) + pa

    def force_linkage_residual(self, case: str, q, v, f_r, f_o):
        """Eq. 6: ``(E − Î_r Î^{A,−1}) f̂_r − f̂_o + Î_r Î^{A,−1} p̂^A − p̂_r`` (all at O).

        (The paper prints ``+ p̂_r``; eliminating ``â_r`` between the two sides of Eq. 18 gives ``− p̂_r``.)
        """
        I_A, p_A = self.articulated_case_iii(q, v) if case == "III" else self.articulated_case_ii(q, v)
        I_r, p_r = self.spatial_inertia_r(q), self.bias_r(q, v)
        F_r, F_o = self.spatial_force_r(q, f_r), self.spatial_force_o(q, f_o)
        a_r = sp.solve3(I_A, F_r - p_A)
        return F_r - sp.matvec(I_r, a_r) - p_r - F_o

    # ----------------------------------------------------------------- energy (Fig. 5)
    def energies(self, x):
        """Kinetic and potential energy of palm and object: dict of floats (numpy state)."""
        x = np.asarray(x, float)
        q, v = x[:NQ], x[NQ:]
        out = {}
        for name, inertia, vh, com, m in (
            (
                "palm",
                self.spatial_inertia_r(q),
                self.spatial_velocity_r(q, v),
                self.palm_com(q),
                self.palm.mass,
            ),
            ("object", self.spatial_inertia_o(q), self.spatial_velocity_o(q, v), (q[X_O], q[Z_O]),
             self.obj.mass),
        ):
            out[f"{name}_kinetic"] = 0.5 * float(vh @ inertia @ vh)
            out[f"{name}_potential"] = m * GRAVITY * float(com[1])
        return out


def initial_state(body: TwoBody, task: TaskSpec) -> np.ndarray:
    """Palm at rest at ``task.palm_start``, object standing at rest on the table."""
    x0 = np.zeros(NX)
    x0[PALM] = task.palm_start
    x0[OBJECT] = body.object_rest_q()
    return x0
