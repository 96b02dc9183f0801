"""Measure the strike in MuJoCo and fit the flight model's strike map (:mod:`expert.model.strike`).

Each measurement puts the palm ``coast`` seconds of constant velocity ``(−s, w, 0)`` before touching the
standing object's face with its edge ``C_r`` at ``strike_height`` (tilt ``γ_r``), drives the servo
reference along that velocity through the contact and for ``hold`` seconds after it, and reads the object's
pose change and velocity at the end of the hold: exactly the palm motion the flight model's ``coast`` and
``collide`` phases plan. The fit is a least-squares polynomial over a grid of ``(s, w, γ_r)``; its
leave-one-out errors are kept with it.
"""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np

import dyngrasp_env  # noqa: F401  (registers the ids)
from dyngrasp_env.tasks import get_task

from .model import spatial as sp
from .model.dynamics import TwoBody
from .model.strike import StrikeMap, feature_powers, features

STRIKE_HEIGHT = 0.02
"""``C_r``'s height on the face (m): striking 2 cm up with some lift, the object leaves the table and flies
free after the hold (0.3 mm from ballistic over 60 ms, measured); the skimming palm's 11 mm keeps it on
the table 2–57 % of that time."""
COAST = 0.015
HOLD = 0.018
GRID = {"speed": (0.6, 1.2, 5), "lift": (0.15, 0.6, 6), "tilt": (0.05, 1.0, 8)}
"""``(low, high, points)`` of the measured grid per input."""


def palm_pose_at_contact(body: TwoBody, tilt: float, height: float) -> tuple[float, float]:
    """Palm frame ``(x_r, z_r)`` with ``C_r`` on the standing object's face at ``height``."""
    ox, oz = sp.rotate(tilt, body.palm_contact_local)
    x_face = float(body.object_rest_q()[0]) + body.obj.thickness / 2.0
    return (x_face - ox, height - oz)


def measure_strike(env: gym.Env, body: TwoBody, speed: float, lift: float, tilt: float,
                   height: float = STRIKE_HEIGHT, coast: float = COAST, hold: float = HOLD) -> np.ndarray:
    """``[Δx_o, Δz_o, Δγ_o, ẋ_o, ż_o, γ̇_o]`` at ``coast + hold`` (the module docstring's strike)."""
    u = env.unwrapped
    env.reset(seed=0)
    xr, zr = palm_pose_at_contact(body, tilt, height)
    u.set_scene_state(palm_pose=(xr + speed * coast, zr - lift * coast, tilt),
                      object_pose=tuple(body.object_rest_q()), palm_velocity=(-speed, lift, 0.0))
    a = np.zeros(env.action_space.shape)
    a[:3] = np.array([-speed, lift, 0.0]) / u.action_scale
    if a.shape[0] == 4:
        a[3] = -1.0  # strategy II: finger open
    for _ in range(int(round((coast + hold) / u.dt))):
        env.step(a)
    po, vo = u.object_state()
    return np.r_[po - body.object_rest_q(), vo]


def fit_strike_map(task: str, degree: int = 4, grid: dict | None = None, height: float = STRIKE_HEIGHT,
                   coast: float = COAST, hold: float = HOLD) -> tuple[StrikeMap, np.ndarray, np.ndarray]:
    """Measure the grid on the task's nominal scene and fit Φ; returns the map, inputs and outputs."""
    spec = get_task(task)
    body = TwoBody.from_task(spec, strike_height=height)
    g = {**GRID, **(grid or {})}
    axes = [np.linspace(*g[k]) for k in ("speed", "lift", "tilt")]
    env = gym.make(spec.env_id, frame_skip=1, max_episode_seconds=5.0, max_episode_steps=5000)
    try:
        X = np.array(list(itertools.product(*axes)))
        Y = np.array([measure_strike(env, body, *x, height=height, coast=coast, hold=hold) for x in X])
    finally:
        env.close()
    F = np.array([features(*x, degree) for x in X])
    if len(X) <= len(feature_powers(degree)):
        raise ValueError(f"{len(X)} measurements cannot fit {len(feature_powers(degree))} coefficients")
    coef, *_ = np.linalg.lstsq(F, Y, rcond=None)
    loo = np.array([
        F[i] @ np.linalg.lstsq(np.delete(F, i, 0), np.delete(Y, i, 0), rcond=None)[0] - Y[i] for i in range(len(X))
    ])
    residuals = {
        "position_mm": float(np.abs(loo[:, :2]).max() * 1e3),
        "angle_rad": float(np.abs(loo[:, 2]).max()),
        "velocity": float(np.abs(loo[:, 3:5]).max()),
        "spin_rel": float((np.abs(loo[:, 5]) / np.abs(Y[:, 5])).max()),
    }
    ranges = {k: [float(g[k][0]), float(g[k][1])] for k in ("speed", "lift", "tilt")}
    m = StrikeMap(task, height, coast, hold, degree, ranges, coef, residuals)
    return m, X, Y
