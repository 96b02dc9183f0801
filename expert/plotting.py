"""Fig. 3/4/5-style plots of a plan: filmstrip of the two bodies, poses and energies with phase boundaries."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from .model.dynamics import G_O, G_R, NQ, X_O, X_R, Z_O, Z_R  # noqa: E402


def plot_formats() -> tuple[str, ...]:
    """The file types :func:`plot_plan` can write (matplotlib's, for ``dyngrasp plan --plot``)."""
    return tuple(Figure().canvas.get_supported_filetypes())


def _timeline(res):
    ts, xs = [], []
    t0 = 0.0
    for X, T in zip(res.xs, res.durations, strict=True):
        n = len(X) - 1
        ts.append(t0 + np.linspace(0.0, T, n + 1))
        xs.append(X)
        t0 += T
    return np.concatenate(ts), np.vstack(xs)


def _box(cx, cz, ang, length, thick, ox=0.0, oz=0.0):
    """Corners of a box whose local frame sits at (cx, cz) with angle ang; the box spans
    [ox, ox+length]×[oz, oz+thick]."""
    c, s = np.cos(ang), np.sin(ang)
    loc = np.array([[ox, oz], [ox + length, oz], [ox + length, oz + thick], [ox, oz + thick]])
    return np.c_[cx + c * loc[:, 0] - s * loc[:, 1], cz + s * loc[:, 0] + c * loc[:, 1]]


def plot_plan(res, path: str, frames: int = 8) -> None:
    body = res.ocp.body
    t, X = _timeline(res)
    bounds = res.phase_end_times
    fig = plt.figure(figsize=(11, 9))
    gs = fig.add_gridspec(3, 2, height_ratios=[1.1, 1, 1])
    # Fig. 3: filmstrip
    ax = fig.add_subplot(gs[0, :])
    idx = np.linspace(0, len(t) - 1, frames).astype(int)
    for j, i in enumerate(idx):
        shift = 0.25 * j
        q = X[i, :NQ]
        palm = _box(q[X_R] + shift, q[Z_R], q[G_R], body.palm.length, body.palm.thickness)
        obj = _box(
            q[X_O] + shift,
            q[Z_O],
            q[G_O],
            body.obj.length,
            body.obj.thickness,
            -body.obj.length / 2,
            -body.obj.thickness / 2,
        )
        ax.add_patch(Polygon(palm, closed=True, color="gold", alpha=0.9))
        ax.add_patch(Polygon(obj, closed=True, color="tab:blue", alpha=0.8))
        ax.text(shift - 0.1, -0.03, f"{t[i]:.2f} s", fontsize=8)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlim(-0.25, 0.25 * frames)
    ax.set_ylim(-0.05, 0.25)
    ax.set_title(f"{res.task}: filmstrip (palm yellow, object blue), shifted 25 cm per frame")
    ax.axis("off")

    def phases(a):
        for b in bounds[:-1]:
            a.axvline(b, color="grey", ls="--", lw=0.8)

    # Fig. 4: poses
    ax = fig.add_subplot(gs[1, 0])
    ax.plot(t, X[:, X_R], label="x_r (m)")
    ax.plot(t, X[:, Z_R], label="y_r (m)")
    ax.set_xlabel("t (s)")
    ax.legend(fontsize=8)
    phases(ax)
    ax.set_title("palm position")
    ax = fig.add_subplot(gs[1, 1])
    ax.plot(t, X[:, G_R], label="γ_r")
    ax.plot(t, X[:, G_O], label="γ_o")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("rad")
    ax.legend(fontsize=8)
    phases(ax)
    ax.set_title("attitudes")
    ax = fig.add_subplot(gs[2, 0])
    ax.plot(t, X[:, NQ + G_R], label="γ̇_r")
    ax.plot(t, X[:, NQ + G_O], label="γ̇_o")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("rad/s")
    ax.legend(fontsize=8)
    phases(ax)
    ax.set_title("spins")
    # Fig. 5: energies
    ax = fig.add_subplot(gs[2, 1])
    E = [body.energies(x) for x in X]
    for key in ("object_kinetic", "object_potential", "palm_kinetic"):
        vals = np.array([e[key] for e in E])
        if key.endswith("potential"):
            vals = vals - vals[0]
        ax.plot(t, vals, label=key.replace("_", " ") + (" (rel.)" if key.endswith("potential") else ""))
    ax.set_xlabel("t (s)")
    ax.set_ylabel("J")
    ax.legend(fontsize=8)
    phases(ax)
    ax.set_title("energy")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)  # `--plot out/plan.png` in a fresh folder
    fig.savefig(path, dpi=110)
    plt.close(fig)
