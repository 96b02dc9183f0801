"""benchmarks/tune_expert.py: its search options say what is wrong with them, ``--start`` / ``--space`` do
what they say, the Optuna search is reproducible from its seed, and it runs on Ray Tune's Optuna searcher
(one-episode searches on the nominal scene)."""

import importlib.util
import json
import re
from pathlib import Path

import pytest

pytest.importorskip("optuna", reason="the ray extra (Ray Tune, Optuna): pip install -e '.[ray]'")

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "tune_expert.py"


@pytest.fixture(scope="module")
def tune():
    spec = importlib.util.spec_from_file_location("tune_expert", _PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize(("args", "message"), [
    (["--space", "approach_speed=1.0:0.3"], "expected GAIN=LO:HI with 0 < LO < HI"),
    (["--space", "approach_speed=0.3"], "expected GAIN=LO:HI"),
    (["--space", "approach_sped=0.3:1.0"], "'approach_sped' is not an ExpertPolicy gain"),
    (["--start", "[1, 2]"], "expected a JSON object of gains"),
    (["--start", '{"closing_decl": 3.0}'], r"unknown gain\(s\) \['closing_decl'\]"),
    (["--space", "approach_speed=0.3:1.0", "--set", "approach_speed=0.5"], "outside the search space"),
    (["--trials", "0"], "--trials must be >= 1"),
    (["--ray-address", "auto"], "--backend local: a Ray address .* needs the ray backend"),
])
def test_bad_search_options_are_named(tune, capsys, args, message):
    with pytest.raises(SystemExit):
        tune.main(args)
    assert re.search(message, capsys.readouterr().err)


def test_start_is_the_first_trial_and_space_adds_a_gain(tune, tmp_path):
    start = {"approach_speed": 0.55, "closing_decel": 20.0}
    out = tmp_path / "trials.jsonl"
    row = tune.main(["--env", "dyngrasp/CatchLow-v0", "--randomization", "none", "--episodes", "1",
                     "--trials", "2", "--startup", "2", "--holdout", "1", "--seed", "1000",
                     "--space", "approach_speed=0.4:0.5", "--start", json.dumps(start), "--out", str(out)])
    trials = [json.loads(line) for line in out.read_text().splitlines()]
    # the start as given; searched gains it leaves out at the shipped policy's values
    shipped = {**tune.DEFAULT_GAINS, **tune.TUNED_GAINS["catch-low"]}
    assert trials[0]["kwargs"] == {**{k: shipped[k] for k in tune.SPACE}, **start}
    assert trials[0]["kwargs"]["closing_decel"] == 20.0 != shipped["closing_decel"]
    drawn = trials[1]["kwargs"]
    assert 0.4 <= drawn["approach_speed"] <= 0.5 and set(tune.SPACE) <= set(drawn)
    assert row["space"] == {"approach_speed": [0.4, 0.5]} and row["trials"] == 2


def _search(tune, tmp_path, name, *extra):
    out = tmp_path / f"{name}.jsonl"
    row = tune.main(["--env", "dyngrasp/CatchLow-v0", "--randomization", "none", "--episodes", "1",
                     "--trials", "4", "--startup", "2", "--holdout", "1", "--search-seed", "3",
                     "--out", str(out), *extra])
    return row, [json.loads(line) for line in out.read_text().splitlines()]


def test_the_optuna_search_is_reproducible_from_its_seed(tune, tmp_path):
    row_a, a = _search(tune, tmp_path, "a")
    row_b, b = _search(tune, tmp_path, "b")
    assert [t["kwargs"] for t in a] == [t["kwargs"] for t in b] and row_a == row_b
    assert len({json.dumps(t["kwargs"], sort_keys=True) for t in a}) == 4  # four different proposals
    assert row_a["search"] == {"sampler": "optuna TPE", "seed": 3, "startup": 2, "backend": "local"}
    for t in a:
        assert all(lo <= t["kwargs"][k] <= hi for k, (lo, hi) in tune.SPACE.items())


@pytest.mark.slow
def test_the_search_runs_on_ray_tunes_optuna_searcher(tune, tmp_path):
    pytest.importorskip("ray", reason="the ray extra")
    row, trials = _search(tune, tmp_path, "ray", "--backend", "ray", "--workers", "1",
                          "--ray-storage", str(tmp_path / "tune"))
    assert row["search"]["backend"] == "ray" and row["trials"] == len(trials) == 4
    assert len({json.dumps(t["kwargs"], sort_keys=True) for t in trials}) == 4
    for t in trials:
        assert all(lo <= t["kwargs"][k] <= hi for k, (lo, hi) in tune.SPACE.items())
    # the held-out re-score ran too, on the same backend: the best configuration's score on seed 0
    assert row["best"]["holdout"] in (0, 1) and row["current"]["holdout"] in (0, 1)
