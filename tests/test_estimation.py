"""The state estimator (``expert.estimation``) against the true state of logged episodes.

The true state is the env's own (``palm_state()`` / ``object_state()``: MuJoCo's ``qpos``/``qvel`` at the
control step), the observation is what the expert saw, the command is the palm velocity the env executed
(the expert's float32 action times the action scale).
"""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.stats import chi2

import dyngrasp_env  # noqa: F401
from dyngrasp_env.envs.base import OBS_INDEX
from expert.estimation import CONFIG_PATH, STANDING, STRUCK, EstimatorSettings, StateEstimator
from expert.policy import ExpertPolicy


def _true_state(env: gym.Env) -> np.ndarray:
    u = env.unwrapped
    (pr, vr), (po, vo) = u.palm_state(), u.object_state()
    return np.concatenate([pr, vr, po, vo])


def _log(env_id: str, randomization, seed: int, policy: str = "expert") -> dict[str, np.ndarray]:
    """One episode: observations, executed palm velocity commands, true states."""
    env = gym.make(env_id, randomization=randomization)
    u = env.unwrapped
    obs, info = env.reset(seed=seed)
    pol = ExpertPolicy(env) if policy == "expert" else None
    if pol is not None:
        pol.reset(obs, info)
    rec = {"obs": [obs], "cmd": [], "true": [_true_state(env)]}
    done = False
    while not done:
        a = pol.act(obs, info) if pol is not None else np.zeros(env.action_space.shape, np.float32)
        obs, _, term, trunc, info = env.step(a)
        done = term or trunc or (policy == "zero" and len(rec["cmd"]) >= 99)
        rec["obs"].append(obs)
        rec["cmd"].append(np.asarray(a[:3], float) * u.action_scale)
        rec["true"].append(_true_state(env))
    env.close()
    return {k: np.array(v) for k, v in rec.items()}


def _filter(env_id: str, randomization, log: dict[str, np.ndarray]):
    """Run the estimator over a logged episode: estimates, covariances and phases per step."""
    env = gym.make(env_id, randomization=randomization)
    est = StateEstimator.for_env(env)
    env.close()
    est.reset(log["obs"][0])
    xs, Ps, phases = [est.state], [est.covariance], [est.phase]
    for obs, cmd in zip(log["obs"][1:], log["cmd"], strict=True):
        est.update(obs, cmd)
        xs.append(est.state)
        Ps.append(est.covariance)
        phases.append(est.phase)
    return np.array(xs), np.array(Ps), np.array(phases)


def _error(xs: np.ndarray, true: np.ndarray) -> np.ndarray:
    e = xs - true
    e[:, [2, 8]] = (e[:, [2, 8]] + np.pi) % (2 * np.pi) - np.pi
    return e


# ---------------------------------------------------------------------------------------------- settings
def test_shipped_settings_load_and_bad_settings_are_named():
    s = EstimatorSettings.load()
    assert s == EstimatorSettings.load(CONFIG_PATH)
    import yaml

    with open(CONFIG_PATH) as f:
        d = yaml.safe_load(f)
    with pytest.raises(ValueError, match="missing \\['impact_spin'\\]"):
        EstimatorSettings.from_dict({k: v for k, v in d.items() if k != "impact_spin"})
    with pytest.raises(ValueError, match="unknown \\['object_accel'\\]"):
        EstimatorSettings.from_dict({**d, "object_accel": [1, 1, 1]})
    with pytest.raises(ValueError, match="object_accel_sd"):
        EstimatorSettings.from_dict({**d, "object_accel_sd": [4.6, -5.3, 167.0]})
    with pytest.raises(ValueError, match="impact_position_sd"):
        EstimatorSettings.from_dict({**d, "impact_position_sd": [0.005, 0.005]})
    with pytest.raises(ValueError, match="servo_velocity_sd"):
        EstimatorSettings.from_dict({**d, "servo_velocity_sd": {"standing": [1, 1, 1]}})
    with pytest.raises(ValueError, match="impact_spin"):
        dataclasses.replace(s, impact_spin=math.nan)


def test_bad_input_is_named():
    env = gym.make("dyngrasp/CatchLow-v0", randomization="default")
    obs, _ = env.reset(seed=0)
    est = StateEstimator.for_env(env)
    with pytest.raises(RuntimeError, match="before reset"):
        est.update(obs, np.zeros(3))
    with pytest.raises(ValueError, match="shape"):
        est.reset(obs[:10])
    bad = obs.copy()
    bad[OBS_INDEX["object_x"]] = np.nan
    with pytest.raises(ValueError, match=f"non-finite entries at \\[{OBS_INDEX['object_x']}\\]"):
        est.reset(bad)
    est.reset(obs)
    with pytest.raises(ValueError, match="command"):
        est.update(obs, np.zeros(2))
    with pytest.raises(ValueError, match="command"):
        est.update(obs, [0.0, math.inf, 0.0])
    with pytest.raises(ValueError, match="pos_sd"):
        StateEstimator(0.01, -1e-3, 5e-3, (1, 1, 1), ((-1, -1, -1), (1, 1, 1)))
    with pytest.raises(ValueError, match="servo_ratio"):
        StateEstimator(0.01, 1e-3, 5e-3, (1, 0, 1), ((-1, -1, -1), (1, 1, 1)))
    env.close()


# ---------------------------------------------------------------------------------------------- the model
def test_measurement_jacobian_matches_finite_differences():
    est = StateEstimator(0.01, 5e-4, 5e-3, (66.7, 66.7, 50.0), ((-1, -0.05, -np.pi), (1, 0.6, np.pi)))
    obs = np.zeros(25)
    obs[OBS_INDEX["object_angle"]] = 1.2
    est.reset(obs)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.normal(0.0, [0.05] * 3 + [0.5, 0.5, 5.0] + [0.1, 0.1, 1.0] + [0.5, 0.5, 5.0])
        h0, H = est.measure(x)
        num = np.zeros_like(H)
        for j in range(12):
            d = np.zeros(12)
            d[j] = 1e-6
            num[:, j] = (est.measure(x + d)[0] - est.measure(x - d)[0]) / 2e-6
        np.testing.assert_allclose(H, num, atol=1e-7)


def test_standing_object_converges_as_one_over_sqrt_n():
    """Zero commands on the nominal scene with ``default``'s noise: palm and object stand still. With the
    object measured twice per step (its pose, and its pose relative to the palm, whose offset is itself
    estimated from the palm's pose) the posterior variance of its x is exactly (2/3) σ²/n, and the errors
    of 40 independent episodes are distributed as that says (NEES of the object pose: χ²(3·40))."""
    noisy = {"preset": "none", "obs_noise_pos": 5e-4, "obs_noise_vel": 5e-3}
    nees = []
    for seed in range(40):
        log = _log("dyngrasp/CatchLow-v0", noisy, seed, policy="zero")
        xs, Ps, phases = _filter("dyngrasp/CatchLow-v0", noisy, log)
        assert (phases == STANDING).all()
        if seed == 0:
            for n in (10, 50, 100):
                assert Ps[n - 1][6, 6] * n / 5e-4**2 == pytest.approx(2.0 / 3.0, rel=1e-3)
        e = _error(xs, log["true"])[-1, 6:9]
        nees.append(e @ np.linalg.solve(Ps[-1][6:9, 6:9], e))
    total = float(np.sum(nees))
    assert chi2.ppf(0.005, 3 * 40) < total < chi2.ppf(0.995, 3 * 40), total


def test_same_seed_gives_the_same_estimate():
    a = _log("dyngrasp/GraspLow-v0", "default", 5)
    b = _log("dyngrasp/GraspLow-v0", "default", 5)
    xa, Pa, _ = _filter("dyngrasp/GraspLow-v0", "default", a)
    xb, Pb, _ = _filter("dyngrasp/GraspLow-v0", "default", b)
    assert np.array_equal(xa, xb) and np.array_equal(Pa, Pb)


@pytest.mark.parametrize("preset", ["default", "hard"])
@pytest.mark.parametrize("env_id", ["dyngrasp/CatchHigh-v0", "dyngrasp/GraspLow-v0"])
def test_tracks_logged_expert_episodes_within_its_covariance(env_id, preset):
    """20 logged expert episodes (independent: one seed each): the normalised estimation error squared
    ``eᵀ P⁻¹ e`` of the object's pose at the last step before the strike, and of the whole state 20 steps
    after the strike and at the episode's end, summed over the episodes, within the two-sided 99.9 % band
    of χ²(dof · 20) (twelve such checks here: about 1 % of runs of a consistent filter fail one); and the
    estimate's pose errors are below half the observation's (in squares)."""
    m = 20
    nees = {"standing": [], "strike+20": [], "end": []}
    est_sq, obs_sq = 0.0, 0.0
    for seed in range(m):
        log = _log(env_id, preset, seed)
        xs, Ps, phases = _filter(env_id, preset, log)
        e = _error(xs, log["true"])
        struck = phases == STRUCK
        k = int(np.argmax(struck)) if struck.any() else len(xs)  # no strike at all: a palm that hit the table
        assert k > 0 and struck[k:].all()
        nees["standing"].append(e[k - 1, 6:9] @ np.linalg.solve(Ps[k - 1][6:9, 6:9], e[k - 1, 6:9]))
        for key, j in (("strike+20", k + 20), ("end", len(xs) - 1)):
            if k + 20 < len(xs):
                nees[key].append(e[j] @ np.linalg.solve(Ps[j], e[j]))
        raw = _error(log["obs"][:, :12], log["true"])
        pose = [0, 1, 2, 6, 7, 8]
        est_sq += float(np.sum(e[:, pose] ** 2))
        obs_sq += float(np.sum(raw[:, pose] ** 2))
    for key, v in nees.items():
        assert len(v) >= m - 3, (key, len(v))
        dof = (3 if key == "standing" else 12) * len(v)
        assert chi2.ppf(0.0005, dof) < sum(v) < chi2.ppf(0.9995, dof), (key, sum(v) / len(v))
    assert est_sq < 0.5 * obs_sq


def test_expert_estimator_follows_the_executed_command():
    """The expert's estimator dead-reckons the servo reference from the command the env executed: with a
    residual added to the expert's x action and reported through ``observe_applied_action`` its reference
    stays on the env's (``data.act``) to within the observation noise's σ/√n (after 10 steps); not
    reported, it drifts away."""
    errors = {}
    for observe in (True, False):
        env = gym.make("dyngrasp/GraspLow-v0", randomization="default")
        u = env.unwrapped
        pol = ExpertPolicy(env, estimate_state=True)
        obs, info = env.reset(seed=3)
        pol.reset(obs, info)
        rng = np.random.default_rng(0)
        worst = 0.0
        for k in range(60):
            a = pol.act(obs, info)  # the estimator has taken obs: its reference is the env's now
            if k >= 10:
                worst = max(worst, abs(float(pol._estimator.reference[0] - u.data.act[0])))
            a[0] = np.clip(a[0] + rng.normal(0.0, 0.01), -1.0, 1.0)  # on x: a drifting z hits the table
            if observe:
                pol.observe_applied_action(a)
            obs, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
        errors[observe] = worst
        env.close()
    assert errors[True] < 5e-4 and errors[False] > 5 * errors[True], errors
