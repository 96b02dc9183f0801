"""``dyngrasp compare``: a table and a learning-curve plot of trained runs and base-policy results.

Inputs are run directories (``run.json``, ``evaluations.json`` and ``test_eval*.json`` from ``dyngrasp
eval``) and result directories of a base policy alone (``test_eval*.json`` only, from ``dyngrasp eval
--base``). Runs are grouped by (env id, label): ``expert alone``, ``residual SAC``, ``SAC from
scratch``, ``BC from demos``, ``BC + SAC``. Success on the test seeds is reported as mean ± standard
deviation over seeds and pooled with a Wilson 95 % interval; the curve is validation success against
env steps, mean line and min–max band over seeds.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from dyngrasp_eval.episodes import wilson_interval
from training.runs import RUN_JSON, RunSpec, test_eval_files, write_json

METHOD_ORDER = ("alone", "residual", "from scratch", "BC from demos", "BC +", "DAgger")


def _order(label: str) -> int:
    for i, key in enumerate(METHOD_ORDER):
        if key in label:
            return i
    return len(METHOD_ORDER)


def choose_test(path: str | Path) -> tuple[dict[str, Any] | None, str | None]:
    """The test evaluation of a directory that the table uses, and a note when there was a choice.

    Of several (``dyngrasp eval`` never overwrites one: ``test_eval.json``, ``test_eval.1.json``, ...) the
    one with the most episodes, the latest of those: a later smoke test does not replace the real one, and
    the note names every evaluation that was left out."""
    files = test_eval_files(path)
    if not files:
        return None, None
    tests = [(f, json.loads(f.read_text())) for f in files]
    used_file, used = max(tests, key=lambda ft: (ft[1]["episodes"], files.index(ft[0])))
    if len(tests) == 1:
        return used, None
    left = ", ".join(f"{f.name} ({t['episodes']} episodes{_model(t)})" for f, t in tests if f != used_file)
    note = (f"{path}: used {used_file.name} ({used['episodes']} episodes{_model(used)}, the most episodes); "
            f"left out {left}")
    return used, note


def _model(test: dict[str, Any]) -> str:
    return f", {test['model']} @ {test['timesteps']}" if test.get("model") is not None else ""


def load_entry(path: str | Path) -> dict[str, Any]:
    """One run or base-policy result directory as ``{label, env_id, seed, test, curve, throughput, note}``."""
    path = Path(path)
    test, note = choose_test(path)
    if (path / RUN_JSON).is_file():
        spec = RunSpec.read(path)
        ev = path / "evaluations.json"
        curve = json.loads(ev.read_text()) if ev.is_file() else []
        return {
            "dir": str(path),
            "label": spec.label,
            "env_id": spec.env_id,
            "seed": spec.seed,
            "timesteps": spec.timesteps,
            "test": test,
            "curve": curve,
            "steps_per_s": (spec.throughput or {}).get("steps_per_s"),
            "note": note,
        }
    if test is None:
        raise FileNotFoundError(f"{path} has neither {RUN_JSON} nor test_eval.json")
    return {
        "dir": str(path),
        "label": test.get("label", "base alone"),
        "env_id": test["env_id"],
        "seed": None,
        "timesteps": 0,
        "test": test,
        "curve": [],
        "steps_per_s": None,
        "note": note,
    }


def summarize_groups(entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows of the comparison table, one per (env id, label)."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for e in entries:
        groups.setdefault((e["env_id"], e["label"]), []).append(e)
    rows = []
    base_rate: dict[str, float] = {}
    for (env_id, label), es in groups.items():
        tested = [e["test"] for e in es if e["test"] is not None]
        rates = [t["success_rate"] for t in tested]
        k, n = sum(t["successes"] for t in tested), sum(t["episodes"] for t in tested)
        spins = [t["mean_landing_spin"] for t in tested if t.get("mean_landing_spin") is not None]
        sps = [e["steps_per_s"] for e in es if e["steps_per_s"]]
        row = {
            "env_id": env_id,
            "label": label,
            "seeds": len(es),
            "timesteps": max(e["timesteps"] for e in es),
            "success_mean": float(np.mean(rates)) if rates else None,
            "success_std": float(np.std(rates)) if len(rates) > 1 else 0.0 if rates else None,
            "successes": k,
            "episodes": n,
            "success_ci95": list(wilson_interval(k, n)) if n else None,
            "landing_spin": float(np.mean(spins)) if spins else None,
            "steps_per_s": float(np.mean(sps)) if sps else None,
            "step0_success": _step0(es),
            "tested_models": _tested_models(tested),
        }
        if "alone" in label and row["success_mean"] is not None:
            base_rate[env_id] = row["success_mean"]
        rows.append(row)
    for row in rows:
        b = base_rate.get(row["env_id"])
        if b is not None and row["success_mean"] is not None and b < 1.0 and "alone" not in row["label"]:
            row["gap_closed"] = (row["success_mean"] - b) / (1.0 - b)
    rows.sort(key=lambda r: (r["env_id"], _order(r["label"]), r["label"]))
    return rows


def _tested_models(tested: list[dict]) -> list[str]:
    """What each test evaluation read: ``final @ 250000``, ``best @ 170000`` (``dyngrasp eval --which``);
    a base policy alone has no model. A run may hold several test evaluations (:func:`choose_test` picks
    one), so the table says which model the chosen one read."""
    return sorted({f"{t['model']} @ {t['timesteps']}" for t in tested if t.get("model") is not None})


def _step0(es: list[dict]) -> float | None:
    vals = [e["curve"][0]["success_rate"] for e in es if e["curve"] and e["curve"][0]["timesteps"] == 0]
    return float(np.mean(vals)) if vals else None


def _fmt(x: float | None, pct: bool = True) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{100 * x:.0f} %" if pct else f"{x:.1f}"


def markdown_table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| env | method | seeds | env steps | tested models | test success (mean ± sd over seeds) "
        "| pooled [Wilson 95 %] | gap closed | success at step 0 (val.) | landing spin (rad/s) "
        "| train steps/s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ci = r["success_ci95"]
        pooled = f"{r['successes']}/{r['episodes']} [{_fmt(ci[0])}, {_fmt(ci[1])}]" if ci else "–"
        mean = (
            f"{_fmt(r['success_mean'])} ± {_fmt(r['success_std'])}" if r["success_mean"] is not None else "–"
        )
        lines.append(
            f"| {r['env_id'].split('/')[-1]} | {r['label']} | {r['seeds']} | {r['timesteps']} | "
            f"{', '.join(r['tested_models']) or '–'} | {mean} | "
            f"{pooled} | {_fmt(r.get('gap_closed'))} | {_fmt(r['step0_success'])} | "
            f"{_fmt(r['landing_spin'], pct=False)} | {_fmt(r['steps_per_s'], pct=False)} |"
        )
    return "\n".join(lines) + "\n"


def plot_curves(entries: list[dict[str, Any]], path: str | Path, title: str | None = None) -> Path:
    """Validation success vs env steps per env id: mean and min–max band over seeds; base alone dashed."""
    import matplotlib  # only for the plot; Agg set here, not at import, so no caller's backend changes

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = sorted({e["env_id"] for e in entries})
    fig, axes = plt.subplots(1, len(envs), figsize=(6 * len(envs), 4), squeeze=False)
    for ax, env_id in zip(axes[0], envs, strict=True):
        groups: dict[str, list[dict]] = {}
        for e in entries:
            if e["env_id"] == env_id:
                groups.setdefault(e["label"], []).append(e)
        for label in sorted(groups, key=_order):
            es = groups[label]
            curves = [e["curve"] for e in es if len(e["curve"]) > 1]
            if curves:
                grid = sorted({h["timesteps"] for c in curves for h in c})
                ys = np.array(
                    [
                        np.interp(
                            grid, [h["timesteps"] for h in c], [h["success_rate"] for h in c], right=np.nan
                        )
                        for c in curves
                    ]
                )
                mean = np.nanmean(ys, axis=0)
                (line,) = ax.plot(grid, mean, label=f"{label} (n={len(curves)})")
                if len(curves) > 1:
                    ax.fill_between(
                        grid, np.nanmin(ys, axis=0), np.nanmax(ys, axis=0), alpha=0.2, color=line.get_color()
                    )
            else:
                rates = [e["test"]["success_rate"] for e in es if e["test"] is not None]
                if rates:
                    ax.axhline(
                        float(np.mean(rates)),
                        ls="--",
                        lw=1.2,
                        label=f"{label} (test)",
                        color="k" if "alone" in label else None,
                    )
        ax.set_title(env_id)
        ax.set_xlabel("env steps")
        ax.set_ylabel("success rate (validation seeds)")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def compare(paths: list[str | Path], out: str | Path, title: str | None = None) -> dict[str, Any]:
    """Write ``table.md``, ``table.json`` and ``learning_curve.png`` in ``out``; returns the rows, the table
    and the notes (which test evaluation was used where a directory holds several; also in table.md)."""
    entries = [load_entry(p) for p in paths]
    rows = summarize_groups(entries)
    notes = [e["note"] for e in entries if e["note"]]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(rows)
    if notes:
        table += "\nTest evaluations chosen:\n\n" + "".join(f"- {n}\n" for n in notes)
    (out / "table.md").write_text(table)
    write_json(out / "table.json", rows)
    plot = plot_curves(entries, out / "learning_curve.png", title)
    return {"rows": rows, "table": table, "plot": str(plot), "notes": notes}
