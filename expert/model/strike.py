"""A strike map measured in the simulator: the colliding phase as MuJoCo realises it (flight model).

MuJoCo's strike is no instantaneous impulse: its soft contact pushes for 5–8 ms, the table takes part,
and the outcome depends on what the palm does meanwhile. So the flight model fixes the palm's motion
around the strike — a ``coast`` at constant velocity into contact, then a ``hold`` of that velocity — and
takes the object's state at the end of the hold from measurements of exactly that strike:

    [Δp_o, ṗ_o](t_c + τ_h) = Φ(s, w, γ_r) = Σ_k c_k φ_k(s, w, γ_r),

a polynomial in the impact speed ``s = −ẋ_r``, the lift ``w = ż_r`` and the palm's tilt ``γ_r`` (palm spin
zero), fitted by least squares to MuJoCo strikes (:mod:`expert.strike_calibration`). ``Δp_o`` is the
object's pose change from standing, ``ṗ_o`` its velocity. The reset map of the OCP rewinds that state
through the hold's free-flight steps, so that the colliding phase's discrete dynamics (object ballistic,
semi-implicit Euler) end exactly on Φ.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import yaml

from .dynamics import G_R, GRAVITY, NQ, X_R, Z_R, TwoBody

STRIKE_FILE = Path(__file__).resolve().parent.parent / "configs" / "strike.yaml"
"""The measured strike maps, one per task (written by ``benchmarks/strike_model.py --write``)."""

INPUTS = ("speed", "lift", "tilt")


def feature_powers(degree: int) -> list[tuple[int, int, int]]:
    """Exponents ``(i, j, k)`` of the monomials ``s^i w^j γ^k`` of total degree ≤ ``degree``."""
    out = []
    for d in range(degree + 1):
        out += [p for p in itertools.product(range(d + 1), repeat=3) if sum(p) == d]
    return out


def features(s, w, g, degree: int):
    """The monomials of :func:`feature_powers` (a list of numbers or casadi expressions)."""
    return [s**i * w**j * g**k for i, j, k in feature_powers(degree)]


@dataclass
class StrikeMap:
    """One task's measured strike (the module docstring's Φ) and the conditions it was measured under."""

    task: str
    strike_height: float
    """Height of ``C_r`` on the object's face at contact (m)."""
    coast: float
    """Time the palm moves at constant velocity before the contact (s)."""
    hold: float
    """Time it keeps that velocity after the contact (s): the colliding phase."""
    degree: int
    ranges: dict[str, list[float]]
    """The box of ``(s, w, γ_r)`` the measurements cover; the OCP keeps its strike inside it."""
    coef: np.ndarray
    """``(n_features, 6)``: outputs ``Δx_o, Δz_o, Δγ_o, ẋ_o, ż_o, γ̇_o``."""
    residuals: dict[str, float] = field(default_factory=dict)
    """Leave-one-out errors of the fit: ``position_mm``, ``angle_rad``, ``velocity``, ``spin_rel``."""

    def __post_init__(self) -> None:
        self.coef = np.asarray(self.coef, float)
        n = len(feature_powers(self.degree))
        if self.coef.shape != (n, 6):
            raise ValueError(
                f"strike map for {self.task!r}: coef has shape {self.coef.shape}, expected ({n}, 6)"
            )

    def predict(self, s, w, g):
        """Φ(s, w, γ_r): 6 numbers (numpy) or a casadi column."""
        f = features(s, w, g, self.degree)
        if isinstance(s, ca.SX | ca.MX) or isinstance(w, ca.SX | ca.MX) or isinstance(g, ca.SX | ca.MX):
            return ca.mtimes(ca.DM(self.coef.T), ca.vertcat(*f))
        return np.asarray(f, float) @ self.coef

    def reset_map(self, body: TwoBody, x, hold_knots: int):
        """``x⁺``: palm unchanged; the object's state at the contact such that ``hold_knots`` ballistic
        semi-implicit Euler steps over :attr:`hold` end on Φ (``v_{n+1} = v_n − g h ẑ``,
        ``p_{n+1} = p_n + h v_{n+1}``, solved backwards)."""
        q, v = x[:NQ], x[NQ:]
        y = self.predict(-v[X_R], v[Z_R], q[G_R])
        rest = body.object_rest_q()
        h = self.hold / hold_knots
        n = hold_knots
        vx, vz, w = y[3], y[4] + GRAVITY * h * n, y[5]
        # p_end = p_0 + h Σ_{k=1..n} v_k, v_k = v_0 − g h k ẑ
        px = rest[0] + y[0] - h * n * vx
        pz = rest[1] + y[1] - h * n * vz + GRAVITY * h * h * n * (n + 1) / 2
        pg = rest[2] + y[2] - h * n * w
        return ca.vertcat(q[X_R], q[Z_R], q[G_R], px, pz, pg, v[X_R], v[Z_R], v[G_R], vx, vz, w)

    def shifted(self, offset) -> StrikeMap:
        """The map plus a constant ``offset`` (6 outputs): a measurement at one strike corrects it there."""
        coef = self.coef.copy()
        coef[0] += np.asarray(offset, float)  # the constant monomial comes first (feature_powers)
        return StrikeMap(self.task, self.strike_height, self.coast, self.hold, self.degree, self.ranges, coef,
                         self.residuals)

    def to_dict(self) -> dict[str, Any]:
        return {
            "strike_height": self.strike_height, "coast": self.coast, "hold": self.hold,
            "degree": self.degree, "ranges": self.ranges, "residuals": self.residuals,
            "coef": [[float(c) for c in row] for row in self.coef],
        }


def load_strike_map(task: str, path: Path = STRIKE_FILE) -> StrikeMap:
    """The measured strike map of ``task`` from :data:`STRIKE_FILE`."""
    data = yaml.safe_load(path.read_text()) if path.exists() else {}
    if task not in (data or {}):
        raise ValueError(
            f"no measured strike map for task {task!r} in {path}; measure it with "
            "`python benchmarks/strike_model.py --write`"
        )
    d = data[task]
    return StrikeMap(task=task,
                     **{k: d[k] for k in ("strike_height", "coast", "hold", "degree", "ranges", "coef")},
                     residuals=d.get("residuals", {}))


def save_strike_maps(maps: list[StrikeMap], path: Path = STRIKE_FILE) -> None:
    """Write (or update) the maps of ``maps`` in ``path``, keeping the other tasks'."""
    data = (yaml.safe_load(path.read_text()) or {}) if path.exists() else {}
    for m in maps:
        data[m.task] = m.to_dict()
    header = (
        "# Measured strike maps (expert/model/strike.py): MuJoCo strikes on the nominal scene, fitted by\n"
        "# `python benchmarks/strike_model.py --write`; do not edit by hand.\n"
    )
    path.write_text(header + yaml.safe_dump(data, sort_keys=True, width=120))
