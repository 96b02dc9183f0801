"""The seed scheme: every episode is reset with an explicit integer seed, so each episode's randomised
parameters and noise are a function of its seed alone.

**Runs of the expert and the baselines** (``dyngrasp rollout``, ``dyngrasp demos``, the benchmarks):
episode ``i`` of a run seeded ``s`` resets with ``s + i`` (:func:`episode_seeds`); a dataset's random-policy
reference score uses ``s + 10⁷ + i`` (:data:`REFERENCE_SEED_OFFSET`), away from the episodes it scores.

**Training and its evaluation** (:mod:`training`): three disjoint sets,

===========  ==========================================================  ===========================
set          seed of episode ``k`` of env ``j``                           used by
===========  ==========================================================  ===========================
train        ``run_seed · 10⁶ + j · 10⁵ + k``  (run_seed < 1000, k < 10⁵)  training rollouts, DAgger
validation   ``10⁹ + k``                                                 periodic evaluation (curves)
test         ``2 · 10⁹ + k``                                             final evaluation (tables)
===========  ==========================================================  ===========================

Validation uses the same episodes at every evaluation (common random numbers, so curves compare);
the test set is never seen during training or model selection.
"""

from __future__ import annotations

from collections.abc import Callable

VALIDATION_SEED0 = 1_000_000_000
TEST_SEED0 = 2_000_000_000
_TRAIN_RUN_STRIDE, _TRAIN_ENV_STRIDE = 1_000_000, 100_000
REFERENCE_SEED_OFFSET = 10_000_000
"""Episode ``i`` of a dataset's random-policy reference (Minari's ``ref_min_score``) of a run seeded ``s``
resets with ``s + REFERENCE_SEED_OFFSET + i``."""


def episode_seeds(seed: int, episodes: int) -> range:
    """The seeds of a run of ``episodes`` episodes seeded ``seed``: ``seed, seed + 1, …``."""
    return range(seed, seed + episodes)


def train_seed(run_seed: int, env_index: int, episode: int) -> int:
    """Seed of training episode ``episode`` of env ``env_index`` in the run seeded ``run_seed``."""
    if not (0 <= run_seed < 1000 and 0 <= env_index < 10 and 0 <= episode < _TRAIN_ENV_STRIDE):
        raise ValueError(
            f"training seed out of range: run_seed={run_seed} (<1000), env={env_index} (<10), "
            f"episode={episode} (<{_TRAIN_ENV_STRIDE})"
        )
    return run_seed * _TRAIN_RUN_STRIDE + env_index * _TRAIN_ENV_STRIDE + episode


def validation_seed(episode: int) -> int:
    """Seed of validation episode ``episode``."""
    return VALIDATION_SEED0 + episode


def eval_test_seed(episode: int) -> int:
    """Seed of test episode ``episode``."""
    return TEST_SEED0 + episode


def seed_fn(seed_set: str) -> Callable[[int], int]:
    """The held-out seeds by episode of ``seed_set`` (``"validation"`` or ``"test"``)."""
    if seed_set == "validation":
        return validation_seed
    if seed_set == "test":
        return eval_test_seed
    raise ValueError(
        f"unknown seed set {seed_set!r}; valid: 'validation', 'test' (training seeds are never "
        "used for evaluation)"
    )
