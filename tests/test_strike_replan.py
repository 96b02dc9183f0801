"""The flight plan re-planned at the strike (:mod:`expert.strike_replan`): from the measured post-strike
state it lands the nominal catch-low episode that the same plan replayed open loop lands hard."""

import gymnasium as gym
import pytest

import dyngrasp_env  # noqa: F401
from expert.strike_replan import StrikeReplanReplay


def test_bad_latency_is_refused_before_any_work():
    with pytest.raises(ValueError, match="latency must be None or a finite time >= 0"):
        StrikeReplanReplay(None, None, latency=-0.01)


def _episode(env, policy, seed=0):
    obs, info = env.reset(seed=seed)
    policy.reset(obs, info)
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(policy.act(obs, info))
        done = term or trunc
    return info


@pytest.mark.slow
def test_the_strike_replan_lands_the_nominal_episode_the_open_loop_plan_lands_hard():
    from expert.plan import plan
    from expert.replay import PlanReplay

    res = plan("catch-low", solver="ipopt", contact_model="flight")
    env = gym.make("dyngrasp/CatchLow-v0", frame_skip=1, max_episode_steps=1500)
    open_loop = _episode(env, PlanReplay(env, res))
    assert not open_loop["is_success"] and env.unwrapped.failure_name == "hard_landing"
    policy = StrikeReplanReplay(env, res, latency=0.0)
    info = _episode(env, policy)
    assert info["is_success"], env.unwrapped.failure_name
    rp = policy.replan
    assert rp is not None and rp.adopted and rp.status == "Solve_Succeeded"
    assert rp.made_t == pytest.approx(rp.contact_t + res.durations[2])  # the hold after the first contact
    assert rp.start_relaxation > 0  # MuJoCo's post-strike state is outside the plan's first-knot funnel
    assert info["landing_spin"] < open_loop["landing_spin"]
