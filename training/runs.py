"""The layout of a training run directory, and loading a trained model with clear errors.

::

    DIR/run.json                      what was trained (env id, algo, residual, base, seed, config, ...)
    DIR/model.zip, vecnormalize.pkl   the final (or latest interrupted) model and normaliser
    DIR/best/                         the best model on the validation seeds
    DIR/checkpoints/rl_model_{N}_steps.zip, rl_model_{vecnormalize,replay_buffer,state}_{N}_steps.pkl
    DIR/evaluations.json              periodic validation results (the learning curve)
    DIR/test_eval.json                the first ``dyngrasp eval`` on the test seeds; later ones in
    DIR/test_eval.1.json, .2.json ...   (never overwritten; ``compare`` says which one it used)
    DIR/tb/                           TensorBoard logs;  DIR/progress.csv  SB3's CSV log
"""

from __future__ import annotations

import enum
import json
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

RUN_JSON = "run.json"
CKPT_DIR = "checkpoints"
PREFIX = "rl_model"
_CKPT_RE = re.compile(rf"^{PREFIX}_(\d+)_steps\.zip$")


class RunStatus(str, enum.Enum):
    """Where a training run stands (``run.json``'s ``status``); equal to and printed as its value."""

    CREATED = "created"
    RUNNING = "running"
    DONE = "done"
    """It reached its ``steps``."""
    STOPPED = "stopped"
    """Learning returned before ``steps`` (a callback stopped it)."""
    INTERRUPTED = "interrupted"
    """Ctrl-C: resumable from its last complete checkpoint."""

    def __str__(self) -> str:
        return self.value


@dataclass
class ResidualSpec:
    """The residual action of a residual run (the config's ``residual`` section;
    :class:`training.residual.ResidualActionWrapper`)."""

    scale: float = 0.3
    include_base_action: bool = True
    action_penalty: float = 0.0
    phases: list[int] | None = None
    """The env phases (:class:`~dyngrasp_env.vocabulary.Phase` values) the residual acts in; ``None``: all."""


_RUN_KEYS = ("env_id", "algo", "seed", "steps", "randomization", "residual", "base", "base_kwargs",
             "env_kwargs", "bc_dataset", "dagger_iterations", "label", "config", "status", "timesteps", "bc",
             "throughput", "evaluations")


@dataclass
class RunSpec:
    """What a training run is and where it stands: ``run.json``, read and written with the run folder.

    Written when the run is created (:func:`training.train.train`), updated as it runs; ``bc`` (the warm
    start's losses), ``throughput`` and ``evaluations`` once they exist. Keys it does not know (a newer
    version's) are kept in ``extra`` and written back."""

    env_id: str
    algo: str
    seed: int
    steps: int
    randomization: Any
    residual: ResidualSpec | None
    base: str
    label: str
    config: dict[str, Any]
    """The algorithm's config (``training/configs/<algo>.yaml`` with the run's overrides)."""
    base_kwargs: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    bc_dataset: str | None = None
    dagger_iterations: int = 0
    status: RunStatus = RunStatus.CREATED
    timesteps: int = 0
    bc: dict[str, Any] | None = None
    throughput: dict[str, Any] | None = None
    evaluations: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n_envs(self) -> int:
        """Training envs stepped together (the config's ``n_envs``, default 1)."""
        return int(self.config.get("n_envs", 1))

    def residual_dict(self) -> dict[str, Any] | None:
        """The residual settings as :func:`training.envs.make_vec_env` takes them (``None``: from scratch)."""
        return None if self.residual is None else asdict(self.residual)

    def to_json(self) -> dict[str, Any]:
        """``run.json``'s content, its keys in their order (``bc``, ``throughput``, ``evaluations`` once
        set)."""
        d: dict[str, Any] = {}
        for k in _RUN_KEYS:
            v = self.residual_dict() if k == "residual" else getattr(self, k)
            if v is None and k in ("bc", "throughput", "evaluations"):
                continue
            d[k] = v.value if isinstance(v, RunStatus) else v
        return {**d, **self.extra}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> RunSpec:
        kw = {k: d[k] for k in _RUN_KEYS if k in d}
        if kw.get("residual") is not None:
            kw["residual"] = ResidualSpec(**kw["residual"])
        kw["status"] = RunStatus(kw.get("status", RunStatus.CREATED))
        return cls(**kw, extra={k: v for k, v in d.items() if k not in _RUN_KEYS})

    @classmethod
    def read(cls, run_dir: str | Path) -> RunSpec:
        """The spec of the run in ``run_dir`` (:func:`read_run`'s errors)."""
        return cls.from_json(read_run(run_dir))

    def write(self, run_dir: str | Path) -> None:
        """Write ``run.json`` into ``run_dir`` (atomically)."""
        write_json(Path(run_dir) / RUN_JSON, self.to_json())


def read_run(run_dir: str | Path) -> dict[str, Any]:
    """``run.json`` of ``run_dir``; ``FileNotFoundError`` with what is missing otherwise."""
    path = Path(run_dir) / RUN_JSON
    if not Path(run_dir).is_dir():
        raise FileNotFoundError(f"run directory {run_dir} does not exist")
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a training run: {RUN_JSON} is missing")
    with open(path) as f:
        return json.load(f)


TEST_EVAL = "test_eval.json"
_TEST_EVAL_RE = re.compile(r"^test_eval(?:\.(\d+))?\.json$")


def test_eval_files(run_dir: str | Path) -> list[Path]:
    """The test evaluations of a run or base-policy result directory, oldest first."""
    d = Path(run_dir)
    found = []
    if d.is_dir():
        for p in d.iterdir():
            m = _TEST_EVAL_RE.match(p.name)
            if m:
                found.append((int(m.group(1) or 0), p))
    return [p for _, p in sorted(found)]


def write_test_eval(run_dir: str | Path, result: dict[str, Any]) -> Path:
    """Write a test evaluation under the first free name (``test_eval.json``, then ``test_eval.1.json``, ...):
    a smoke test never replaces an earlier evaluation."""
    d = Path(run_dir)
    d.mkdir(parents=True, exist_ok=True)
    k = 0
    while True:
        path = d / (TEST_EVAL if k == 0 else f"test_eval.{k}.json")
        try:
            with open(path, "x"):  # claims the name atomically: two evals at once get two names
                pass
        except FileExistsError:
            k += 1
            continue
        write_json(path, result)
        return path


def write_json(path: str | Path, obj: Any) -> None:
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=2, default=_jsonable)
    tmp.replace(path)


def _jsonable(x: Any) -> Any:
    if hasattr(x, "tolist"):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def check_env_id(spec: RunSpec, env_id: str | None, run_dir: str | Path) -> None:
    """Refuse a model trained for one env id on another (spaces may even agree: CatchLow/CatchHigh)."""
    if env_id is not None and spec.env_id != env_id:
        raise ValueError(
            f"the model in {run_dir} was trained on {spec.env_id}, not {env_id}; "
            f"evaluate it with --env {spec.env_id} or train one for {env_id}"
        )


def checkpoints(run_dir: str | Path) -> dict[int, Path]:
    """Env steps → model zip of every checkpoint in ``run_dir/checkpoints``."""
    d = Path(run_dir) / CKPT_DIR
    out = {}
    if d.is_dir():
        for p in d.iterdir():
            m = _CKPT_RE.match(p.name)
            if m:
                out[int(m.group(1))] = p
    return dict(sorted(out.items()))


def complete_checkpoints(run_dir: str | Path) -> list[int]:
    """Env-step counts of the checkpoints that were written to the end: their state file, written last and
    atomically (:class:`training.train.RunCheckpointCallback`), exists. A run killed while it saved one has
    its model or replay buffer without the state file: that checkpoint is not resumable."""
    return [n for n in checkpoints(run_dir) if checkpoint_files(run_dir, n)["state"].is_file()]


def checkpoint_files(run_dir: str | Path, steps: int) -> dict[str, Path]:
    d = Path(run_dir) / CKPT_DIR
    return {
        "model": d / f"{PREFIX}_{steps}_steps.zip",
        "vecnormalize": d / f"{PREFIX}_vecnormalize_{steps}_steps.pkl",
        "replay_buffer": d / f"{PREFIX}_replay_buffer_{steps}_steps.pkl",
        "state": d / f"{PREFIX}_state_{steps}_steps.pkl",
    }


def model_files(run_dir: str | Path, which: str | int = "final") -> dict[str, Path]:
    """Paths of a model and its normaliser: ``final``, ``best``, ``latest`` (complete) checkpoint or a step
    count."""
    run_dir = Path(run_dir)
    if which == "final":
        files = {"model": run_dir / "model.zip", "vecnormalize": run_dir / "vecnormalize.pkl"}
    elif which == "best":
        files = {
            "model": run_dir / "best" / "model.zip",
            "vecnormalize": run_dir / "best" / "vecnormalize.pkl",
        }
    else:
        ckpts = checkpoints(run_dir)
        if not ckpts:
            raise FileNotFoundError(f"no checkpoint in {run_dir / CKPT_DIR}")
        if which == "latest":
            complete = complete_checkpoints(run_dir)
            if not complete:
                raise FileNotFoundError(f"no complete checkpoint in {run_dir / CKPT_DIR} (the run stopped "
                                        f"while it wrote its first, {min(ckpts)} steps)")
        steps = max(complete) if which == "latest" else int(which)
        if steps not in ckpts:
            raise FileNotFoundError(
                f"no checkpoint at {steps} steps in {run_dir / CKPT_DIR}; available: {list(ckpts)}"
            )
        files = checkpoint_files(run_dir, steps)
    if not files["model"].is_file():
        raise FileNotFoundError(f"checkpoint {files['model']} is missing (run {run_dir}, model {which!r})")
    return files
