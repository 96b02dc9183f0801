"""The impact map of Eq. 3–4: conservation, plasticity, and the post-impact spin MuJoCo gives."""

import numpy as np
import pytest

from dyngrasp_env.tasks import TASKS
from expert.model.dynamics import NQ, TwoBody, initial_state
from expert.model.impact import impact_casadi_function, impact_map, impulse


def _pre_impact(task_name, speed, gamma_r=0.0, spin=0.0):
    task = TASKS[task_name]
    b = TwoBody.from_task(task)
    x = initial_state(b, task)
    x[0], x[1] = b.impact_palm_pose(gamma_r)
    x[2] = gamma_r
    x[NQ : NQ + 3] = (-speed, 0.0, spin)
    return b, x


@pytest.mark.parametrize("speed,gamma_r,spin", [(0.5, 0.0, 0.0), (1.0, 0.0, 0.0), (0.8, 0.6, 1.5)])
def test_impact_conserves_momentum_with_the_exchanged_impulse(speed, gamma_r, spin):
    b, x = _pre_impact("catch-low", speed, gamma_r, spin)
    xp = impact_map(b, x)
    (rx, rz), (ox, oz), stick = impulse(b, x)
    m, sig = b.obj.mass, b.obj.inertia
    # positions and the palm's velocity do not jump (m_r, σ_r → ∞)
    np.testing.assert_array_equal(xp[: NQ + 3], x[: NQ + 3])
    # linear momentum of the object + exchanged impulse
    np.testing.assert_allclose(m * (xp[NQ + 3 : NQ + 5] - x[NQ + 3 : NQ + 5]), [rx, rz], atol=1e-12)
    # angular momentum of the object about the struck point is unchanged (ρ acts there)
    c = np.array([x[3] + ox, x[4] + oz])

    def L_about_c(s):
        r = s[3:5] - c
        return sig * s[NQ + 5] + m * (r[0] * s[NQ + 4] - r[1] * s[NQ + 3])

    assert L_about_c(xp) == pytest.approx(L_about_c(x), abs=1e-12)
    # plastic and sticking: the struck point leaves with the palm's edge
    assert stick
    vr = b.palm_point_velocity(xp[:NQ], xp[NQ:], b.palm_contact_local)
    vo = b.object_point_velocity(xp[:NQ], xp[NQ:], b.object_contact_local)
    np.testing.assert_allclose(vo, vr, atol=1e-12)
    # inside the friction cone, pushing into the object
    n = np.array([-np.sin(x[5]), np.cos(x[5])])
    t = np.array([np.cos(x[5]), np.sin(x[5])])
    rho = np.array([rx, rz])
    assert rho @ n > 0 and abs(rho @ t) <= b.obj.friction * (rho @ n)
    # energy is lost, not gained
    assert b.energies(xp)["object_kinetic"] < 0.5 * m * speed**2 + 0.5 * sig * spin**2 + 1e-12


def test_sliding_branch_stays_on_the_cone():
    task = TASKS["catch-low"]
    import dataclasses

    b = TwoBody(task.palm, dataclasses.replace(task.objects["cuboid"], friction=0.1))
    x = initial_state(b, task)
    x[0], x[1] = b.impact_palm_pose(0.0)
    x[NQ] = -0.5
    (rx, rz), _, stick = impulse(b, x)
    assert not stick
    assert abs(rz) == pytest.approx(0.1 * abs(rx), rel=1e-9)  # upright: n = −x̂, t = +ẑ
    f = impact_casadi_function(b)
    np.testing.assert_allclose(np.asarray(f(x)[0]).ravel(), impact_map(b, x), atol=1e-12)


def _mujoco_spin(task_name: str, speed: float) -> float:
    """Drive the env's palm through its velocity interface at ``speed`` into the object, flat, skimming;
    the object's spin averaged over 5–20 ms after the first contact."""
    import gymnasium as gym
    import mujoco

    import dyngrasp_env  # noqa: F401  (registers the envs)

    env = gym.make(TASKS[task_name].env_id, frame_skip=1)
    env.reset(seed=0)
    u = env.unwrapped
    qpos, qvel = u.data.qpos.copy(), u.data.qvel.copy()
    qpos[u._qp] = (-0.1 + 0.01, u.task.palm.clearance, 0.0)
    qvel[u._vp] = (-speed, 0.0, 0.0)
    u.set_state(qpos, qvel)
    u.data.act[u._act] = qpos[u._qp]
    mujoco.mj_forward(u.model, u.data)
    spins, first = [], None
    for k in range(80):
        env.step(np.array([-speed / u.action_scale[0], 0.0, 0.0]))
        w = u.object_state()[1][2]
        if first is None and abs(w) > 0.05:
            first = k
        spins.append(w)
    env.close()
    assert first is not None, "the palm never struck the object"
    return float(np.mean(spins[first + 5 : first + 21]))


@pytest.mark.parametrize("task_name,speed", [("catch-low", 0.5), ("catch-high", 1.0)])
def test_post_impact_spin_matches_mujoco_within_15_percent(task_name, speed):
    b, x = _pre_impact(task_name, speed)
    model_spin = impact_map(b, x)[NQ + 5]
    sim_spin = _mujoco_spin(task_name, speed)
    assert sim_spin < 0 and model_spin < 0
    assert model_spin == pytest.approx(sim_spin, rel=0.15), (model_spin, sim_spin)
