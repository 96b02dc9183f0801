"""Open-loop replay of a plan through the environment's action interface (the first check of any plan).

:class:`PlanReplay` is a policy: every control step it moves the palm servos' reference onto the planned
palm pose at the end of that step,

    a = (p̄(t + Δt) + K p̄̈(t + Δt) − r) / (Δt · s),

with ``p̄`` the plan's palm pose ``(x_r, z_r, γ_r)`` linear between knots (exact for the semi-implicit
Euler steps of Eq. 1, whose velocity is constant over a knot interval), ``r`` the servo reference
(dead-reckoned from the plan's start pose, ``r ← r + a Δt s``: the servos integrate the command exactly),
``Δt`` the env's control period and ``s`` its action scale. ``K p̄̈`` stands for ``k_p⁻¹ τ(p̄, ṗ̄, p̄̈)``: the
reference leads by what the position servos must push for the palm to follow the plan (``k_p (r − q) = τ``
when it does; ``τ`` the palm's inverse dynamics in the env's model, :meth:`PlanReplay._servo_lead`), with
``p̄̈`` the plan's knot-interval accelerations interpolated between interval midpoints, zero through the
flight model's coast and hold (the strike is measured with the palm at constant velocity there;
``feedforward=False`` drops it). Nothing is fed back: only the observation's clock is read, so every
episode gets the same command sequence. Strategy II closes its finger from the planned landing on. A
command beyond the action box is clipped by the env, which says so (``info["action_clipped"]``);
:attr:`PlanReplay.clipped_steps` counts them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from dyngrasp_env.envs.base import OBS_INDEX
from dyngrasp_env.vocabulary import Phase, PlanStatus

from .model.dynamics import G_O, G_R, NQ, X_O, Z_O


def plan_states(result: Any) -> tuple[np.ndarray, np.ndarray]:
    """Knot times (s, from t = 0) and states of a converged plan, all phases in order (a phase's first knot
    repeats the previous one's last: the impact moves no position)."""
    ts, X, t0 = [], [], 0.0
    for xs, T in zip(result.xs, result.durations, strict=True):
        ts.append(t0 + np.linspace(0.0, T, len(xs)))
        X.append(np.asarray(xs))
        t0 += T
    return np.concatenate(ts), np.vstack(X)


def plan_timeline(result: Any, velocities: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Knot times and palm poses ``(x_r, z_r, γ_r)`` (``velocities``: their rates) of a converged plan
    (:func:`plan_states`)."""
    ts, X = plan_states(result)
    return ts, X[:, slice(NQ, NQ + 3) if velocities else slice(0, 3)]


class PlanReplay:
    """Drive the env with a plan's palm trajectory, open loop (module docstring for the command)."""

    name = "plan-replay"

    def __init__(self, env: gym.Env, result: Any, feedforward: bool = True) -> None:
        if getattr(result, "status", None) != PlanStatus.CONVERGED or not result.xs:
            raise ValueError(
                f"PlanReplay needs a converged plan, got status {getattr(result, 'status', None)!r}"
            )
        u = env.unwrapped
        self.t, self.pose = plan_timeline(result)
        self.lead = np.zeros((len(self.t), 3))
        if feedforward:
            _, vel = plan_timeline(result, velocities=True)
            dt = np.diff(self.t)
            ok = dt > 1e-12
            acc = np.zeros((len(dt), 3))
            acc[ok] = np.diff(vel, axis=0)[ok] / dt[ok, None]
            mid = 0.5 * (self.t[1:] + self.t[:-1])
            acc_k = np.array([np.interp(self.t, mid[ok], acc[ok, j]) for j in range(3)]).T
            self.lead = self._servo_lead(u, self.pose, vel, acc_k)
            names = [ph.name for ph in result.ocp.phases] if getattr(result, "ocp", None) else []
            if "collide" in names:  # coast and hold at constant velocity, as the strike was measured
                ends = np.r_[0.0, np.cumsum(result.durations)]
                i = names.index("coast")
                held = (self.t >= ends[i] - 1e-9) & (self.t <= ends[i + 2] + 1e-9)
                self.lead[held] = 0.0
        self.t_landing = float(result.phase_end_times[Phase.ROLL])
        self.dt = float(u.dt)
        self.scale = np.asarray(u.action_scale, float)
        self.t_max = float(u.max_episode_seconds)
        self.n_action = int(env.action_space.shape[0])
        self.clipped_steps = 0
        self.reference = self.pose[0].copy()

    @staticmethod
    def _servo_lead(u: Any, pose: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> np.ndarray:
        """``k_p⁻¹ τ`` per palm joint, ``τ`` the palm's inverse dynamics (``mujoco.mj_inverse``: its mass
        matrix with the coupling of its offset centre of mass, bias forces, gravity compensation) along the
        plan, the object moved out of reach: what the position servos must be ahead by to produce it."""
        model = u.model
        data = mujoco.MjData(model)
        kp = np.asarray(u.params.servo_kp, float)
        out = np.zeros_like(pose)
        for k in range(len(pose)):
            data.qpos[:] = u.init_qpos
            data.qpos[u._qo] = (5.0, 1.0, 0.0)
            data.qpos[u._qp], data.qvel[:], data.qacc[:] = pose[k], 0.0, 0.0
            data.qvel[u._vp], data.qacc[u._vp] = vel[k], acc[k]
            mujoco.mj_inverse(model, data)
            out[k] = data.qfrc_inverse[u._vp] / kp
        return out

    def pose_at(self, t: float) -> np.ndarray:
        """Planned palm pose at time ``t`` (held at its last knot after the plan ends)."""
        return np.array([np.interp(t, self.t, self.pose[:, j]) for j in range(3)])

    def reference_at(self, t: float) -> np.ndarray:
        """The servo reference for time ``t``: the planned pose led by the feed-forward ``K p̄̈``."""
        return self.pose_at(t) + np.array([np.interp(t, self.t, self.lead[:, j]) for j in range(3)])

    def reset(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> None:
        self.clipped_steps = 0
        self.reference = self.pose[0].copy()

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        t = float(obs[OBS_INDEX["time"]]) * self.t_max
        return self._command(t, self.reference_at(t + self.dt), self.reference)

    def _command(self, t: float, target: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """The action that moves the servo ``reference`` onto ``target`` in one control period (clipped
        to the action box and counted), the finger's from the planned landing (strategy II)."""
        a = (target - reference) / (self.dt * self.scale)
        if np.any(np.abs(a) > 1.0):
            self.clipped_steps += 1
            a = np.clip(a, -1.0, 1.0)
        self.velocity = a * self.scale  # the palm velocity command (m/s, m/s, rad/s)
        self.reference = reference + a * self.dt * self.scale
        if self.n_action == 4:  # strategy II: the finger closes from the planned landing
            a = np.r_[a, 1.0 if t >= self.t_landing else -1.0]
        return a.astype(np.float32)


STRIKE_WINDOW = 0.01
"""Time after the first palm–object contact (s) at which plan and simulation are compared for the strike:
MuJoCo's soft contact spreads the impact over ≈ 5–8 ms, the plan's impact map over none, so the two are
compared after the same elapsed time, the plan's rolling dynamics included."""


@dataclass
class ReplayReport:
    """Plan against simulation, phase by phase, for one open-loop episode (:func:`replay_episode`)."""

    task: str
    randomization: str
    seed: int
    success: bool
    failure: str
    impact_time_plan: float
    impact_time_sim: float
    spin_plan: float
    """Object spin after the strike, plan and simulation (rad/s): ``STRIKE_WINDOW`` after the impact (pinned
    model), at the end of the hold (flight model), at the same time from the planned impact."""
    spin_sim: float
    velocity_plan: list[float]
    """Object centroid velocity ``(ẋ_o, ż_o)`` ``STRIKE_WINDOW`` after the impact (m/s)."""
    velocity_sim: list[float]
    contact_window: list[float]
    """A planned palm–object contact window (s): the pinned model's rolling phase ``[t^[2], t^[3]]``, the
    flight model's first 50 ms after the landing."""
    contact_fraction: float
    """Fraction of the window's 1 ms substeps with palm–object contact in the simulation."""
    flight_window: list[float]
    """The flight model's planned flight, from the end of the strike to the touchdown (s; empty otherwise)."""
    flight_error_max_mm: float
    """Largest distance between the simulated and the planned object centroid over the flight (mm)."""
    palm_tilt_error_max: float
    """Largest ``|γ_r − γ̄_r|`` of the palm over the flight (rad): how well the servos track the plan."""
    pin_residual_median_mm: float
    """``|C_r − C_o|`` in the simulation over the window (mm): the plan's pin (Eq. 5) holds it at 0."""
    pin_residual_max_mm: float
    landing_time_plan: float
    landing_time_sim: float
    """When the env detected the landing (NaN: it never did)."""
    landing_detect_time_plan: float
    """When the plan's relative angle first falls below the env's ``landing_angle`` after the impact: where
    the env would detect the planned landing (the flight model's funnel reaches φ = 0 tens of ms later)."""
    landing_object_spin_plan: float
    """The object's own spin at the planned landing (rad/s; Table I's ``ẋ̄^[3]``)."""
    landing_object_spin_sim: float
    """The object's spin in the simulation when the env detected the landing (NaN: no landing)."""
    landing_spin_sim: float
    """``|ω_o − ω_r|`` at the landing (rad/s, the plan's is 0 by Eq. 5's terminal condition; NaN: no
    landing)."""
    final_palm_plan: list[float]
    final_palm_sim: list[float]
    final_object_plan: list[float]
    final_object_sim: list[float]
    peak_palm_table_force: float
    clipped_steps: int

    def to_dict(self) -> dict[str, Any]:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in asdict(self).items()}


def state_at(t, ts: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``X`` (rows at times ``ts``) linear in time at ``t`` (a time: one row; an array: one row each)."""
    return np.array([np.interp(t, ts, X[:, j]) for j in range(X.shape[1])]).T


def replay_states(env: gym.Env, result: Any, seed: int = 0):
    """One episode of :class:`PlanReplay` on ``env`` from ``seed``: ``(t, X, c_po, info, policy)``, MuJoCo's
    state after every step in the model's order (``q_r, q_o, q̇_r, q̇_o``), the palm-object contact flag,
    the last step's ``info`` and the policy (its clipped-step count)."""
    u = env.unwrapped
    policy = PlanReplay(env, result)
    obs, info = env.reset(seed=seed)
    policy.reset(obs, info)
    rows: list[tuple[float, ...]] = []
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(policy.act(obs, info))
        done = term or trunc
        (pr, vr), (po, vo) = u.palm_state(), u.object_state()
        rows.append((info["time"], *pr, *vr, *po, *vo, float(u._snap["c_po"])))
    sim = np.array(rows)
    return sim[:, 0], sim[:, [1, 2, 3, 7, 8, 9, 4, 5, 6, 10, 11, 12]], sim[:, 13], info, policy


def replay_episode(env: gym.Env, result: Any, seed: int = 0, randomization: str = "none") -> ReplayReport:
    """Run one episode of :class:`PlanReplay` on ``env`` (best built with ``frame_skip=1``, the plan's
    timing resolved at 1 ms) and measure it against the plan."""
    u = env.unwrapped
    body = result.ocp.body
    ts_sim, X_sim, c_po, info, policy = replay_states(env, result, seed)
    t_c0, t_land = float(result.phase_end_times[Phase.APPROACH]), float(result.phase_end_times[Phase.ROLL])
    # the plan's state on its own time line (positions are continuous; the impact jumps the velocities)
    ts_plan, X_plan = [], []
    t0 = 0.0
    for X, T in zip(result.xs, result.durations, strict=True):
        ts_plan.append(t0 + np.linspace(0.0, T, len(X)))
        X_plan.append(np.asarray(X))
        t0 += T
    t_c_sim = u._first_contact_time if u._first_contact_time is not None else math.nan
    k_imp = next(i for i, r in enumerate(result.ocp.resets) if r is not None)
    after = slice(k_imp, None)  # the phases after the impact, on one time line
    names = [ph.name for ph in result.ocp.phases]
    # the flight model's strike is compared where its measured map holds, at the end of the hold
    window = float(result.phase_end_times[Phase.COLLIDE] - t_c0) if "collide" in names else STRIKE_WINDOW
    t_pl, X_pl = np.concatenate(ts_plan), np.vstack(X_plan)
    xp = state_at(t_c0 + window, np.concatenate(ts_plan[after]), np.vstack(X_plan[after]))
    if math.isfinite(t_c_sim):
        xs_ = state_at(t_c0 + window, ts_sim, X_sim)
        spin_sim, vel_sim = float(xs_[NQ + G_O]), [float(xs_[NQ + X_O]), float(xs_[NQ + Z_O])]
    else:
        spin_sim, vel_sim = math.nan, [math.nan, math.nan]
    ends = np.cumsum(result.durations)
    if "flight" in names:
        i = names.index("flight")
        flight_w, contact_w = [float(ends[i - 1]), float(ends[i])], [float(ends[i]), float(ends[i]) + 0.05]
        fw = (ts_sim > flight_w[0] + 1e-9) & (ts_sim <= flight_w[1] + 1e-9)
        planned = state_at(ts_sim[fw], t_pl, X_pl)
        flight_err = (float(np.max(np.hypot(*(X_sim[fw, X_O : Z_O + 1] - planned[:, X_O : Z_O + 1]).T)) * 1e3)
                      if fw.any() else math.nan)
        palm_err = float(np.max(np.abs(X_sim[fw, G_R] - planned[:, G_R]))) if fw.any() else math.nan
    else:
        flight_w, contact_w, flight_err, palm_err = [], [t_c0, t_land], math.nan, math.nan
    window = (ts_sim > contact_w[0] + 1e-9) & (ts_sim <= contact_w[1] + 1e-9)
    frac = float(c_po[window].mean()) if window.any() else math.nan
    pin = []
    for q in X_sim[window, :6]:
        cr = body.palm_point(q, body.palm_contact_local)
        co = body.object_point(q, body.object_contact_local)
        pin.append(math.hypot(cr[0] - co[0], cr[1] - co[1]))
    pin_a = np.array(pin) * 1e3 if pin else np.array([math.nan])
    last = np.asarray(result.xs[-1])[-1]
    spin_land_plan = float(state_at(t_land - 1e-9, t_pl, X_pl)[NQ + G_O])
    after_impact = t_pl > t_c0 + 1e-9
    low = np.nonzero(after_impact & (np.abs(X_pl[:, G_O] - X_pl[:, G_R]) < u.landing_angle))[0]
    detect_plan = float(t_pl[low[0]]) if len(low) else math.nan
    landed = bool(u._landed)
    return ReplayReport(
        task=result.task, randomization=randomization, seed=int(seed),
        success=bool(info["is_success"]), failure=u.failure_name,
        impact_time_plan=t_c0, impact_time_sim=float(t_c_sim),
        spin_plan=float(xp[NQ + G_O]), spin_sim=spin_sim,
        velocity_plan=[float(xp[NQ + X_O]), float(xp[NQ + Z_O])], velocity_sim=vel_sim,
        contact_window=contact_w, contact_fraction=frac, flight_window=flight_w,
        flight_error_max_mm=flight_err,
        palm_tilt_error_max=palm_err,
        pin_residual_median_mm=float(np.median(pin_a)), pin_residual_max_mm=float(np.max(pin_a)),
        landing_time_plan=t_land, landing_time_sim=float(u._landing_time) if landed else math.nan,
        landing_detect_time_plan=detect_plan,
        landing_object_spin_plan=spin_land_plan,
        landing_object_spin_sim=(float(state_at(float(u._landing_time), ts_sim, X_sim)[NQ + G_O]) if landed
                                 else math.nan),
        landing_spin_sim=float(info["landing_spin"]) if landed else math.nan,
        final_palm_plan=[float(v) for v in last[:3]], final_palm_sim=[float(v) for v in X_sim[-1, :3]],
        final_object_plan=[float(v) for v in last[3:6]], final_object_sim=[float(v) for v in X_sim[-1, 3:6]],
        peak_palm_table_force=float(u._palm_table_peak), clipped_steps=policy.clipped_steps,
    )
