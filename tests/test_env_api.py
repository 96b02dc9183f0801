"""Gymnasium API of the six registered environments: registration, checker, spaces, errors, pickling."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dyngrasp_env
from dyngrasp_env.envs.base import FAILURES, OBS_NAMES_BASE
from dyngrasp_env.tasks import TASKS

ENV_IDS = list(dyngrasp_env.ENV_IDS)


def test_every_table_column_is_registered():
    assert ENV_IDS == [
        "dyngrasp/CatchLow-v0", "dyngrasp/CatchHigh-v0", "dyngrasp/GraspLow-v0",
        "dyngrasp/GraspHigh-v0", "dyngrasp/CatchExp-v0", "dyngrasp/GraspExp-v0",
    ]
    assert {t.env_id for t in TASKS.values()} == set(ENV_IDS)
    for env_id in ENV_IDS:
        assert env_id in gym.registry


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_checker_passes_without_warnings(env_id):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id)
        check_env(env.unwrapped, skip_render_check=True)
        env.close()
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spaces_match_the_documentation(env_id):
    env = gym.make(env_id)
    grasp = TASKS[dyngrasp_env.ENV_IDS[env_id]].strategy == "grasp"
    assert env.action_space.shape == ((4,) if grasp else (3,))
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    n = len(OBS_NAMES_BASE) + (3 if grasp else 0)
    assert env.observation_space.shape == (n,)
    assert np.all(np.isfinite(env.observation_space.low)) and np.all(np.isfinite(env.observation_space.high))
    assert env.unwrapped.metadata["render_fps"] == round(1.0 / env.unwrapped.dt) == 100


def test_info_has_the_same_keys_at_reset_and_every_step():
    env = gym.make("dyngrasp/CatchHigh-v0")
    _, info0 = env.reset(seed=3)
    keys = set(info0)
    assert {"phase", "is_success", "failure", "relative_angle", "relative_velocity", "relative_spin",
            "landing_spin", "peak_contact_force"} <= keys
    for _ in range(200):
        _, _, term, trunc, info = env.step(np.array([-0.5, 0.0, 0.0], np.float32))
        assert set(info) == keys
        for k in keys:
            assert type(info[k]) is type(info0[k]), k
        if term or trunc:
            break
    assert term or trunc


def test_time_limit_truncates_and_names_timeout():
    env = gym.make("dyngrasp/CatchLow-v0", max_episode_seconds=0.1)
    env.reset(seed=0)
    for i in range(10):
        _, _, term, trunc, info = env.step(np.zeros(3, np.float32))
        assert not term
        assert trunc == (i == 9)
    assert FAILURES[info["failure"]] == "timeout" and not info["is_success"]


@pytest.mark.parametrize("bad", [[np.nan, 0, 0], [0, np.inf, 0], [0, 0, -np.inf]])
def test_non_finite_actions_raise(bad):
    env = gym.make("dyngrasp/CatchLow-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.array(bad, np.float32))


@pytest.mark.parametrize("shape", [(2,), (4,), (1, 3), ()])
def test_wrong_shape_actions_raise(shape):
    env = gym.make("dyngrasp/CatchLow-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape .* expected \(3,\)"):
        env.step(np.zeros(shape, np.float32))


def test_out_of_range_action_is_clipped_and_said():
    env = gym.make("dyngrasp/CatchLow-v0").unwrapped
    env.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _, _, _, _, info = env.step(np.array([-3.0, 0.0, 0.0], np.float32))
    assert info["action_clipped"] is True
    assert any("clipped" in str(w.message) for w in caught)
    # the clipped command is the largest allowed one, -max_palm_speed, for both palm-x servos
    m = env.model
    for name in ("palm_x_pos", "palm_x_vel"):
        assert env.data.ctrl[m.actuator(name).id] == -2.0
    _, _, _, _, info = env.step(np.array([-1.0, 0.0, 0.0], np.float32))
    assert info["action_clipped"] is False


def test_unknown_task_object_preset_and_reward_type_name_the_valid_ones():
    with pytest.raises(ValueError, match="valid tasks: catch-low, catch-high"):
        gym.make("dyngrasp/CatchLow-v0", task="catch-medium")
    with pytest.raises(ValueError, match="valid objects: shaker, bottle"):
        gym.make("dyngrasp/GraspExp-v0", object="mug")
    with pytest.raises(ValueError, match="valid objects: cuboid"):
        gym.make("dyngrasp/CatchLow-v0", object="bottle")
    with pytest.raises(ValueError, match="valid presets: none, default, hard"):
        gym.make("dyngrasp/CatchLow-v0", randomization="extreme")
    with pytest.raises(ValueError, match="valid fields: preset, object_mass_scale"):
        gym.make("dyngrasp/CatchLow-v0", randomization={"mass": (0.1, 0.2)})
    with pytest.raises(ValueError, match="valid: 'dense', 'sparse'"):
        gym.make("dyngrasp/CatchLow-v0", reward_type="shaped")
    with pytest.raises(ValueError, match="strategy 'grasp'"):
        gym.make("dyngrasp/CatchLow-v0", task="grasp-low")
    with pytest.raises(ValueError, match="object_mass must be a positive finite number"):
        gym.make("dyngrasp/CatchLow-v0", object_mass=float("nan"))


def test_bottle_variant_of_experiment_two():
    env = gym.make("dyngrasp/GraspExp-v0", object="bottle")
    _, info = env.reset(seed=0)
    assert info["object_mass"] == pytest.approx(0.3) and info["object_friction"] == pytest.approx(0.5)
    m = env.unwrapped.model
    assert m.body_mass[m.body("object").id] == pytest.approx(0.3)
    _, info = gym.make("dyngrasp/GraspExp-v0").reset(seed=0)
    assert info["object_mass"] == pytest.approx(0.5) and info["object_friction"] == pytest.approx(0.45)


def test_pickle_round_trip_gives_the_same_episode():
    env = gym.make("dyngrasp/GraspLow-v0", randomization="default")
    clone = pickle.loads(pickle.dumps(env))
    o1, _ = env.reset(seed=11)
    o2, _ = clone.reset(seed=11)
    np.testing.assert_array_equal(o1, o2)
    a = np.array([-0.3, 0.0, 0.1, -1.0], np.float32)
    for _ in range(20):
        np.testing.assert_array_equal(env.step(a)[0], clone.step(a)[0])


def test_async_vector_env_steps():
    envs = gym.make_vec("dyngrasp/CatchLow-v0", num_envs=2, vectorization_mode="async",
                        randomization="default")
    try:
        obs, infos = envs.reset(seed=[1, 2])
        assert obs.shape == (2, 25)
        assert not np.array_equal(obs[0], obs[1])  # different seeds, different (noisy, randomised) starts
        for _ in range(5):
            obs, rew, term, trunc, infos = envs.step(np.tile(np.array([-0.25, 0.0, 0.0], np.float32), (2, 1)))
        assert obs.shape == (2, 25) and rew.shape == (2,) and "phase" in infos
    finally:
        envs.close()


def test_servo_ctrlrange_is_the_action_scale_so_nothing_is_clamped_silently():
    env = gym.make("dyngrasp/CatchLow-v0", max_palm_spin=20.0, max_palm_speed=1.5).unwrapped
    m = env.model
    for k in ("pos", "vel"):
        assert tuple(m.actuator_ctrlrange[m.actuator(f"palm_rot_{k}").id]) == (-20.0, 20.0)
        assert tuple(m.actuator_ctrlrange[m.actuator(f"palm_x_{k}").id]) == (-1.5, 1.5)
    env.reset(seed=0)
    env.set_scene_state(palm_pose=(0.0, 0.05, 0.0), object_pose=(-0.5, 0.06, 1.5707963))
    for _ in range(3):
        env.step(np.array([0.0, 0.0, 1.0], np.float32))
    assert env.palm_state()[1][2] == pytest.approx(20.0, rel=0.05)  # the full 20 rad/s, not 12
