"""What the docs say is what the code does (issue 36): the expert reads only PRIVILEGED_INFO from info and
the SB3 adapter gives it none; grasp-exp's friction figure is the computation's; MathJax ships with the
docs (no CDN)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import dyngrasp_env  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]


def _episode_actions(env: gym.Env, seed: int, act) -> np.ndarray:
    obs, info = env.reset(seed=seed)
    out, done = [], False
    while not done:
        a = act(obs, info, first=not out)
        out.append(a)
        obs, _, terminated, truncated, info = env.step(a)
        done = terminated or truncated
    return np.array(out)


def test_the_expert_reads_only_privileged_info_and_the_sb3_adapter_gives_it_none():
    pytest.importorskip("stable_baselines3", reason="the train extra")
    from expert.policy import PRIVILEGED_INFO, ExpertPolicy
    from expert.sb3 import SB3Policy

    env = gym.make("dyngrasp/CatchLow-v0", randomization="hard")
    expert = ExpertPolicy(env)

    def run(filter_info):
        def act(obs, info, first):
            if first:
                expert.reset(obs, filter_info(info))
            return expert.act(obs, filter_info(info))
        return _episode_actions(env, 3, act)

    full = run(lambda info: info)
    assert np.array_equal(run(lambda info: {k: info[k] for k in PRIVILEGED_INFO}), full)
    blind = run(lambda info: {})
    adapter = SB3Policy(env, lambda e: ExpertPolicy(e))
    via_sb3 = _episode_actions(env, 3, lambda obs, info, first: adapter.predict(
        obs, episode_start=np.array([first]) if first else None)[0])
    n = min(len(blind), len(via_sb3))
    assert n > 50 and np.allclose(via_sb3[:n], blind[:n], rtol=0, atol=1e-6)  # the expert without info
    obs, info = env.reset(seed=3)
    expert.reset(obs, {**info, "object_length": 0.5})  # what it reads from info is used ...
    assert expert._obj_len == 0.5
    adapter.predict(obs, episode_start=np.array([True]))  # ... and through the adapter the nominal size
    assert adapter._policies[0]._obj_len == env.unwrapped.nominal_params.object.length


def test_the_docs_friction_table_is_the_computation_plan_reports():
    script = ROOT / "benchmarks" / "sticking_friction.py"
    spec = importlib.util.spec_from_file_location("sticking_friction", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    shipped = (ROOT / "benchmarks/results/sticking_friction.md").read_text()
    assert shipped == mod.table(), "stale: python benchmarks/sticking_friction.py --md benchmarks/results"
    model = (ROOT / "docs/model.md").read_text()
    assert '--8<-- "benchmarks/results/sticking_friction.md"' in model
    assert "0.63 " not in model and "μ ≥ 0.6" not in model  # no hand-copied figure beside the table

    from expert.plan import plan

    res = plan("grasp-exp")
    row = next(r for r in shipped.splitlines() if r.startswith("| grasp-exp | shaker"))
    assert f"μ ≥ {row.split('|')[4].strip()}" in res.violated_constraint


def test_mathjax_ships_with_the_docs():
    cfg = yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=yaml.BaseLoader)
    scripts = cfg["extra_javascript"]
    assert not [s for s in scripts if "://" in s], scripts
    for s in scripts:
        assert (ROOT / "docs" / s).is_file(), s
    assert any(s.endswith("mathjax/tex-chtml.js") for s in scripts)
    fonts = ROOT / "docs/javascripts/mathjax/output/chtml/fonts/woff-v2"
    assert (fonts / "MathJax_Main-Regular.woff").is_file()
