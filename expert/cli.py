"""The expert's subcommands of ``dyngrasp`` (:mod:`dyngrasp.cli` registers them through :func:`register`):

    dyngrasp plan --task catch-low [--solver ipopt] [--contact-model pinned|flight] [--jit auto|on|off]
        [--plot FILE] [--json]
    dyngrasp rollout --env dyngrasp/CatchLow-v0 --episodes 20 --seed 0 [--randomization default]
                     [--policy expert|open-loop|slide-under|random|spin-match|zero] [--video FILE] [--json]
                     [--backend local|ray] [--workers K] [--ray-address ADDR]
    dyngrasp demos --env dyngrasp/CatchLow-v0 --episodes 50 --dataset-id dyngrasp/catch-low/expert-v0
                   [--randomization default] [--workers 2] [--only-success] [--backend ray [--ray-address A]]
    dyngrasp demo [--out out/demo]

Each is an entry of :data:`COMMANDS` (name → (add_arguments, run, help)).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dyngrasp_env.tasks import TASKS, get_task, resolve_env_id
from dyngrasp_env.vocabulary import PlanStatus

from .cli_args import (
    RANDOMIZATION_HELP,
    SEED,
    add_backend_arguments,
    backend_from_args,
    check_output_dir,
    check_output_file,
    integer,
    randomization,
    real,
)
from .cli_output import print_json
from .demos import DatasetExistsError, generate_demos
from .episode_tasks import PolicyEpisodes, evaluate_on
from .ocp import CONTACT_MODELS
from .plan import plan
from .policies import POLICIES, make_policy
from .rollout import evaluate
from .solver import SolverOptions

POLICY_HELP = "who acts: the expert (default), a baseline (open-loop, slide-under, ...), random or zero"


def _add_plan(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", required=True, help=f"one of: {', '.join(TASKS)}")
    p.add_argument("--object", default=None, help="object of the task (grasp-exp: shaker, bottle)")
    p.add_argument("--solver", choices=("ftcddp", "ipopt"), default="ftcddp",
                   help="FT-CDDP (this project's solver) or IPOPT on the same transcription")
    p.add_argument("--contact-model", choices=CONTACT_MODELS, default="pinned",
                   help="pinned: the paper's roll about the palm's edge; flight: the measured strike, a free "
                        "flight and a landing guard (solved with --solver ipopt)")
    p.add_argument("--impact-speed", type=real(0.0, strict=True), default=None,
                   help="override Table I's |ẋ_r| at impact (m/s, > 0)")
    p.add_argument("--max-iterations", type=integer(1), default=None, help="solver iterations (>= 1)")
    p.add_argument("--jit", choices=("auto", "on", "off"), default="auto",
                   help="FT-CDDP: evaluate the OCP's compiled code (on: compile it if not cached, once per "
                        "machine, ~1 min; auto: if cached; off: casadi's VM); the results are identical")
    p.add_argument("--verbose", action="store_true", help="FT-CDDP: the iteration table on stderr")
    p.add_argument("--plot", default=None, metavar="FILE", help="write Fig. 3/4/5-style plots (PNG/PDF)")
    p.add_argument("--json", action="store_true", help="print a JSON object on stdout (summary on stderr)")


def _run_plan(a: argparse.Namespace) -> int:
    try:
        task = get_task(a.task)
    except ValueError as e:
        print(f"dyngrasp plan: {e}", file=sys.stderr)
        return 2
    jit = {"auto": "auto", "on": True, "off": False}[a.jit]
    if a.plot:
        check_output_file(a.plot, "--plot", _plot_formats())  # before the solve, which can take a while
    try:
        res = plan(task, solver=a.solver, object_name=a.object, impact_speed=a.impact_speed,
                   max_iterations=a.max_iterations, jit=jit, options=SolverOptions(verbose=a.verbose),
                   contact_model=a.contact_model)
    except ValueError as e:
        print(f"dyngrasp plan: {e}", file=sys.stderr)
        return 2
    out = sys.stderr if a.json else sys.stdout
    print(res.summary(), file=out)
    if a.plot and res.status == PlanStatus.CONVERGED:
        from .plotting import plot_plan  # matplotlib, switched to Agg on import: only for --plot

        plot_plan(res, a.plot)
        print(f"  plots written to {a.plot}", file=out)
    if a.json:
        print_json(res.to_json())
    return 0 if res.status == PlanStatus.CONVERGED else 1


def _plot_formats() -> tuple[str, ...]:
    """The file types ``--plot`` can write."""
    from .plotting import plot_formats  # matplotlib, switched to Agg on import: only for --plot

    return plot_formats()


def _env_id(name: str) -> str:
    """Accept an env id or a task name (``catch-low`` → ``dyngrasp/CatchLow-v0``)."""
    return resolve_env_id(name)


def _add_rollout(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", required=True, help="env id or task name, e.g. dyngrasp/CatchLow-v0")
    p.add_argument("--episodes", type=integer(1), default=20, help="seeded episodes to run (>= 1)")
    p.add_argument("--seed", type=SEED, default=0, help="episode i resets with seed + i")
    p.add_argument("--randomization", type=randomization, default="none", help=RANDOMIZATION_HELP)
    p.add_argument("--policy", default="expert", choices=list(POLICIES), help=POLICY_HELP)
    p.add_argument("--video", default=None, metavar="FILE", help="mp4 (or gif) of the first episode")
    p.add_argument("--replan", type=real(0.0, strict=True), default=None, metavar="PERIOD",
                   help="expert only: re-plan the approach every PERIOD s (receding horizon, expert.replan)")
    p.add_argument("--replan-latency", type=real(0.0), default=None, metavar="S",
                   help="a re-solve's plan is adopted S s after its launch (default: PERIOD)")
    p.add_argument("--episode-plan", action="store_true",
                   help="expert only: plan every episode for its own object (mass, size, friction from info)")
    p.add_argument("--ddp-gains", action="store_true",
                   help="expert only: add FT-CDDP's feedback gains in the approach (expert.tracking)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (it is drawn on stderr)")
    add_backend_arguments(p, "episodes at once")


def _replan_kwargs(a: argparse.Namespace) -> dict:
    """ExpertPolicy keyword arguments of ``--replan`` / ``--replan-latency`` / ``--episode-plan`` /
    ``--ddp-gains``."""
    kw: dict = {}
    if getattr(a, "ddp_gains", False):
        if a.policy != "expert":
            raise SystemExit(f"--ddp-gains adds the planner's gains to the expert; --policy {a.policy!r} "
                             "does not track a plan with feedback")
        kw["ddp_gains"] = True
    if getattr(a, "episode_plan", False):
        if a.policy not in ("expert", "open-loop"):
            raise SystemExit(f"--episode-plan plans the expert; --policy {a.policy!r} does not plan")
        if a.replan is not None:
            raise SystemExit("--episode-plan and --replan: choose one (re-planning starts from the nominal "
                             "plan)")
        kw["episode_plan"] = True
    if a.replan is None:
        if a.replan_latency is not None:
            raise SystemExit("--replan-latency needs --replan PERIOD")
        return kw
    if a.policy != "expert":
        raise SystemExit(f"--replan re-plans the expert; --policy {a.policy!r} does not plan")
    return {**kw, "replan": True, "replan_period": a.replan, "replan_latency": a.replan_latency}


def _run_rollout(a: argparse.Namespace) -> int:
    env_id = _env_id(a.env)
    kw = _replan_kwargs(a)
    backend = backend_from_args(a)
    in_process = backend.name == "local" and backend.local_workers == 1
    if not in_process and (a.video or a.replan is not None):
        flag = "--video" if a.video else "--replan"
        raise SystemExit(f"{flag} runs in this process only: leave out --backend ray and --workers (a "
                         "re-planning expert's solve statistics and the video's frames stay in the worker)")
    if a.video:
        check_output_file(a.video, "--video", ("mp4", "gif"))
    if in_process:
        summary, _ = evaluate(env_id, lambda env: make_policy(a.policy, env, **kw), a.episodes, seed=a.seed,
                              randomization=a.randomization, policy_name=a.policy,
                              progress=not a.no_progress, video=Path(a.video) if a.video else None)
        doc = summary.to_dict()
    else:
        task = PolicyEpisodes(env_id, a.policy, a.randomization, policy_kwargs=kw)
        summary, _, stats = evaluate_on(task, a.episodes, a.seed, backend, progress=not a.no_progress)
        doc = {**summary.to_dict(), "parallel": stats.to_dict()}
    out = sys.stderr if a.json else sys.stdout
    print(summary.table(), file=out)
    if not in_process:
        print(f"  backend        {backend.label}: {doc['parallel']['retried_episodes']} episode(s) retried "
              "after a worker died", file=out)
    if a.json:
        print_json(doc)
    return 0


def _add_demos(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", required=True, help="env id or task name")
    p.add_argument("--episodes", type=integer(1), required=True, help="episodes to run (>= 1)")
    p.add_argument("--dataset-id", required=True, help="Minari id, e.g. dyngrasp/catch-low/expert-v0")
    p.add_argument("--seed", type=SEED, default=0, help="episode i resets with seed + i")
    p.add_argument("--randomization", type=randomization, default="none", help=RANDOMIZATION_HELP)
    p.add_argument("--policy", default="expert", choices=list(POLICIES), help=POLICY_HELP)
    add_backend_arguments(p, "episodes at once")
    p.add_argument("--only-success", action="store_true", help="drop failed episodes (they are counted)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset of that id")
    p.add_argument("--code-permalink", default=None, help="link to the code version, stored in metadata")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object on stdout")


def _run_demos(a: argparse.Namespace) -> int:
    backend = backend_from_args(a)
    try:
        rep = generate_demos(_env_id(a.env), a.episodes, a.dataset_id, seed=a.seed,
                             randomization=a.randomization, only_success=a.only_success, policy=a.policy,
                             overwrite=a.overwrite, code_permalink=a.code_permalink, backend=backend)
    except DatasetExistsError as e:
        raise e.for_cli() from None
    out = sys.stderr if a.json else sys.stdout
    for stale in rep.stale_removed or []:
        print(f"removed {stale}: the temporary folder of a killed dataset writer", file=out)
    print(f"dataset {rep.dataset_id} written to {rep.path}", file=out)
    print(f"  {rep.episodes_run} episodes run ({rep.successes} successful), {rep.episodes_kept} kept, "
          f"{rep.dropped_failures} failures dropped, {rep.transitions} transitions", file=out)
    print(f"  {rep.wall_time_s:.1f} s on {backend.label} ({rep.workers} worker(s); start-up "
          f"{rep.startup_s:.1f} s): {rep.episodes_per_s:.2f} episodes/s; {rep.retried_episodes} episode(s) "
          "retried after a worker died", file=out)
    if a.json:
        print_json(rep.to_dict())
    return 0


def _add_demo(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="out/demo", help="folder for the plan plot and the episode video")
    p.add_argument("--seed", type=SEED, default=0, help="the episode's reset seed")
    p.add_argument("--json", action="store_true", help="print the outcome as one JSON object on stdout")


def _run_demo(a: argparse.Namespace) -> int:
    """The README's main job: plan catch-low, run the expert once, print the outcome, plot and film it."""
    from .plotting import plot_plan  # matplotlib, switched to Agg on import: only for this subcommand

    out = Path(a.out)
    check_output_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    say = sys.stderr if a.json else sys.stdout
    res = plan("catch-low", solver="ipopt")
    print(res.summary(), file=say)
    if res.status != PlanStatus.CONVERGED:
        if a.json:
            print_json({"plan": res.to_json(), "episode": None, "plot": None, "video": None})
        return 1
    plot_plan(res, str(out / "catch_low_plan.png"))
    print(f"  plan plots: {out / 'catch_low_plan.png'}", file=say)
    video = out / "catch_low_expert.mp4"
    try:
        summary, results = evaluate("dyngrasp/CatchLow-v0", lambda env: make_policy("expert", env), 1,
                                    seed=a.seed, policy_name="expert", progress=False, video=video)
    except Exception as exc:  # noqa: BLE001 - no OpenGL here: run the episode, say why there is no video
        print(f"  no video: off-screen rendering failed ({type(exc).__name__}: {exc}); set MUJOCO_GL=egl "
              "and install libegl1 libgl1-mesa-dri", file=sys.stderr)
        summary, results = evaluate("dyngrasp/CatchLow-v0", lambda env: make_policy("expert", env), 1,
                                    seed=a.seed, policy_name="expert", progress=False)
    r = results[0]
    print(f"expert in dyngrasp/CatchLow-v0 (seed {a.seed}): "
          f"{'success' if r.success else 'failure: ' + r.failure} after {r.duration_s:.2f} s; "
          f"landing spin {'—' if r.landing_spin is None else f'{r.landing_spin:.2f} rad/s'}, "
          f"peak contact force {r.peak_contact_force:.1f} N", file=say)
    written = [p for p in (video, video.with_suffix(".gif")) if p.exists()]
    if written:
        print(f"  video: {written[0]}", file=say)
    if a.json:
        episode = {k: v for k, v in vars(r).items() if k != "act_latency_s"}
        print_json({"plan": res.to_json(), "episode": episode, "plot": str(out / "catch_low_plan.png"),
                    "video": str(written[0]) if written else None})
    return 0


COMMANDS = {
    "plan": (_add_plan, _run_plan, "solve the multi-phase OCP of one Table I column"),
    "rollout": (_add_rollout, _run_rollout, "seeded episodes of a policy: success rate, catch quality"),
    "demos": (_add_demos, _run_demos, "write a Minari dataset of policy episodes"),
    "demo": (_add_demo, _run_demo, "plan catch-low, run the expert once, plot and film it"),
}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add :data:`COMMANDS` to the ``dyngrasp`` parser's subparsers (each sets ``func`` to its run)."""
    for name, (add, run, helptext) in COMMANDS.items():
        sp = subparsers.add_parser(name, help=helptext)
        add(sp)
        sp.set_defaults(func=run)
