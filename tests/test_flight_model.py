"""The flight contact model: its measured strike against MuJoCo, its reset map, and its plan's margins."""

from __future__ import annotations

import casadi as ca
import gymnasium as gym
import numpy as np
import pytest

import dyngrasp_env  # noqa: F401
from dyngrasp_env.tasks import get_task
from expert.model import constraints as cs
from expert.model.dynamics import NQ, NX, TwoBody
from expert.model.strike import load_strike_map
from expert.ocp import build_ocp
from expert.strike_calibration import fit_strike_map, measure_strike, palm_pose_at_contact


@pytest.fixture(scope="module")
def catch_low_map():
    return load_strike_map("catch-low")


def test_the_shipped_strike_map_is_what_a_fresh_measurement_fits(catch_low_map):
    """``expert/configs/strike.yaml`` is not stale: refitting today's MuJoCo gives the same map."""
    fresh, _, _ = fit_strike_map("catch-low")
    for x in [(0.7, 0.3, 0.4), (1.0, 0.5, 1.1), (0.55, 0.2, 0.1)]:
        np.testing.assert_allclose(fresh.predict(*x), catch_low_map.predict(*x), rtol=0, atol=1e-9)


@pytest.mark.parametrize("task", ["catch-low", "grasp-high"])
def test_the_measured_strike_agrees_with_mujoco_between_its_grid_points(task):
    """Off the grid it was fitted on, the map predicts MuJoCo's strike: spin within 5 %, centroid velocity
    within 0.05 m/s, pose within 1 mm / 0.02 rad, at the end of the hold."""
    smap = load_strike_map(task)
    body = TwoBody.from_task(get_task(task), strike_height=smap.strike_height)
    env = gym.make(get_task(task).env_id, frame_skip=1, max_episode_seconds=5.0, max_episode_steps=5000)
    rng = np.random.default_rng(7)
    lo, hi = np.array([smap.ranges[k] for k in ("speed", "lift", "tilt")]).T
    for x in lo + (hi - lo) * rng.uniform(0.1, 0.9, (4, 3)):
        y = measure_strike(env, body, *x, smap.strike_height, smap.coast, smap.hold)
        p = smap.predict(*x)
        assert abs(p[5] - y[5]) <= 0.05 * abs(y[5]), (x, p[5], y[5])
        assert np.max(np.abs(p[3:5] - y[3:5])) <= 0.05, (x, p[3:5], y[3:5])
        assert np.max(np.abs(p[:2] - y[:2])) <= 1e-3 and abs(p[2] - y[2]) <= 0.02, (x, p[:3], y[:3])
    env.close()


def test_a_strike_map_that_misses_mujoco_is_refused():
    """grasp-exp's shaker stays on the table over part of the grid: its fit is no model to plan on."""
    assert load_strike_map("grasp-exp").residuals["spin_rel"] > 0.05
    with pytest.raises(ValueError, match="grasp-exp.*no model to plan on"):
        build_ocp("grasp-exp", contact_model="flight")


def test_the_hold_ends_exactly_on_the_measured_state(catch_low_map):
    """The reset map rewinds Φ through the colliding phase's ballistic steps: integrating that phase's own
    discrete dynamics from the reset state, palm velocity held, lands on the standing pose plus Φ."""
    ocp = build_ocp("catch-low", contact_model="flight", strike_map=catch_low_map)
    names = [ph.name for ph in ocp.phases]
    k = names.index("collide")
    body = ocp.body
    s, w, g = 0.8, 0.35, 0.6
    x = np.zeros(NX)
    x[:3] = (*palm_pose_at_contact(body, g, catch_low_map.strike_height), g)
    x[3:6] = body.object_rest_q()
    x[NQ : NQ + 3] = (-s, w, 0.0)
    xi, x_plus, _ = ocp.resets[k]
    xk = np.asarray(ca.Function("r", [xi], [x_plus])(x)).ravel()
    ph = ocp.phases[k]
    f = ca.Function("f", [ph.x, ph.u, ph.dt], [ph.x_next])
    hold = ca.Function("e", [ph.x, ph.u, ph.dt], [ph.eq, ca.jacobian(ph.eq, ph.u)])
    h = ph.duration / ph.n_knots
    for _ in range(ph.n_knots):
        # the palm's force that holds its velocity: the strike-hold equality is linear in u
        e0, J = (np.asarray(a) for a in hold(xk, np.zeros(ph.nu), h))
        u0 = np.linalg.lstsq(J, -e0.ravel(), rcond=None)[0]
        xk = np.asarray(f(xk, u0, h)).ravel()
    np.testing.assert_allclose(xk[NQ : NQ + 3], x[NQ : NQ + 3], atol=1e-9)  # the palm held its velocity
    expected = np.r_[body.object_rest_q() + catch_low_map.predict(s, w, g)[:3],
                     catch_low_map.predict(s, w, g)[3:]]
    np.testing.assert_allclose(np.r_[xk[3:6], xk[9:12]], expected, atol=1e-9)


def test_the_landing_funnel_and_the_touchdown_funnel_bound_what_they_say():
    q, v = ca.SX.sym("q", NQ), ca.SX.sym("v", NQ)
    fun = ca.Function("f", [q, v], [cs.landing_funnel(q, v, 0.7, 5.0, 40.0)])
    qn = np.zeros(NQ)
    qn[5] = 0.05  # φ = 0.05: bound 0.7 + 0.25 + 0.1 = 1.05 rad/s
    for spin, ok in [(-1.0, True), (-1.1, False), (1.0, True), (1.1, False)]:
        vn = np.zeros(NQ)
        vn[5] = spin
        assert (np.max(np.asarray(fun(qn, vn))) <= 0) == ok, spin
    body = TwoBody.from_task(get_task("catch-low"), strike_height=0.03)
    td = ca.Function("t", [q, v], [cs.touchdown_funnel(body, q, v, 0.02, 20.0)])
    qd = np.r_[0.0, 0.0, 0.0, body.object_rest_q()]
    co = body.object_point(qd, body.object_contact_local)
    cr = body.palm_point(qd, body.palm_contact_local)
    qd[0] += co[0] - cr[0] + 0.01  # the palm's edge 10 mm from the struck point, along +x
    qd[1] += co[1] - cr[1]
    for vx, ok in [(-0.2, True), (-0.25, False), (1.0, True)]:  # closing at ≤ 0.02 + 20·0.01 = 0.22 m/s
        vd = np.zeros(NQ)
        vd[0] = vx
        assert (float(td(qd, vd)) <= 0) == ok, vx


def test_the_flight_model_names_its_solver_before_any_work():
    from expert.plan import plan

    with pytest.raises(ValueError, match="flight model is solved by IPOPT"):
        plan("catch-low", solver="ftcddp", contact_model="flight")
    with pytest.raises(ValueError, match="unknown contact_model 'rolling'"):
        build_ocp("catch-low", contact_model="rolling")
