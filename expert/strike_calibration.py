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
from types import SimpleNamespace

import gymnasium as gym
import numpy as np

import dyngrasp_env  # noqa: F401  (registers the ids)
from dyngrasp_env.tasks import get_task
from dyngrasp_env.vocabulary import PlanStatus

from .model import spatial as sp
from .model.dynamics import TwoBody
from .model.strike import StrikeMap, feature_powers, features
from .ocp import FlightSettings
from .replay import PlanReplay

SETTINGS = FlightSettings.load().strike
"""Height, coast, hold, grid and degree of the measurement (``expert/configs/flight.yaml``)."""
STRIKE_HEIGHT, COAST, HOLD = float(SETTINGS["height"]), float(SETTINGS["coast"]), float(SETTINGS["hold"])
GRID = {k: tuple(v) for k, v in SETTINGS["grid"].items()}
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


def measure_plan_strike(ocp, xs, us, durations) -> np.ndarray:
    """The strike a flight plan makes, measured in MuJoCo: its approach, coast and hold replayed open loop
    (:class:`expert.replay.PlanReplay`) on the task's nominal scene, and the object's pose change and
    velocity read at the end of the hold (what happens after it cannot change them)."""
    ends = np.cumsum(durations)
    names = [ph.name for ph in ocp.phases]
    t_hold = float(ends[names.index("collide")])
    result = SimpleNamespace(status=PlanStatus.CONVERGED, xs=xs, us=us, durations=list(durations), ocp=ocp,
                             phase_end_times=[float(t) for t in ends[1:]])
    env = gym.make(ocp.task.env_id, frame_skip=1, max_episode_seconds=5.0, max_episode_steps=5000)
    try:
        policy = PlanReplay(env, result)
        obs, info = env.reset(seed=0)
        policy.reset(obs, info)
        while env.unwrapped.data.time < t_hold - 1e-9:
            obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
            if terminated or truncated:
                break
        po, vo = env.unwrapped.object_state()
    finally:
        env.close()
    return np.r_[po - ocp.body.object_rest_q(), vo]


def fit_strike_map(task: str, degree: int = int(SETTINGS["degree"]), grid: dict | None = None,
                   height: float = STRIKE_HEIGHT, coast: float = COAST,
                   hold: float = HOLD) -> tuple[StrikeMap, np.ndarray, np.ndarray]:
    """Measure the grid on the task's nominal scene and fit Φ; returns the map, inputs and outputs."""
    spec = get_task(task)
    body = TwoBody.from_task(spec, strike_height=height)
    g = {**GRID, **(grid or {})}
    axes = [np.linspace(g[k][0], g[k][1], int(g[k][2])) for k in ("speed", "lift", "tilt")]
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
        F[i] @ np.linalg.lstsq(np.delete(F, i, 0), np.delete(Y, i, 0), rcond=None)[0] - Y[i]
        for i in range(len(X))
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
