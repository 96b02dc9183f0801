"""Residual formulation: zero-initialised residual = base policy exactly, composition, critic burn-in."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import VecNormalize

from expert.baselines import SpinMatchPolicy, ZeroPolicy
from training.algos import CriticBurnIn, actor_parameters, build_model, load_config
from training.base_policy import BasePolicy, make_base_policy
from training.envs import (
    TEST_SEED0,
    VALIDATION_SEED0,
    EpisodeSeedWrapper,
    eval_test_seed,
    make_vec_env,
    train_seed,
    validation_seed,
)
from training.residual import ResidualActionWrapper

ENV = "dyngrasp/CatchLow-v0"
torch.set_num_threads(1)


def _residual_venv(env_id: str = ENV, seed: int = 7):
    venv = make_vec_env(
        env_id,
        [lambda k: validation_seed(seed + k)],
        randomization="hard",
        residual={"scale": 0.3, "include_base_action": True},
        base="spin_match",
    )
    return VecNormalize(venv, norm_reward=False)


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo", "tqc"])
def test_untrained_residual_policy_is_the_base_policy_exactly(algo: str) -> None:
    venv = _residual_venv()
    model = build_model(algo, venv, load_config(algo, ENV), residual=True, seed=0)
    # reference: the same episode with the scripted policy alone, on the bare env
    ref_env = gym.make(ENV, randomization="hard")
    ref_obs, ref_info = ref_env.reset(seed=validation_seed(7))
    ref = SpinMatchPolicy(ref_env)
    ref.reset(ref_obs, ref_info)
    obs = venv.reset()
    steps = 0
    while True:
        action, _ = model.predict(obs, deterministic=True)
        assert np.array_equal(action, np.zeros_like(action))
        ref_action = ref.act(ref_obs, ref_info)
        obs, _, dones, infos = venv.step(action)
        info = infos[0]
        assert np.array_equal(info["applied_action"], info["base_action"])
        assert np.array_equal(info["applied_action"], ref_action)
        ref_obs, _, te, tr, ref_info = ref_env.step(ref_action)
        steps += 1
        if dones[0]:
            assert te or tr
            assert info["is_success"] == ref_info["is_success"] and info["failure"] == ref_info["failure"]
            break
        assert np.array_equal(venv.get_original_obs()[0][:25], ref_obs)
    assert steps > 20


def test_wrapper_composes_clips_and_exposes_the_base_action() -> None:
    class Const:
        def reset(self, obs, info):
            self.n = 0

        def act(self, obs, info):
            return np.array([0.9, -0.5, 0.0], np.float32)

    env = ResidualActionWrapper(gym.make(ENV), Const(), scale=[0.5, 0.1, 0.2], include_base_action=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (28,) and env.observation_space.shape == (28,)
    assert np.array_equal(obs[25:], np.array([0.9, -0.5, 0.0], np.float32).astype(np.float64))
    _, _, _, _, info = env.step(np.array([1.0, 1.0, -1.0], np.float32))
    np.testing.assert_allclose(
        info["applied_action"], [1.0, -0.4, -0.2], rtol=0, atol=1e-7
    )  # 0.9 + 0.5 clipped
    assert not info["action_clipped"]  # the wrapper clipped, not the env
    plain = ResidualActionWrapper(
        gym.make(ENV), ZeroPolicy(gym.make(ENV).action_space), include_base_action=False
    )
    assert plain.reset(seed=0)[0].shape == (25,)
    with pytest.raises(ValueError, match="non-negative"):
        ResidualActionWrapper(gym.make(ENV), Const(), scale=-1.0)


def test_action_penalty_subtracts_the_residual_effort_from_the_env_reward() -> None:
    class Still:
        def reset(self, obs, info):
            pass

        def act(self, obs, info):
            return np.zeros(3, np.float32)

    residual = np.array([0.5, -1.0, 0.25], np.float32)
    ref, pen = gym.make(ENV), ResidualActionWrapper(gym.make(ENV), Still(), scale=0.2, action_penalty=0.1)
    ref.reset(seed=3), pen.reset(seed=3)
    for _ in range(5):
        _, r_ref, *_ = ref.step(0.2 * residual)
        _, r_pen, _, _, info = pen.step(residual)
        assert info["residual_penalty"] == pytest.approx(0.1 * (0.25 + 1.0 + 0.0625), rel=1e-6)
        assert r_pen == pytest.approx(r_ref - info["residual_penalty"], abs=1e-12)
    # a zero residual costs nothing: the zero-init check's returns still equal the base policy's
    _, _, _, _, info = pen.step(np.zeros(3, np.float32))
    assert info["residual_penalty"] == 0.0
    with pytest.raises(ValueError, match="action_penalty"):
        ResidualActionWrapper(gym.make(ENV), Still(), action_penalty=float("nan"))


def test_phase_gate_applies_the_residual_only_in_the_given_phases() -> None:
    """Outside ``phases`` the env receives the base action bit for bit and no penalty is charged; the
    gate the next step acts under is the last element of obs'; the trajectory until the gate first
    opens equals the base policy's alone."""
    from expert.policy import ExpertPolicy

    base_env, gated_env = gym.make(ENV), gym.make(ENV)
    ref = ExpertPolicy(base_env)
    env = ResidualActionWrapper(gated_env, ExpertPolicy(gated_env), scale=0.3, action_penalty=0.1,
                                phases=[1, 2])
    obs, info = env.reset(seed=0)
    assert obs.shape == (29,) and env.observation_space.shape == (29,)
    ref_obs, ref_info = base_env.reset(seed=0)
    ref.reset(ref_obs, ref_info)
    residual = np.array([1.0, -1.0, 1.0], np.float32)  # a large residual: visible wherever it acts
    opened = closed = False
    while True:
        gate = bool(obs[-1])
        assert gate == env.residual_active == (info["phase"] in (1, 2))
        obs, _, terminated, truncated, info = env.step(residual)
        closed |= not gate
        if gate:
            opened = True
            assert not np.array_equal(info["applied_action"], info["base_action"])
            assert info["residual_penalty"] == pytest.approx(0.1 * 3.0)
        else:
            assert np.array_equal(info["applied_action"], info["base_action"])
            assert info["residual_penalty"] == 0.0
        if not opened:  # still the expert's own trajectory
            ref_a = ref.act(ref_obs, ref_info)
            assert np.array_equal(info["applied_action"], ref_a)
            ref_obs, _, _, _, ref_info = base_env.step(ref_a)
            assert np.array_equal(obs[:25], ref_obs)
        if terminated or truncated:
            break
    assert opened and closed  # the gate was on in the rolling phase and off in the approach
    with pytest.raises(ValueError, match="phases"):
        ResidualActionWrapper(gym.make(ENV), ExpertPolicy(gym.make(ENV)), phases=[])
    with pytest.raises(ValueError, match="phases"):
        ResidualActionWrapper(gym.make(ENV), ExpertPolicy(gym.make(ENV)), phases=["roll"])


def test_critic_burn_in_freezes_the_actor_exactly_then_releases_it() -> None:
    venv = _residual_venv()
    cfg = load_config(
        "sac", ENV, overrides={"residual": {"hyperparams": {"learning_starts": 50, "batch_size": 32}}}
    )
    model = build_model("sac", venv, cfg, residual=True, seed=0)
    actor0 = [p.detach().clone() for p in actor_parameters(model)]
    critic0 = [p.detach().clone() for p in model.critic.parameters()]
    burn = CriticBurnIn(250)
    model.learn(200, callback=burn)
    assert model.num_timesteps == 200 and model._n_updates > 100
    assert all(torch.equal(a, p) for a, p in zip(actor0, actor_parameters(model), strict=True))
    assert not all(torch.equal(a, p) for a, p in zip(critic0, model.critic.parameters(), strict=True))
    model.learn(150, callback=CriticBurnIn(250), reset_num_timesteps=False)
    assert model.num_timesteps == 350
    assert not all(torch.equal(a, p) for a, p in zip(actor0, actor_parameters(model), strict=True))


def test_base_policy_registry() -> None:
    env = gym.make("dyngrasp/GraspLow-v0")
    for name in ("zero", "slide_under", "spin_match"):
        pol = make_base_policy(name, env)
        assert isinstance(pol, BasePolicy)
        obs, info = env.reset(seed=0)
        pol.reset(obs, info)
        assert env.action_space.contains(pol.act(obs, info))
    with pytest.raises(ValueError, match="unknown base policy"):
        make_base_policy("oracle", env)
    try:
        import expert.policy  # noqa: F401
    except ImportError:
        with pytest.raises(RuntimeError, match="expert.policy.ExpertPolicy"):
            make_base_policy("expert", env)


def test_seed_sets_are_disjoint_and_each_episode_is_reseeded() -> None:
    assert (
        train_seed(999, 9, 99_999)
        < VALIDATION_SEED0
        <= validation_seed(10**6 - 1)
        < TEST_SEED0
        == eval_test_seed(0)
    )
    with pytest.raises(ValueError):
        train_seed(1000, 0, 0)
    env = EpisodeSeedWrapper(gym.make(ENV, randomization="hard"), lambda k: train_seed(3, 0, k))
    masses = []
    for _ in range(3):
        _, info = env.reset()
        masses.append(info["object_mass"])
    assert env.episode == 3 and env.last_seed == train_seed(3, 0, 2)
    _, info = gym.make(ENV, randomization="hard").reset(seed=train_seed(3, 0, 1))
    assert info["object_mass"] == masses[1]


def test_untrained_residual_sac_on_the_expert_catches_exactly_as_the_expert() -> None:
    """Zero-init with the real base policy: on the nominal CatchLow episode the expert succeeds, and the
    untrained residual SAC applies the expert's actions bit for bit, so it succeeds too."""
    from expert.policy import ExpertPolicy

    venv = VecNormalize(make_vec_env(ENV, [lambda k: validation_seed(3 + k)], randomization="none",
                                     residual={"scale": 0.3, "include_base_action": True}, base="expert"),
                        norm_reward=False)
    model = build_model("sac", venv, load_config("sac", ENV), residual=True, seed=0)
    ref_env = gym.make(ENV)
    ref_obs, ref_info = ref_env.reset(seed=validation_seed(3))
    expert = ExpertPolicy(ref_env)
    expert.reset(ref_obs, ref_info)
    obs = venv.reset()
    while True:
        action, _ = model.predict(obs, deterministic=True)
        ref_action = expert.act(ref_obs, ref_info)
        obs, _, dones, infos = venv.step(action)
        assert np.array_equal(infos[0]["applied_action"], ref_action)
        ref_obs, _, te, tr, ref_info = ref_env.step(ref_action)
        if dones[0]:
            break
    assert infos[0]["is_success"] and ref_info["is_success"]


def test_the_expert_dead_reckons_the_executed_action_so_a_residual_offset_does_not_drift() -> None:
    """The env's servos integrate the commanded velocity (``intvelocity``). Told the applied action, the
    expert's dead-reckoned reference equals the env's actual servo reference under a constant residual
    (and its next command cancels the residual's offset); not told (the control), it is off by the
    integral of the residual."""
    from expert.policy import ExpertPolicy

    offset = np.array([0.3, 0.2, -0.4])  # action units, during the approach (phase 0)
    errs = {}
    for observe in (True, False):
        env = gym.make(ENV, randomization="none")
        u = env.unwrapped
        expert = ExpertPolicy(env)
        wrapper = ResidualActionWrapper(env, expert, scale=0.02, include_base_action=False)
        if not observe:
            wrapper._observe_applied = None
        wrapper.reset(seed=0)
        for _ in range(20):
            wrapper.step(offset)
        # the expert has already planned the next step: its reference leads the env's by that command
        errs[observe] = np.abs(expert._ref_dr - expert._last_v * u.dt - u.data.act[u._act])
    assert np.all(errs[True] < 1e-9)
    drift = 20 * 0.02 * offset * u.action_scale * u.dt  # what the residual added to the servo reference
    np.testing.assert_allclose(errs[False], np.abs(drift), rtol=0.05)


def test_the_expert_refuses_an_applied_action_it_cannot_integrate() -> None:
    from expert.policy import ExpertPolicy

    env = gym.make(ENV)
    expert = ExpertPolicy(env)
    obs, info = env.reset(seed=0)
    expert.reset(obs, info)
    with pytest.raises(RuntimeError, match="before act"):
        expert.observe_applied_action(np.zeros(3))
    expert.act(obs, info)
    with pytest.raises(ValueError, match="expected 3 finite values"):
        expert.observe_applied_action(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="expected 3 finite values"):
        expert.observe_applied_action(np.zeros(4))


@pytest.mark.parametrize(("estimate_state", "floor", "ceiling"), [(False, 16, 6), (True, 16, 20)])
def test_a_constant_residual_offset_drifts_the_grasp_expert_unless_it_observes_the_applied_action(
        estimate_state: bool, floor: int, ceiling: int) -> None:
    """GraspLow ``hard`` test seeds 0–39, a constant per-episode offset (sd 0.006 action units on the palm's
    x, z and spin) in the collide and roll phases. Measured, raw observation: the expert alone 34/40; with
    the offset, dead-reckoning the executed action 22/40, integrating only its own commands 2/40 (on 100
    seeds with other offsets: 77, 69 and 5). With the state estimator (shipped on for GraspLow), whose palm
    model integrates the same commands: 32/40 and 11/40 (its measurements pull part of the drift back)."""
    from expert.policy import ExpertPolicy

    env_id = "dyngrasp/GraspLow-v0"
    scores = {}
    for observe in (True, False):
        env = gym.make(env_id, randomization="hard")
        wrapper = ResidualActionWrapper(env, ExpertPolicy(env, estimate_state=estimate_state), scale=1.0,
                                        phases=[1, 2], include_base_action=False)
        if not observe:
            wrapper._observe_applied = None
        rng = np.random.default_rng(0)
        wins = 0
        for i in range(40):
            wrapper.reset(seed=eval_test_seed(i))
            offset = np.append(rng.normal(0.0, 0.006, 3), 0.0)  # the finger command untouched
            done = False
            while not done:
                _, _, te, tr, info = wrapper.step(offset)
                done = te or tr
            wins += bool(info["is_success"])
        scores[observe] = wins
    assert scores[True] >= floor and scores[False] <= ceiling, scores
    assert scores[True] - scores[False] >= 12, scores
