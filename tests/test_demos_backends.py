"""A demonstration dataset is the same, bit for bit, whatever runs its episodes: 1 local worker, 2 local
workers, or a Ray started for the run with 2 CPUs (through the CLI, ``--json``); ``dyngrasp rollout`` on Ray
gives the same episodes as in this process; bad backend flags are refused before any work."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_cli_json import dyngrasp, one_document

from dyngrasp.cli import main
from expert.demos import episode_differences, generate_demos, load_demos
from expert.episode_tasks import PolicyEpisodes, evaluate_on
from expert.parallel import Backend
from expert.policies import make_policy
from expert.rollout import evaluate

pytest.importorskip("ray", reason="the ray extra")

ENV, N, SEED = "dyngrasp/CatchLow-v0", 4, 21
FIELDS = ("observations", "actions", "rewards", "terminations", "truncations")


def _assert_same_episodes(a, b) -> None:
    assert a.total_episodes == b.total_episodes == N and a.total_steps == b.total_steps
    assert episode_differences(a, b) == []
    for ea, eb in zip(a.iterate_episodes(), b.iterate_episodes(), strict=True):  # the helper's work, by hand
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(ea, name), getattr(eb, name), err_msg=name)
        for key in ea.infos:
            np.testing.assert_array_equal(ea.infos[key], eb.infos[key], err_msg=f"infos[{key!r}]")


@pytest.mark.parametrize("policy", ["random", pytest.param("expert", marks=pytest.mark.slow)])
def test_local_1_local_2_and_ray_2_cpus_write_the_same_dataset(tmp_path, monkeypatch, policy):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    kw = dict(seed=SEED, randomization="default", policy=policy, progress=False, code_permalink="test")
    r1 = generate_demos(ENV, N, "dyngrasp/catch-low/local1-v0", backend=Backend("local", 1), **kw)
    r2 = generate_demos(ENV, N, "dyngrasp/catch-low/local2-v0", backend=Backend("local", 2), **kw)
    proc = dyngrasp(["demos", "--env", ENV, "--episodes", str(N), "--seed", str(SEED), "--randomization",
                     "default", "--dataset-id", "dyngrasp/catch-low/ray2-v0", "--policy", policy, "--backend",
                     "ray", "--workers", "2", "--code-permalink", "test", "--json"], tmp_path)
    r3 = one_document(proc)
    assert (r1.backend, r2.backend, r3["backend"]) == ("local", "local", "ray")
    assert (r1.workers, r2.workers, r3["workers"]) == (1, 2, 2)
    assert r1.retried_episodes == r2.retried_episodes == r3["retried_episodes"] == 0
    assert r1.successes == r2.successes == r3["successes"] and r1.transitions == r3["transitions"]
    local1 = load_demos("dyngrasp/catch-low/local1-v0")
    _assert_same_episodes(local1, load_demos("dyngrasp/catch-low/local2-v0"))
    _assert_same_episodes(local1, load_demos("dyngrasp/catch-low/ray2-v0"))
    # not a vacuous comparison: randomised episodes differ from each other, and another seed's dataset differs
    eps = list(local1.iterate_episodes())
    assert not np.array_equal(eps[0].observations[0], eps[1].observations[0])
    generate_demos(ENV, N, "dyngrasp/catch-low/other-v0", **{**kw, "seed": SEED + 1})
    other = episode_differences(local1, load_demos("dyngrasp/catch-low/other-v0"))
    assert "episode 0: observations" in other and "episode 0: infos['object_mass']" in other


def test_rollout_on_ray_gives_the_episodes_of_this_process(tmp_path):
    here, results = evaluate(ENV, lambda e: make_policy("slide-under", e), N, seed=SEED, randomization="hard",
                             progress=False)
    proc = dyngrasp(["rollout", "--env", ENV, "--episodes", str(N), "--seed", str(SEED), "--randomization",
                     "hard", "--policy", "slide-under", "--backend", "ray", "--workers", "2", "--json",
                     "--no-progress"], tmp_path)
    doc = one_document(proc)
    assert doc["parallel"]["backend"] == "ray" and doc["parallel"]["retried_episodes"] == 0
    for key in ("successes", "failures", "landing_spin_median", "peak_force_p90", "mean_return"):
        assert doc[key] == json.loads(json.dumps(here.to_dict()[key])), key
    task = PolicyEpisodes(ENV, "slide-under", "hard")
    _, results2, stats = evaluate_on(task, N, SEED, Backend("local", 2), progress=False)
    assert [r.landing_spin for r in results2] == [r.landing_spin for r in results] and stats.workers == 2


@pytest.mark.parametrize(("args", "message"), [
    (["--ray-address", "auto"], "--ray-address auto: a Ray address ('auto') needs the ray backend"),
    (["--backend", "ray", "--ray-address", "head node"], "invalid Ray address 'head node'"),
    (["--backend", "ray", "--ray-address", "127.0.0.1:1"], "cannot reach the Ray cluster at '127.0.0.1:1'"),
    (["--backend", "spark"], "argument --backend: invalid choice: 'spark'"),
    (["--workers", "0"], "argument --workers: must be >= 1, got 0"),
    (["--backend", "ray", "--video", "x.mp4"], "--video runs in this process only"),
])
def test_bad_backend_flags_are_named(capsys, args, message):
    try:
        rc = main(["rollout", "--env", ENV, "--episodes", "1", "--no-progress", *args])
    except SystemExit as e:  # argparse's own errors
        rc = e.code
    out, err = capsys.readouterr()
    assert rc == 2 and message in err, err[-2000:]
    assert "success" not in out  # no episode ran
