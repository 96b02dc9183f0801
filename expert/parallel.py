"""The evaluation layer's parallel runner (:mod:`dyngrasp_eval.parallel`), under the name the expert's
users and the docs have long imported it by."""

from dyngrasp_eval.parallel import (  # noqa: F401 - re-exported
    BACKENDS,
    SETTINGS,
    Backend,
    RunStats,
    SeedTask,
    check_backend,
    check_reachable,
    die_with_parent,
    ray_connect,
    run_seeds,
    shard,
)
