"""The spatial-vector model (Eq. 18–21) against independent Newton–Euler, and derivative checks."""

import casadi as ca
import numpy as np
import pytest

from dyngrasp_env.tasks import TASKS
from expert.model.dynamics import NQ, NX, TwoBody
from expert.ocp import build_ocp

RNG = np.random.default_rng(0)


def _body(task="catch-low"):
    return TwoBody.from_task(TASKS[task])


def _newton_euler(m, inertia, com, p, v_p, w, force, torque_about_p):
    """Classical Newton–Euler at the CoM; returns (a_p, dw) for reference point p (gravity included)."""
    r = np.array(com) - np.array(p)
    fx, fz = force
    fz = fz - m * 9.81
    tau_c = torque_about_p - (r[0] * force[1] - r[1] * force[0])  # moment about CoM of the applied wrench
    dw = tau_c / inertia
    a_c = np.array([fx, fz]) / m
    # a_p = a_c - dw k×r + w² r
    a_p = a_c - dw * np.array([-r[1], r[0]]) + w * w * r
    return a_p, dw


def test_case_i_palm_matches_newton_euler():
    b = _body()
    for _ in range(5):
        q = RNG.normal(size=NQ) * 0.2
        v = RNG.normal(size=NQ)
        f_r = RNG.normal(size=3) * [1, 10, 10]
        qdd = np.array(b.accelerations("I", q, v, f_r), float)
        com = b.palm_com(q)
        a_p, dw = _newton_euler(b.palm.mass, b.palm.inertia, com, q[:2], v[:2], v[2], f_r[1:], f_r[0])
        np.testing.assert_allclose(qdd[:2], a_p, atol=1e-10)
        assert qdd[2] == pytest.approx(dw, abs=1e-10)
        np.testing.assert_allclose(qdd[3:], 0.0)  # object at rest on the table


def test_case_ii_object_matches_newton_euler():
    b = _body()
    q = RNG.normal(size=NQ) * 0.2
    v = RNG.normal(size=NQ)
    f_r, f_o = RNG.normal(size=3), RNG.normal(size=3)
    qdd = np.array(b.accelerations("II", q, v, f_r, f_o), float)
    a_c, dw = _newton_euler(b.obj.mass, b.obj.inertia, q[3:5], q[3:5], v[3:5], v[5], f_o[1:], f_o[0])
    np.testing.assert_allclose(qdd[3:5], a_c, atol=1e-10)
    assert qdd[5] == pytest.approx(dw, abs=1e-10)
    # Eq. 18: the palm feels f_r - f_o (both moved to O)
    rx, rz = q[3] - q[0], q[4] - q[1]
    fo_at_palm = np.array([f_o[0] + rx * f_o[2] - rz * f_o[1], *f_o[1:]])
    a_p, dwp = _newton_euler(
        b.palm.mass,
        b.palm.inertia,
        b.palm_com(q),
        q[:2],
        v[:2],
        v[2],
        f_r[1:] - f_o[1:],
        f_r[0] - fo_at_palm[0],
    )
    np.testing.assert_allclose(qdd[:2], a_p, atol=1e-10)
    assert qdd[2] == pytest.approx(dwp, abs=1e-10)


@pytest.mark.parametrize("case", ["II", "III"])
def test_articulated_body_and_force_linkage_eq6(case):
    """Eq. 6 with the articulated inertia gives an f̂_o for which Eq. 18–20 hold (Δâ = 0 or a pin)."""
    from expert.model import spatial as sp

    b = _body()
    q = np.array([-0.1, 0.001, 0.2, 0.0, 0.0, 0.9])
    co = b.palm_point(q, b.palm_contact_local)
    lx, lz = sp.rotate(q[5], b.object_contact_local)
    q[3], q[4] = co[0] - lx, co[1] - lz
    v = RNG.normal(size=NQ)
    # make the velocities consistent with the joint: v̂_o = v̂_r + ŝ φ̇ (Case III: φ̇ = 0)
    phid = 0.0 if case == "III" else -3.0
    vr = b.spatial_velocity_r(q, v)
    vo = vr + b.joint_axis(q) * phid
    v[5] = vo[0]
    pv = sp.point_velocity(vo, (q[3], q[4]))
    v[3], v[4] = pv
    f_r = np.array([0.3, -5.0, 8.0])
    I_A, p_A = b.articulated_case_iii(q, v) if case == "III" else b.articulated_case_ii(q, v)
    a_r = np.linalg.solve(I_A, b.spatial_force_r(q, f_r) - p_A)
    F_o = b.spatial_force_r(q, f_r) - b.spatial_inertia_r(q) @ a_r - b.bias_r(q, v)  # Eq. 6
    a_o = np.linalg.solve(b.spatial_inertia_o(q), F_o - b.bias_o(q, v))  # Eq. 19
    da = a_o - a_r  # Eq. 20
    if case == "III":
        np.testing.assert_allclose(da, 0.0, atol=1e-9)
    else:
        s = b.joint_axis(q)
        c = sp.crm(vo) @ s * phid
        phidd = (da - c)[0]
        np.testing.assert_allclose(da, s * phidd + c, atol=1e-9)
        # no moment about the pin: a pure force at C_r
        assert abs(sp.moment_about(F_o, co)) < 1e-9
    f_o = np.array([sp.moment_about(F_o, (q[3], q[4])), F_o[1], F_o[2]])
    res = np.asarray(b.force_linkage_residual(case, q, v, f_r, f_o), float)
    np.testing.assert_allclose(res, 0.0, atol=1e-9)


def _fd_check(fun, args, h=1e-6, rtol=1e-5, atol=1e-6):
    """Jacobian of every output of a casadi Function w.r.t. every input against central differences."""
    args = [np.array(a, float).reshape(-1) for a in args]
    ins = fun.mx_in()
    outs = fun.call(ins)
    for j in range(fun.n_in()):
        J = ca.Function("J", ins, [ca.jacobian(outs[o], ins[j]) for o in range(fun.n_out())])
        Js = [np.asarray(a) for a in J.call(args)]
        for k in range(args[j].size):
            ap = [a.copy() for a in args]
            am = [a.copy() for a in args]
            ap[j][k] += h
            am[j][k] -= h
            op, om = fun.call(ap), fun.call(am)
            for o in range(fun.n_out()):
                fd = (np.asarray(op[o], float).ravel() - np.asarray(om[o], float).ravel()) / (2 * h)
                np.testing.assert_allclose(
                    Js[o][:, k],
                    fd,
                    rtol=rtol,
                    atol=atol,
                    err_msg=f"{fun.name()}: output {o} wrt input {j}[{k}]",
                )


@pytest.mark.parametrize("task", ["catch-low", "grasp-low"])
def test_derivatives_of_every_model_function(task):
    from expert.ocp import initial_guess

    ocp = build_ocp(task)
    Xs, Us, Ts = initial_guess(ocp)
    for i, ph in enumerate(ocp.phases):
        outs = [ph.x_next, ph.running_cost] + [e for e in (ph.eq, ph.ineq) if e is not None]
        fun = ca.Function(ph.name, [ph.x, ph.u, ph.dt], outs)
        k = ph.n_knots // 2
        _fd_check(fun, [Xs[i][k], Us[i][k] + 0.1, np.array([Ts[i] / ph.n_knots])])
        term = ca.Function(ph.name + "_T", [ph.x, ph.dt], [ph.terminal_cost, ph.terminal_eq])
        _fd_check(term, [Xs[i][-1], np.array([Ts[i] / ph.n_knots])])
    xr, xp, name = ocp.resets[1]
    _fd_check(ca.Function(name, [xr], [xp]), [Xs[0][-1]])


def test_energy_is_conserved_in_free_flight_of_the_palm():
    """Case I with zero net wrench (gravity compensated): kinetic energy constant up to O(dt)."""
    b = _body()
    x = np.zeros(NX)
    x[:3] = (0.0, 0.2, 0.3)
    x[6:9] = (0.3, -0.1, 4.0)
    x[9:12] = 0.0
    x[3:6] = b.object_rest_q()
    e0 = b.energies(x)["palm_kinetic"]
    for _ in range(1000):
        com = b.palm_com(x[:NQ])
        f_r = np.array(
            [-(com[0] - x[0]) * b.palm.mass * 9.81 * 0 + _grav_torque(b, x), 0.0, b.palm.mass * 9.81]
        )
        x = b.step("I", x, f_r, None, 1e-4)
    assert b.energies(x)["palm_kinetic"] == pytest.approx(e0, rel=1e-3)


def _grav_torque(b, x):
    com = b.palm_com(x[:NQ])
    return (com[0] - x[0]) * b.palm.mass * 9.81
