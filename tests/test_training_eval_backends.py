"""``dyngrasp eval`` on workers: a trained run's and a base policy's held-out episodes are the same, episode
for episode, in this process, on 2 local workers and on a Ray with 2 CPUs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from dyngrasp.cli import main
from expert.parallel import Backend
from training import runs
from training.evaluate import evaluate_base, evaluate_run
from training.train import train

pytest.importorskip("ray", reason="the ray extra")
ENV = "dyngrasp/CatchLow-v0"
torch.set_num_threads(1)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "res"
    train(ENV, out, algo="sac", residual=True, steps=200, seed=4, base="spin_match", progress_bar=False,
          verbose=0, overrides={"eval": {"freq": 0, "episodes": 1}, "checkpoint": {"freq": 0},
                                "learning_starts": 64, "batch_size": 64,
                                "residual": {"burn_in_steps": 0, "phases": None, "scale": 0.3,
                                             "hyperparams": {"learning_starts": 64, "batch_size": 64}}})
    return out


def test_a_runs_evaluation_is_the_same_on_any_backend(run_dir: Path) -> None:
    here = evaluate_run(run_dir, ENV, n_episodes=5, write=False)
    local2 = evaluate_run(run_dir, ENV, n_episodes=5, write=False, backend=Backend("local", 2))
    on_ray = evaluate_run(run_dir, ENV, n_episodes=5, write=False, backend=Backend("ray", 2))
    assert [e["seed"] for e in here["per_episode"]] == [2_000_000_000 + k for k in range(5)]
    assert local2["per_episode"] == here["per_episode"] == on_ray["per_episode"]
    assert here["timesteps"] == local2["timesteps"] == on_ray["timesteps"] == 200
    assert on_ray["parallel"]["backend"] == "ray" and on_ray["parallel"]["retried_episodes"] == 0
    assert "parallel" not in here
    # the trained residual acts (scale 0.3, every phase): its episodes are not the base policy's
    base = evaluate_base(ENV, "spin_match", 5, "hard", seed_set="test")
    assert base["per_episode"] != here["per_episode"]


def test_a_base_policys_evaluation_is_the_same_on_ray_through_the_cli(tmp_path: Path, capsys) -> None:
    here = evaluate_base(ENV, "spin_match", 4, "hard", seed_set="validation")
    rc = main(["eval", "--env", ENV, "--base", "spin_match", "--episodes", "4", "--seed-set", "validation",
               "--out", str(tmp_path / "base"), "--backend", "ray", "--workers", "2", "--json",
               "--per-episode"])
    assert rc == 0
    (written,) = runs.test_eval_files(tmp_path / "base")
    doc = json.loads(capsys.readouterr().out)
    assert doc["per_episode"] == here["per_episode"] and doc["written_to"] == str(written)
