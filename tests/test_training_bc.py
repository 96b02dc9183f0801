"""Minari demonstrations (written in tmp_path), behaviour cloning, the spaces check and DAgger."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import VecNormalize

from training.algos import build_model, load_config
from training.bc import bc_train, collect_demos, dagger, imitation_loss, load_demos
from training.envs import make_vec_env, train_seed
from training.train import train

ENV = "dyngrasp/CatchLow-v0"
torch.set_num_threads(1)


@pytest.fixture()
def demos(tmp_path, monkeypatch) -> str:
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    collect_demos(ENV, "dyngrasp/catchlow/spinmatch-v0", 4, base="spin_match", randomization="hard")
    return "dyngrasp/catchlow/spinmatch-v0"


def _plain_model(algo: str = "sac"):
    venv = VecNormalize(
        make_vec_env(ENV, [lambda k: train_seed(0, 0, k)], randomization="hard"), norm_reward=False
    )
    return build_model(algo, venv, load_config(algo, ENV), residual=False, seed=0), venv


def test_dataset_roundtrip_and_spaces_check(demos: str) -> None:
    data = load_demos(demos, gym.make(ENV), ENV)
    assert data["episodes"] == 4 and data["observations"].shape[1] == 25 and data["actions"].shape[1] == 3
    assert len(data["observations"]) == len(data["actions"]) > 40
    with pytest.raises(ValueError, match="observation space"):
        load_demos(demos, gym.make("dyngrasp/GraspLow-v0"), "dyngrasp/GraspLow-v0")
    with pytest.raises(FileNotFoundError, match="not found"):
        load_demos("dyngrasp/none/missing-v0", gym.make(ENV))


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_bc_reduces_the_imitation_loss(demos: str, algo: str) -> None:
    data = load_demos(demos, gym.make(ENV))
    model, venv = _plain_model(algo)
    venv.obs_rms.update(data["observations"])
    before = imitation_loss(model, data["observations"], data["actions"], venv)
    losses = bc_train(model, data["observations"], data["actions"], venv, epochs=30, batch_size=64)
    assert losses[-1] < 0.5 * before
    assert losses[-1] == pytest.approx(imitation_loss(model, data["observations"], data["actions"], venv))


def test_dagger_aggregates_labelled_states(demos: str) -> None:
    data = load_demos(demos, gym.make(ENV))
    model, venv = _plain_model()
    hist = dagger(model, ENV, "spin_match", venv, iterations=2, episodes=2, data=data, epochs=5)
    assert [h["beta"] for h in hist] == [1.0, 0.5]
    assert hist[0]["samples"] > len(data["actions"]) and hist[1]["samples"] > hist[0]["samples"]
    assert np.isfinite(hist[-1]["loss"])


def test_bc_warm_start_in_train_and_wrong_dataset(demos: str, tmp_path) -> None:
    meta = train(
        ENV,
        tmp_path / "bc",
        algo="sac",
        steps=0,
        bc_dataset=demos,
        bc_epochs=10,
        base="spin_match",
        overrides={"eval": {"episodes": 2}},
        progress_bar=False,
        verbose=0,
    )
    assert meta["label"] == "BC from demos" and meta["bc"]["loss_after"] < meta["bc"]["loss_before"]
    assert (tmp_path / "bc" / "model.zip").is_file()
    with pytest.raises(ValueError, match="action space|observation space"):
        train(
            "dyngrasp/GraspLow-v0", tmp_path / "bad", steps=0, bc_dataset=demos, progress_bar=False, verbose=0
        )
    with pytest.raises(ValueError, match="from-scratch policy"):
        train(
            ENV,
            tmp_path / "res",
            residual=True,
            steps=0,
            bc_dataset=demos,
            base="spin_match",
            progress_bar=False,
            verbose=0,
        )
