"""dyngrasp_eval: what the expert and training both use to run and judge a policy.

The layer between the environments and the expert (``dyngrasp_env`` ← ``dyngrasp_eval`` ← ``expert`` ←
``training``): the policy protocol (:mod:`.policy`), seeded episodes and their summary with its Wilson
interval (:mod:`.episodes`), the seed scheme (:mod:`.seeds`), the Minari dataset writer and loader
(:mod:`.datasets`) and the parallel runner that spreads seeded episodes over local processes or Ray
(:mod:`.parallel`, with the Ctrl-C handling of :mod:`.interrupts`). It imports no solver and no learning
stack; Minari only where a dataset is written or read, Ray only on its backend.
"""

from dyngrasp_eval.episodes import EpisodeResult, RolloutSummary, run_episode, summarize, wilson_interval
from dyngrasp_eval.policy import Policy

__all__ = ["EpisodeResult", "Policy", "RolloutSummary", "run_episode", "summarize", "wilson_interval"]
