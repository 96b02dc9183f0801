"""Open-loop plan replay (expert.replay): the palm follows the plan through the action interface, and the
flight model's nominal plan is what MuJoCo does through the strike and the flight."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import dyngrasp_env  # noqa: F401
from dyngrasp_env.tasks import get_task
from expert.model.dynamics import NQ
from expert.replay import PlanReplay, replay_episode


def _free_plan(T: float = 0.2, N: int = 40) -> SimpleNamespace:
    """A palm-only plan away from the object: up, back and tilting, with semi-implicit Euler velocities."""
    x0, z0, _ = get_task("catch-low").palm_start
    t = np.linspace(0.0, T, N + 1)
    X = np.zeros((N + 1, 2 * NQ))
    X[:, 0] = x0 + 0.05 * (1 - np.cos(np.pi * t / T))
    X[:, 1] = z0 + 0.03 * np.sin(np.pi * t / T) ** 2
    X[:, 2] = 0.6 * np.sin(np.pi * t / T) ** 2
    X[1:, NQ : NQ + 3] = np.diff(X[:, :3], axis=0) / (T / N)
    return SimpleNamespace(status="converged", xs=[X], durations=[T], phase_end_times=[T] * 4)


def _tracking_error(feedforward: bool) -> np.ndarray:
    res = _free_plan()
    env = gym.make("dyngrasp/CatchLow-v0", frame_skip=1, max_episode_steps=400)
    policy = PlanReplay(env, res, feedforward=feedforward)
    obs, info = env.reset(seed=0)
    policy.reset(obs, info)
    err = []
    for _ in range(200):
        obs, _, _, _, info = env.step(policy.act(obs, info))
        err.append(np.abs(env.unwrapped.palm_state()[0] - policy.pose_at(info["time"])))
    env.close()
    assert policy.clipped_steps == 0
    return np.max(err, axis=0)


def test_the_palm_follows_a_replayed_plan_and_the_servo_feedforward_tightens_it():
    """Measured: 0.27 mm, 0.63 mm, 5.6 mrad with the inverse-dynamics lead; 0.47, 0.94, 7.7 without."""
    with_ff, without = _tracking_error(True), _tracking_error(False)
    assert np.all(with_ff < without), (with_ff, without)
    assert with_ff[0] < 4e-4 and with_ff[1] < 8e-4 and with_ff[2] < 7e-3, with_ff


def test_replay_needs_a_converged_plan():
    env = gym.make("dyngrasp/CatchLow-v0")
    with pytest.raises(ValueError, match="converged plan.*'infeasible'"):
        PlanReplay(env, SimpleNamespace(status="infeasible", xs=[]))
    env.close()


@pytest.mark.slow
def test_the_flight_plan_is_what_mujoco_does_through_the_strike_and_the_flight():
    """catch-low's nominal flight plan, replayed open loop: the strike within 2 ms and 5 % of spin, the free
    flight within 5 mm (measured 2.4–4.2 mm), and no knot of the plan within the palm's table margins."""
    from expert.ocp import FlightSettings
    from expert.plan import plan

    res = plan("catch-low", solver="ipopt", contact_model="flight")
    assert res.status == "converged", res.violated_constraint
    body, margins = res.ocp.body, FlightSettings.load().margins
    for name, X in zip([ph.name for ph in res.ocp.phases], res.xs, strict=True):
        front = margins.palm_before_contact if name in ("approach", "coast") else margins.palm_after_contact
        for x in X[1:]:
            z_front = body.palm_point(x, body.palm_bottom_corners_local[0])[1]
            z_rear = body.palm_point(x, body.palm_bottom_corners_local[1])[1]
            assert z_front >= front - 1e-6 and z_rear >= max(front, margins.palm_rear) - 1e-6, (name, x[:3])
    env = gym.make("dyngrasp/CatchLow-v0", frame_skip=1, max_episode_steps=1500)
    rep = replay_episode(env, res)
    env.close()
    assert abs(rep.impact_time_sim - rep.impact_time_plan) <= 2e-3
    assert abs(rep.spin_sim - rep.spin_plan) <= 0.05 * abs(rep.spin_plan), (rep.spin_sim, rep.spin_plan)
    assert rep.flight_error_max_mm < 5.0, rep.flight_error_max_mm
