"""Physics of the scene: real contacts knock the object over, success needs a soft catch, seeding."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import dyngrasp_env
from dyngrasp_env.envs.base import APPROACH, COLLIDE, FAILURES, HOLD, ROLL
from dyngrasp_env.randomization import PRESETS
from dyngrasp_env.show import slide_under_action

ENV_IDS = list(dyngrasp_env.ENV_IDS)


def _zeros(env):
    return np.zeros(env.action_space.shape, np.float32)


def _rollout(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, *_ = env.step(a)
        out.append(obs)
    return np.array(out)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_still_palm_leaves_the_object_standing(env_id):
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    start = env.unwrapped.object_state()[0]
    for _ in range(100):
        obs, _, term, trunc, info = env.step(_zeros(env))
        assert not term
    end, vel = env.unwrapped.object_state()
    assert abs(end[2] - math.pi / 2) < 1e-4  # still upright
    assert np.allclose(end[:2], start[:2], atol=1e-4) and np.abs(vel).max() < 1e-3
    assert info["phase"] == APPROACH and obs[21] == 0.0 and obs[22] == 1.0  # on the table, untouched


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_fast_palm_knocks_the_object_over(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    a = _zeros(env)
    a[0] = -0.5  # -1 m/s along the table
    spins, phases = [], []
    for i in range(100):
        if i == 15:
            a[0] = 0.0
        _, _, term, trunc, info = env.step(a)
        spins.append(env.unwrapped.object_state()[1][2])
        phases.append(info["phase"])
        if term or trunc:
            break
    pose = env.unwrapped.object_state()[0]
    assert min(spins) < -5.0  # the strike spins it towards the palm (Table I sign: γ̇_o < 0)
    assert abs(pose[2] - math.pi / 2) > 0.5  # it left the upright pose (may lean on the open finger)
    assert COLLIDE in phases and ROLL in phases


def test_strike_spin_matches_the_measured_scene():
    """docs/environments.md records ≈ -6.8 rad/s (0.5 m/s) and ≈ -14.5 rad/s (1 m/s) for a plain palm edge."""
    for speed, expected in ((0.5, -6.8), (1.0, -14.5)):
        env = gym.make("dyngrasp/CatchLow-v0").unwrapped
        env.reset(seed=0)
        # start the palm at the impact speed 2 cm in front of the object
        env.set_scene_state(palm_pose=(-0.08, 0.001, 0.0), object_pose=env.object_state()[0],
                            palm_velocity=(-speed, 0.0, 0.0))
        spin = 0.0
        for _ in range(6):
            env.step(np.array([-speed / 2.0, 0.0, 0.0], np.float32))
            spin = min(spin, env.object_state()[1][2])
        assert spin == pytest.approx(expected, rel=0.1)


def test_slide_under_lands_the_object_hard_and_fails():
    """A flat palm driven under the object gets it onto the palm but slams it: not a success."""
    env = gym.make("dyngrasp/CatchHigh-v0")
    _, info = env.reset(seed=0)
    for _ in range(150):
        _, _, term, trunc, info = env.step(slide_under_action(env, info["time"]))
        if term or trunc:
            break
    assert term and not info["is_success"]
    assert info["landed"] and info["landing_spin"] > 5.0
    assert FAILURES[info["failure"]] == "hard_landing" and info["phase"] == HOLD


def _place_on_palm(env, spin: float, tilt: float):
    """Raise the palm off the table and put the object just above it, lying along it."""
    u = env.unwrapped
    obj = u.params.object
    palm_z = 0.05
    # lying object: centroid over the palm, bottom face 1 mm above the palm's top face, tilted up
    # by `tilt` about its near end
    cx = 0.02 + obj.length / 2 * math.cos(tilt)
    cz = palm_z + u.params.palm.thickness + 0.001 + obj.thickness / 2 + obj.length / 2 * math.sin(tilt)
    u.set_scene_state(palm_pose=(0.0, palm_z, 0.0), object_pose=(cx, cz, tilt),
                      object_velocity=(0.0, 0.0, spin))


def test_an_object_set_down_gently_on_a_still_palm_is_a_success():
    env = gym.make("dyngrasp/CatchLow-v0")
    env.reset(seed=0)
    _place_on_palm(env, spin=0.0, tilt=0.0)
    for _ in range(60):
        _, reward, term, trunc, info = env.step(np.zeros(3, np.float32))
        if term or trunc:
            break
    assert term and info["is_success"] and FAILURES[info["failure"]] == "none"
    assert info["landed"] and info["landing_spin"] < 0.5
    assert reward > 9.0  # the dense reward's success bonus
    # held for hold_time (0.2 s) after landing, not before
    assert info["time"] >= 0.2


def test_an_object_falling_flat_at_speed_is_a_hard_landing():
    env = gym.make("dyngrasp/CatchLow-v0", reward_type="sparse")
    env.reset(seed=0)
    _place_on_palm(env, spin=-6.0, tilt=0.5)
    for _ in range(60):
        _, reward, term, trunc, info = env.step(np.zeros(3, np.float32))
        if term or trunc:
            break
    assert term and not info["is_success"] and FAILURES[info["failure"]] == "hard_landing"
    assert info["landing_spin"] > 2.0 and reward == 0.0
    assert info["peak_contact_force"] > 0.0


def test_soft_landing_tolerance_is_a_kwarg():
    env = gym.make("dyngrasp/CatchLow-v0", soft_landing_tol=50.0)
    env.reset(seed=0)
    _place_on_palm(env, spin=-6.0, tilt=0.5)
    for _ in range(100):
        _, _, term, trunc, info = env.step(np.zeros(3, np.float32))
        if term or trunc:
            break
    assert FAILURES[info["failure"]] != "hard_landing"


def test_grasp_success_needs_the_finger_on_the_object():
    env = gym.make("dyngrasp/GraspLow-v0", attitude_tol=10.0)  # ignore the target attitude here
    for finger, expect in ((-1.0, False), (1.0, True)):
        env.reset(seed=0)
        _place_on_palm(env, spin=0.0, tilt=0.0)
        for _ in range(80):
            _, _, term, trunc, info = env.step(np.array([0.0, 0.0, 0.0, finger], np.float32))
            if term or trunc:
                break
        assert info["is_success"] is expect
        assert bool(env.unwrapped._finger_contact()) is expect


def test_palm_driven_into_the_table_fails():
    env = gym.make("dyngrasp/CatchLow-v0")
    env.reset(seed=0)
    for _ in range(20):
        _, _, term, _, info = env.step(np.array([0.0, -0.2, 0.0], np.float32))
        if term:
            break
    assert term and FAILURES[info["failure"]] == "palm_hit_table"


def test_same_seed_same_trajectory_different_seed_differs():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.1, size=(60, 3)).astype(np.float32)
    actions[:, 1] = np.abs(actions[:, 1]) * 0.05
    env = gym.make("dyngrasp/CatchLow-v0", randomization="default")
    a = _rollout(env, actions, seed=5)
    b = _rollout(env, actions, seed=5)
    c = _rollout(env, actions, seed=6)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    # without randomisation physics is deterministic whatever the seed
    env = gym.make("dyngrasp/CatchLow-v0")
    np.testing.assert_array_equal(_rollout(env, actions, seed=1), _rollout(env, actions, seed=2))


@pytest.mark.parametrize("preset", ["default", "hard"])
def test_randomisation_presets_change_parameters_within_their_ranges(preset):
    cfg = PRESETS[preset]
    env = gym.make("dyngrasp/CatchLow-v0", randomization=preset)
    u = env.unwrapped
    nominal = u.nominal_params
    m = u.model
    seen = {"mass": [], "length": [], "friction": [], "table": [], "kp": [], "x": []}
    for seed in range(25):
        _, info = env.reset(seed=seed)
        p = u.params
        # the compiled model carries the sample
        assert m.body_mass[m.body("object").id] == pytest.approx(p.object.mass)
        assert m.geom_size[m.geom("object").id][0] == pytest.approx(p.object.length / 2)
        assert m.pair_friction[m.pair("palm_object").id][0] == pytest.approx(p.object.friction)
        assert m.pair_friction[m.pair("object_table").id][0] == pytest.approx(p.table_friction)
        assert m.actuator_gainprm[m.actuator("palm_x_pos").id][0] == pytest.approx(p.servo_kp[0])
        assert info["object_mass"] == pytest.approx(p.object.mass)
        x_obj = u.object_state()[0]
        assert x_obj[1] == pytest.approx(p.object.length / 2)  # standing on the table
        seen["mass"].append(p.object.mass / nominal.object.mass)
        seen["length"].append(p.object.length / nominal.object.length)
        seen["friction"].append(p.object.friction / nominal.object.friction)
        seen["table"].append(p.table_friction / nominal.table_friction)
        seen["kp"].append(p.servo_kp[0] / nominal.servo_kp[0])
        seen["x"].append(x_obj[0] - (-0.1 - p.object.thickness / 2))
    for key, rng in (("mass", cfg.object_mass_scale), ("length", cfg.object_size_scale),
                     ("friction", cfg.palm_friction_scale), ("table", cfg.table_friction_scale),
                     ("kp", cfg.servo_gain_scale), ("x", cfg.object_x_offset)):
        vals = np.array(seen[key])
        assert vals.min() >= rng[0] - 1e-12 and vals.max() <= rng[1] + 1e-12, key
        assert vals.max() - vals.min() > 0.3 * (rng[1] - rng[0]), key  # actually spread over the range


def test_no_randomisation_keeps_the_nominal_scene_and_restores_it():
    env = gym.make("dyngrasp/CatchLow-v0", object_mass=0.25, table_friction=0.7)
    _, info = env.reset(seed=0)
    m = env.unwrapped.model
    assert info["object_mass"] == pytest.approx(0.25)
    assert m.pair_friction[m.pair("object_table").id][0] == pytest.approx(0.7)
    o1, _ = env.reset(seed=1)
    o2, _ = env.reset(seed=2)
    np.testing.assert_array_equal(o1, o2)


def test_resting_contact_force_is_the_object_weight():
    """Mass is a real physical parameter: an object at rest on a still palm presses with m g."""
    for mass in (0.2, 0.45):
        env = gym.make("dyngrasp/CatchLow-v0", object_mass=mass, hold_time=10.0)
        env.reset(seed=0)
        _place_on_palm(env, spin=0.0, tilt=0.0)
        for _ in range(50):
            _, _, _, _, info = env.step(np.zeros(3, np.float32))
        assert info["contact_force"] == pytest.approx(mass * 9.81, rel=0.01)


def test_strike_spin_is_kinematic_not_mass_dependent():
    """The palm is position-servoed (the paper's m_r → ∞): the struck point moves with the palm, so
    the post-impact spin hardly depends on the object's mass (within 5 % over 0.2–0.45 kg)."""
    spins = []
    for mass in (0.2, 0.45):
        env = gym.make("dyngrasp/CatchLow-v0", object_mass=mass)
        env.reset(seed=0)
        s = 0.0
        for _ in range(15):
            env.step(np.array([-0.25, 0.0, 0.0], np.float32))
            s = min(s, env.unwrapped.object_state()[1][2])
        spins.append(s)
    assert spins[0] < -5.0 and spins[1] == pytest.approx(spins[0], rel=0.05)


def test_landing_needs_the_object_on_the_palm_not_just_parallel_to_it():
    """An object parallel to the palm but 3 cm above it has not landed until it comes down."""
    env = gym.make("dyngrasp/CatchLow-v0")
    env.reset(seed=0)
    u = env.unwrapped
    obj = u.params.object
    cz = 0.05 + u.params.palm.thickness + obj.thickness / 2 + 0.03
    u.set_scene_state(palm_pose=(0.0, 0.05, 0.0), object_pose=(0.02 + obj.length / 2, cz, 0.0))
    u._phase, u._first_contact_time = COLLIDE, float(u.data.time)  # as after a strike: landing watched
    _, _, _, _, info = env.step(np.zeros(3, np.float32))
    assert not info["landed"]  # parallel, 3 cm up: falling, not landed
    for _ in range(20):
        _, _, _, _, info = env.step(np.zeros(3, np.float32))
        if info["landed"]:
            break
    assert info["landed"] and info["landing_spin"] < 0.5
    assert info["time"] > 0.07  # ≈ free fall of 3 cm (78 ms)


def test_a_soft_landing_after_a_long_flight_is_not_a_fall():
    """``fell_off_palm`` counts the time without palm contact from the landing on, not from the last
    contact before it: a landing is declared up to ``landing_gap`` above the palm, so an object that
    flew for more than ``lost_contact_time`` and lands softly must not fail in the step it lands."""
    env = gym.make("dyngrasp/CatchLow-v0")
    env.reset(seed=0)
    u = env.unwrapped
    obj = u.params.object
    # thrown up from 7 mm above a still palm, tilted 0.1 rad and turning flat: ≈ 0.13 s of flight
    cz = 0.05 + u.params.palm.thickness + obj.thickness / 2 + 0.007
    u.set_scene_state(palm_pose=(0.0, 0.05, 0.0), object_pose=(0.02 + obj.length / 2, cz, 0.1),
                      object_velocity=(0.0, 0.6, -0.8))
    u._phase, u._first_contact_time = COLLIDE, float(u.data.time)  # as after a strike: landing watched
    last_contact, at_landing = 0.0, None
    for _ in range(80):
        _, _, term, trunc, info = env.step(np.zeros(3, np.float32))
        if info["landed"] and at_landing is None:
            at_landing = (info["time"] - last_contact, u._snap["c_po"], term)
        if u._snap["c_po"]:
            last_contact = info["time"]
        if term or trunc:
            break
    flight, touching, ended = at_landing
    assert flight > u.lost_contact_time and not touching and not ended  # the case: landed in the gap
    assert term and info["is_success"] and FAILURES[info["failure"]] == "none"
    assert info["landing_spin"] < 1.0


def test_an_object_knocked_onto_the_table_fails_once_it_has_lain_there_0_1_s():
    """fell_on_table needs the tipped object on the table, off the palm, for ``lost_contact_time``."""
    env = gym.make("dyngrasp/CatchLow-v0")
    u = env.unwrapped
    env.reset(seed=0)
    first_on_table = None
    for i in range(150):
        # strike at 0.5 m/s, then pull the palm back 20 cm, out of the object's way
        a = np.array([-0.25, 0.0, 0.0] if i < 18 else [1.0, 0.0, 0.0] if i < 30 else [0.0, 0.0, 0.0],
                     np.float32)
        _, _, term, trunc, info = env.step(a)
        sn = u._snap
        tipped = abs(sn["po"][2] - math.pi / 2) > 0.6
        if first_on_table is None and info["phase"] >= ROLL and sn["c_ot"] and not sn["c_po"] and tipped:
            first_on_table = info["time"]
        if term or trunc:
            break
    assert term and FAILURES[info["failure"]] == "fell_on_table" and not info["landed"]
    assert first_on_table is not None
    assert info["time"] - first_on_table >= u.lost_contact_time - 1e-9


def test_a_timeout_is_penalised_like_a_failure_so_never_striking_scores_below_a_failed_catch():
    # a still palm never strikes: the episode runs to the 1.5 s time limit
    env = gym.make("dyngrasp/CatchLow-v0")
    env.reset(seed=0)
    total, steps = 0.0, 0
    while True:
        _, reward, term, trunc, info = env.step(np.zeros(3, np.float32))
        total, steps = total + reward, steps + 1
        if term or trunc:
            break
    assert trunc and not term and FAILURES[info["failure"]] == "timeout"
    assert reward < -5.0  # the failure penalty on the truncating step
    # a hard landing (a failed catch) of the same scene ends with the same penalty, so the
    # timeout's return (−5 plus 1.5 s of approach cost) is not above a failed catch's −5 − …
    env.reset(seed=0)
    _place_on_palm(env, spin=-6.0, tilt=0.5)
    fail_total = 0.0
    while True:
        _, r, term, trunc, info = env.step(np.zeros(3, np.float32))
        fail_total += r
        if term or trunc:
            break
    assert FAILURES[info["failure"]] == "hard_landing" and r < -5.0
    assert total < fail_total
