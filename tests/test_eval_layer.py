"""The evaluation layer (dyngrasp_eval) is the one place the expert and training take their policy protocol,
Wilson interval, seed scheme and dataset code from, and its optional-hook protocols say what a policy has."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import dyngrasp_env  # noqa: F401 - registers the ids
import expert.demos
import expert.rollout
import training.bc
import training.compare
import training.envs
import training.evaluate
from dyngrasp_eval import datasets, episodes, seeds
from dyngrasp_eval.policy import ClosablePolicy, ObservesAppliedAction, Policy, SeededPolicy
from expert.policies import make_policy
from training.base_policy import BasePolicy


def test_the_expert_and_training_share_one_implementation_of_each():
    assert expert.rollout.wilson_interval is training.compare.wilson_interval is episodes.wilson_interval
    assert training.evaluate.wilson_interval is episodes.wilson_interval
    assert expert.rollout.Policy is BasePolicy is Policy
    assert training.envs.train_seed is seeds.train_seed and training.evaluate.seed_fn is seeds.seed_fn
    assert expert.demos.load_demos is training.bc.load_dataset is datasets.load_dataset
    assert training.bc.write_dataset is expert.demos.write_dataset is datasets.write_dataset


def test_the_seed_scheme_keeps_its_sets_apart():
    assert list(seeds.episode_seeds(5, 3)) == [5, 6, 7]
    assert seeds.train_seed(999, 9, 99_999) < seeds.validation_seed(0) < seeds.eval_test_seed(0)
    assert seeds.seed_fn("test")(4) == seeds.TEST_SEED0 + 4


def test_hook_protocols_tell_what_a_policy_has():
    env = gym.make("dyngrasp/CatchLow-v0")
    random, zero = make_policy("random", env, seed=0), make_policy("zero", env)
    assert isinstance(random, Policy) and isinstance(random, SeededPolicy)
    assert isinstance(zero, Policy) and not isinstance(zero, SeededPolicy)

    class Observer:
        def reset(self, obs, info):
            pass

        def act(self, obs, info):
            return np.zeros(env.action_space.shape)

        def observe_applied_action(self, action):
            self.seen = action

        def close(self):
            pass

    o = Observer()
    assert isinstance(o, Policy) and isinstance(o, ObservesAppliedAction) and isinstance(o, ClosablePolicy)
    assert not isinstance(zero, ObservesAppliedAction)
    env.close()
