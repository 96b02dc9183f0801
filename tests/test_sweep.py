"""``dyngrasp sweep``: a two-trial grid on Ray Tune, each trial a run folder with its test evaluation, the
tables and the plot at the end; run again, it trains nothing twice; interrupted, it resumes (slow); a bad
config is named before Ray starts."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from dyngrasp.cli import main
from training import runs
from training.runs import read_run
from training.sweep import load_sweep, trial_name

pytest.importorskip("ray", reason="the ray extra")

SMALL = {"eval.freq": 0, "eval.episodes": 1, "checkpoint.freq": 0, "learning_starts": 64, "batch_size": 64,
         "residual.hyperparams.learning_starts": 64}
TWO_SEEDS = {"env": "catch-low", "residual": True, "base": "spin_match", "steps": 64, "set": SMALL,
             "grid": {"seed": [0, 1]}, "test_episodes": 2}


def _write(path: Path, doc: dict) -> Path:
    path.write_text(yaml.safe_dump(doc))
    return path


def _sweep(capsys, cfg: Path, out: Path) -> dict:
    rc = main(["sweep", str(cfg), "--out", str(out), "--workers", "2", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0, doc["errors"]
    return doc


def test_a_two_trial_sweep_writes_runs_tables_and_plot_and_resumes_without_retraining(tmp_path, capsys):
    cfg, out = _write(tmp_path / "two.yaml", TWO_SEEDS), tmp_path / "sweep"
    doc = _sweep(capsys, cfg, out)
    assert not doc["resumed"] and [t["trial"] for t in doc["trials"]] == ["seed=0", "seed=1"]
    for t in doc["trials"]:
        meta = read_run(t["run_dir"])  # a normal run folder: dyngrasp eval / compare / train --resume work
        assert meta["status"] == "done" and meta["timesteps"] == 64 and meta["seed"] == t["param/seed"]
        assert meta["config"]["learning_starts"] == 64 and meta["base"] == "spin_match"
        assert t["test_episodes"] == 2 and len(runs.test_eval_files(t["run_dir"])) == 1
    results = out / "results"
    assert (results / "learning_curve.png").stat().st_size > 0
    table = (results / "table.md").read_text()
    assert "| CatchLow-v0 | residual SAC | 2 |" in table  # the two seeds pooled into one row
    assert (results / "trials.md").read_text().count("| done |") == 2
    stamps = {t["trial"]: Path(t["run_dir"], "run.json").stat().st_mtime_ns for t in doc["trials"]}

    again = _sweep(capsys, cfg, out)
    assert again["resumed"] and [t["trial"] for t in again["trials"]] == ["seed=0", "seed=1"]
    for t in again["trials"]:  # nothing trained or evaluated twice
        assert Path(t["run_dir"], "run.json").stat().st_mtime_ns == stamps[t["trial"]]
        assert len(runs.test_eval_files(t["run_dir"])) == 1

    other = _write(tmp_path / "other.yaml", {**TWO_SEEDS, "steps": 128})
    assert main(["sweep", str(other), "--out", str(out)]) == 2
    assert "holds a sweep of another config" in capsys.readouterr().err


@pytest.mark.parametrize(("change", "message"), [
    ({"colour": "red"}, r"unknown key\(s\) \['colour'\]"),
    ({"env": "catch-medium"}, "env: .*catch-medium"),
    ({"grid": {"seed": []}}, "grid.seed must be a non-empty list"),
    ({"grid": {"seed": [0, 1000]}}, "seed 1000 must be an integer in 0..999"),
    ({"grid": {"algo": ["sac", "dqn"]}}, "algo 'dqn' is not one of"),
    ({"search": {"residual.scale": {"loguniform": [0.0, 0.1]}}}, "must be \\[lo, hi\\] with 0 < lo < hi"),
    ({"search": {"residual.scale": {"normal": [0, 1]}}}, "expected one of {loguniform, uniform, choice"),
    ({"test_episodes": -1}, "test_episodes must be an integer >= 0"),
])
def test_a_bad_sweep_config_is_named_before_any_trial(tmp_path, capsys, change, message):
    cfg = _write(tmp_path / "bad.yaml", {**TWO_SEEDS, **change})
    with pytest.raises(ValueError, match=message):
        load_sweep(cfg)
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "never")]) == 2
    assert not (tmp_path / "never").exists()


def test_trial_names_are_stable_and_sorted():
    assert trial_name({"seed": 1, "residual.scale": 0.030000001}) == "residual.scale=0.03,seed=1"


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_an_interrupted_sweep_resumes_the_unfinished_trial_from_its_checkpoint(tmp_path):
    # one trial at a time; the second is interrupted (SIGINT, as Ctrl-C) once it has a checkpoint. Tune
    # lets a running trial go on for ~10 s after the signal while it saves the experiment (Ray 2.61): the
    # trial must be longer than that on a fast machine, or it finishes (measured: 600 steps did)
    steps = 3000
    cfg = _write(tmp_path / "two.yaml", {**TWO_SEEDS, "steps": steps, "max_concurrent": 1, "test_episodes": 1,
                                         "set": {**SMALL, "checkpoint.freq": 100}})
    out = tmp_path / "sweep"
    env = {**os.environ, "MUJOCO_GL": "egl", "OPENBLAS_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "dyngrasp", "sweep", str(cfg), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    first, second = (out / "trials" / f"seed={s}" for s in (0, 1))
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and proc.poll() is None:
        done = [d for d in (first, second) if (d / "run.json").is_file() and read_run(d)["status"] == "done"]
        running = [d for d in (first, second) if d not in done and list((d / "checkpoints").glob("*state*"))]
        if len(done) == 1 and running:
            break
        time.sleep(0.2)
    else:
        proc.kill()
        pytest.fail(f"never saw one trial done and the other checkpointed: {proc.stderr.read()[-3000:]}")
    (finished,), (unfinished,) = done, running
    stamp = (finished / "run.json").stat().st_mtime_ns
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=180)
    assert read_run(unfinished)["status"] != "done"

    resumed = subprocess.run([*cmd, "--json"], env=env, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    doc = json.loads(resumed.stdout)
    assert doc["resumed"] and [t["status"] for t in doc["trials"]] == ["done", "done"]
    assert (finished / "run.json").stat().st_mtime_ns == stamp  # the finished trial was not trained again
    meta = read_run(unfinished)
    assert meta["timesteps"] == steps
    # the unfinished trial continued from a checkpoint (its second log folder starts past step 0)
    assert any(int(d.name.removeprefix("from_")) > 0 for d in (unfinished / "logs").iterdir())
