"""The command line on a fresh clone (issue 36): an output folder is made, a bad --env-kwarg, --set key or
randomisation is named in one line before any work, progress goes to stderr, a DAgger run is called one,
an existing dataset names --overwrite, and every option has help text."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import dyngrasp_env  # noqa: F401
from dyngrasp.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "egl", "OPENBLAS_NUM_THREADS": "1"}
DICT = '{"preset": "default", "object_mass_scale": [0.9, 1.1]}'


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dyngrasp.cli", *args], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=300)


def test_plan_creates_the_plot_folder(tmp_path):
    r = _cli(["plan", "--task", "catch-low", "--plot", "out/plan.png"], tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert (tmp_path / "out" / "plan.png").stat().st_size > 0


@pytest.mark.parametrize(("flag", "value", "named", "not_named"), [
    ("--env-kwarg", "foo=1", "'foo'", "Traceback"),
    ("--env-kwarg", "reward_type=nonsense", "reward_type", "Traceback"),
    ("--set", "nonsense.key=1", "'nonsense'", "batch_size'"),
])
def test_a_bad_train_option_is_one_line_naming_it(tmp_path, capsys, flag, value, named, not_named):
    rc = main(["train", "--env", "catch-low", "--steps", "100", flag, value, "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert named in err and not_named not in err, err
    assert not (tmp_path / "r").exists()


def test_train_and_eval_draw_their_progress_on_stderr(tmp_path):
    r = _cli(["train", "--env", "catch-low", "--algo", "sac", "--steps", "60", "--out", "r",
              "--set", "eval.episodes=1", "--set", "learning_starts=10"], tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "step/s" in r.stderr or "60/60" in r.stderr, r.stderr[-2000:]
    assert "%" not in r.stdout and "━" not in r.stdout, r.stdout
    r = _cli(["eval", "--env", "catch-low", "--base", "zero", "--episodes", "2"], tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "2/2" in r.stderr and "ep" in r.stderr, r.stderr


def test_a_dagger_run_is_labelled_dagger():
    from training.train import default_label

    assert default_label("sac", False, False, 0, dagger=True) == "DAgger"
    assert default_label("sac", False, True, 1000, dagger=True) == "BC + DAgger + SAC"
    assert default_label("sac", False, True, 0) == "BC from demos"


@pytest.mark.parametrize("command", [
    ["rollout", "--env", "catch-low"],
    ["demos", "--env", "catch-low", "--episodes", "1", "--dataset-id", "dyngrasp/catch-low/x-v0"],
    ["eval", "--env", "catch-low", "--base", "zero"],
    ["train", "--env", "catch-low", "--out", "r"],
])
def test_every_subcommand_takes_a_randomization_dict_and_names_a_bad_one(command, capsys):
    a = build_parser().parse_args([*command, "--randomization", DICT])
    assert a.randomization == json.loads(DICT)
    with pytest.raises(SystemExit):
        build_parser().parse_args([*command, "--randomization", '{"object_mass_scale": 3}'])
    assert "object_mass_scale=3: expected a range [low, high]" in capsys.readouterr().err


def test_rollout_runs_with_a_randomization_dict(capsys):
    assert main(["rollout", "--env", "catch-low", "--episodes", "2", "--policy", "zero", "--no-progress",
                 "--randomization", DICT, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 2


@pytest.mark.parametrize(("override", "message"), [
    ({"object_mass_scale": 3}, r"object_mass_scale=3: expected a range \[low, high\]"),
    ({"object_mass_scale": "heavy"}, r"object_mass_scale='heavy': expected a range"),
    ({"obs_noise_pos": [0.0, 0.1]}, r"obs_noise_pos=\(0.0, 0.1\): expected one number"),
])
def test_gym_make_names_a_randomization_value_of_the_wrong_form(override, message):
    with pytest.raises(ValueError, match=message):
        gym.make("dyngrasp/CatchLow-v0", randomization=override)


def test_an_existing_dataset_names_overwrite_on_the_command_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    argv = ["demos", "--env", "catch-low", "--episodes", "1", "--policy", "zero", "--dataset-id",
            "dyngrasp/catch-low/x-v0"]
    assert main(argv) == 0
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "add --overwrite" in err and "overwrite=True" not in err, err


def test_every_option_has_help_text():
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    missing = [f"{name} {a.option_strings or a.dest}" for name, sp in sub.choices.items() for a in sp._actions
               if not a.help]
    assert not missing
