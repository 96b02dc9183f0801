"""Predictive sampling for the rolling phase, with MuJoCo itself as the model.

As mujoco_mpc's "Predictive Sampling" planner: each control step a handful of candidate palm velocity
commands (the feedback law's command plus offsets on the palm's spin, its spin rate and its normal
velocity, held over a short horizon) is simulated forward from the observed scene state in a private
copy of the env's compiled model (``mujoco.rollout``, no Python env in the loop), each is scored by
the predicted landing, and the best first command is applied.

The scene state is built from the observation only (palm and object pose and velocity, the servo
reference the policy dead-reckons, the finger's angle for strategy II); the model has the nominal
scene, or the episode's object mass, size and friction where ``info`` gives them at reset
(privileged, the env documents them there). Servo gains, table friction and placement stay nominal:
what randomisation changes there is model error the planner does not see.

Score of a candidate (lower is better): the relative spin |ω_o − ω_r| at the first substep where the
env's landing condition holds (|γ_o − γ_r| < ``landing_angle`` and the centroid over the palm within
``landing_gap`` of lying on it, :meth:`~dyngrasp_env.envs.base.DynGraspEnv._object_on_palm_face`);
``no_landing_cost`` where it does not land within the horizon; plus ``table_cost`` where the palm
presses on the table with more than ``palm_table_force_tol`` (the env's ``palm_hit_table``) and
``tipped_cost`` where the tipped object touches the table without the palm.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import mujoco
import mujoco.rollout
import numpy as np

from dyngrasp_env.envs.base import OBS_INDEX, OBS_SLICE
from dyngrasp_env.scene import OBJECT_JOINTS, PALM_JOINTS, apply_params, build_model
from dyngrasp_env.vocabulary import wrap_angle

_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


class RollingMPC:
    """Candidate palm commands scored by MuJoCo rollouts of the rolling phase (module doc).

    Args:
        env: the dyngrasp env (unwrapped); only its nominal parameters and limits are read.
        horizon: rollout length (s), a multiple of the physics step.
        candidates: ``(δω, α, δn)`` triples: offset (rad/s) and rate (rad/s²) on the law's spin
            command, offset (m/s) of the palm's velocity along its normal; ``(0, 0, 0)`` is added first.
        landing_tol: the policy's landing switch |φ|; after it the predicted palm holds its spin.
        no_landing_cost: score of a candidate predicted not to land (rad/s units), see the module doc.
        table_cost: added where the palm is predicted to hit the table (rad/s units).
        tipped_cost: times the fraction of the horizon the tipped object touches the table without the palm.
        margin: another candidate replaces the law's command only where it is predicted to land and
            its score is lower by at least this much.
    """

    def __init__(self, env: Any, candidates: list[tuple[float, float, float]], horizon: float = 0.06,
                 landing_tol: float = 0.05,
                 no_landing_cost: float = 2.5, table_cost: float = 10.0, tipped_cost: float = 2.0,
                 margin: float = 0.5) -> None:
        u = env.unwrapped
        self.nominal = u.nominal_params
        self.model = build_model(self.nominal)
        m = self.model
        scale = u.action_scale
        for j, lim in zip(PALM_JOINTS, scale, strict=True):
            for k in ("pos", "vel"):
                m.actuator_ctrlrange[m.actuator(f"{j}_{k}").id] = (-lim, lim)
        self.data = mujoco.MjData(m)
        self.dt_sim = float(m.opt.timestep)
        self.dt_ctrl = float(u.dt)
        self.nctrl = max(1, round(horizon / self.dt_ctrl))
        self.nstep = self.nctrl * int(round(self.dt_ctrl / self.dt_sim))
        self._qp = [int(m.joint(j).qposadr[0]) for j in PALM_JOINTS]
        self._qo = [int(m.joint(j).qposadr[0]) for j in OBJECT_JOINTS]
        self._vp = [int(m.joint(j).dofadr[0]) for j in PALM_JOINTS]
        self._vo = [int(m.joint(j).dofadr[0]) for j in OBJECT_JOINTS]
        self._act = [int(m.actuator(f"{j}_pos").actadr[0]) for j in PALM_JOINTS]
        self._ctrl_pos = [m.actuator(f"{j}_pos").id for j in PALM_JOINTS]
        self._ctrl_vel = [m.actuator(f"{j}_vel").id for j in PALM_JOINTS]
        self._finger = None
        if self.nominal.finger is not None:
            fid = m.actuator("finger").id
            self._finger = (int(m.joint("finger").qposadr[0]), int(m.joint("finger").dofadr[0]), fid,
                            float(m.actuator_ctrlrange[fid, 0]))
        self._sens = {s: int(m.sensor(s).adr[0]) for s in ("palm_object", "object_table", "palm_table")}
        self._v_lo = m.actuator_ctrlrange[self._ctrl_pos, 0].copy()
        self._v_hi = m.actuator_ctrlrange[self._ctrl_pos, 1].copy()
        self.landing_angle = u.landing_angle
        self.landing_gap = u.landing_gap
        self.palm_table_force_tol = u.palm_table_force_tol
        self.landing_tol = landing_tol
        self.margin = margin
        self.no_landing_cost, self.table_cost, self.tipped_cost = no_landing_cost, table_cost, tipped_cost
        offs = [(0.0, 0.0, 0.0)] + [tuple(map(float, c)) for c in candidates if any(c)]
        self.offsets = np.array(offs, float)
        self.nbatch = len(offs)
        self._state0 = np.zeros(mujoco.mj_stateSize(m, _SPEC))
        self._ctrl = np.zeros((self.nbatch, self.nstep, m.nu))
        self._out_state = np.zeros((self.nbatch, self.nstep, self._state0.size))
        self._out_sens = np.zeros((self.nbatch, self.nstep, m.nsensordata))
        self._qpos0 = 1  # FULLPHYSICS layout: time, qpos, qvel, act, ...
        self._qvel0 = 1 + m.nq
        self.set_object()
        self.last: dict[str, Any] = {}

    def set_object(self, mass: float | None = None, length: float | None = None,
                   thickness: float | None = None, friction: float | None = None) -> None:
        """The episode's object (``None``: nominal) in the private model."""
        obj = self.nominal.object
        ch = {k: float(v) for k, v in (("mass", mass), ("length", length), ("thickness", thickness),
                                       ("friction", friction)) if v is not None}
        obj = dataclasses.replace(obj, **ch)
        apply_params(self.model, self.nominal.replace(object=obj), self.data)
        self._rest = self.nominal.palm.thickness + obj.thickness / 2.0
        self._palm_len = self.nominal.palm.length

    def plan(self, obs: np.ndarray, ref: np.ndarray, target: np.ndarray, floor,
             law_spin) -> tuple[np.ndarray, int]:
        """Best first command (palm velocity reference, 3) and its candidate index (0: the law's).

        ``ref`` is the servo reference now, ``target`` the law's pose one control step ahead,
        ``floor(γ) -> (z_min, x_shift)`` the law's geometry (lowest z that keeps the palm's rear and
        leading edge off the table at tilt γ; x shift th·sin γ that keeps the top leading edge still)
        and ``law_spin(γ_o, ω_o, γ_ref) -> (ω_r, γ_r)`` the law's spin command and its clamped
        one-step target (arrays). A candidate is the law with its spin command offset by ``δω + α t``
        and its x–z velocity by ``δn`` along the palm normal, run in closed loop on the predicted
        state control step by control step (one ``mujoco.rollout`` call of all candidates per step);
        z never below ``floor``; the commands are what the env would be sent."""
        m, d = self.model, self.data
        d.qpos[self._qp] = obs[OBS_SLICE["palm_pose"]]
        d.qpos[self._qo] = obs[OBS_SLICE["object_pose"]]
        d.qvel[self._vp] = obs[OBS_SLICE["palm_velocity"]]
        d.qvel[self._vo] = obs[OBS_SLICE["object_velocity"]]
        d.act[self._act] = ref
        if self._finger is not None:
            qf, vf, fid, lo = self._finger
            d.qpos[qf], d.qvel[vf] = obs[OBS_INDEX["finger_angle"]], obs[OBS_INDEX["finger_speed"]]
        mujoco.mj_getState(m, d, self._state0, _SPEC)
        dt, K, nb = self.dt_ctrl, self.nctrl, self.nbatch
        off = self.offsets
        sub = self.nstep // K
        _, x_sh1 = floor(np.array(target[2]))
        _, x_sh0 = floor(np.array(ref[2]))
        gam = float(ref[2])
        nx, nz = -math.sin(gam), math.cos(gam)
        vx_b = (target[0] - ref[0] - (x_sh1 - x_sh0)) / dt + off[:, 2] * nx
        vz_b = (target[1] - ref[1]) / dt + off[:, 2] * nz
        r = np.tile(np.asarray(ref, float), (nb, 1))  # each candidate's servo reference
        state = np.tile(self._state0, (nb, 1))
        go = np.full(nb, float(obs[OBS_INDEX["object_angle"]]))
        wo = np.full(nb, float(obs[OBS_INDEX["object_spin"]]))
        q0, v0, a0 = self._qpos0, self._qvel0, self._qvel0 + m.nv
        first = None
        switched = np.zeros(nb, bool)
        w_hold = np.zeros(nb)
        for j in range(K):
            if j == 0:
                w_r = (target[2] - ref[2]) / dt + off[:, 0]
            else:
                w_r, _ = law_spin(go, wo, r[:, 2])
                w_r = w_r + off[:, 0] + off[:, 1] * (j * dt)
                # the policy's landing switch: from there on its final phase starts at the object's spin
                phi = wrap_angle(go - r[:, 2])
                new = ~switched & (np.abs(phi) < self.landing_tol)
                w_hold[new] = wo[new]
                switched |= new
                w_r = np.where(switched, w_hold, w_r)
            g1 = r[:, 2] + np.clip(w_r, self._v_lo[2], self._v_hi[2]) * dt
            z_min, x_sh = floor(g1)
            _, x_sh_now = floor(r[:, 2])
            x1 = r[:, 0] + vx_b * dt + (x_sh - x_sh_now)
            z1 = np.maximum(r[:, 1] + vz_b * dt, z_min)
            v = np.clip((np.stack([x1, z1, g1], axis=1) - r) / dt, self._v_lo, self._v_hi)
            r = r + v * dt
            if first is None:
                first = v.copy()
            c = self._ctrl[:, j * sub:(j + 1) * sub]
            c[:, :, self._ctrl_pos] = v[:, None, :]
            c[:, :, self._ctrl_vel] = v[:, None, :]
            if self._finger is not None:
                c[:, :, self._finger[2]] = self._finger[3]
            st = self._out_state[:, j * sub:(j + 1) * sub]
            sd = self._out_sens[:, j * sub:(j + 1) * sub]
            s_out, sd_out = mujoco.rollout.rollout(m, d, state, np.ascontiguousarray(c), nstep=sub)
            st[...] = s_out
            sd[...] = sd_out
            state = s_out[:, -1].copy()
            go, wo = state[:, q0 + self._qo[2]], state[:, v0 + self._vo[2]]
            r = state[:, a0 + np.array(self._act)]  # the model's own servo reference
        cost, landed = self._score(self._out_state, self._out_sens)
        best = int(np.argmin(cost))
        # conservative: leave the law only for a predicted landing that is clearly softer
        if not landed[best] or cost[0] - cost[best] < self.margin:
            best = 0
        self.last = {"cost": cost, "best": best}
        return first[best], best

    def _score(self, st: np.ndarray, sd: np.ndarray) -> np.ndarray:
        q0, v0 = self._qpos0, self._qvel0
        qp, qo, vp, vo = self._qp, self._qo, self._vp, self._vo
        gr, go = st[:, :, q0 + qp[2]], st[:, :, q0 + qo[2]]
        phi = wrap_angle(go - gr)
        cg, sg = np.cos(gr), np.sin(gr)
        dx = st[:, :, q0 + qo[0]] - st[:, :, q0 + qp[0]]
        dz = st[:, :, q0 + qo[1]] - st[:, :, q0 + qp[1]]
        rel_x, rel_z = cg * dx + sg * dz, -sg * dx + cg * dz
        land = (np.abs(phi) < self.landing_angle) & (rel_x >= 0.0) & (rel_x <= self._palm_len) \
            & (rel_z < self._rest + self.landing_gap)
        landed = land.any(axis=1)
        k = np.argmax(land, axis=1)
        rows = np.arange(st.shape[0])
        spin = np.abs(st[rows, k, v0 + vo[2]] - st[rows, k, v0 + vp[2]])
        cost = np.where(landed, spin, self.no_landing_cost)
        # events up to the landing (or the horizon's end)
        upto = np.arange(st.shape[1])[None, :] <= np.where(landed, k, st.shape[1] - 1)[:, None]
        pt = self._sens["palm_table"]
        f_pt = np.sqrt(np.sum(sd[:, :, pt + 1:pt + 4] ** 2, axis=2))
        cost += self.table_cost * np.any(f_pt > self.palm_table_force_tol, axis=1)
        ot, po = self._sens["object_table"], self._sens["palm_object"]
        tipped = np.abs(wrap_angle(go - math.pi / 2)) > 0.6
        on_table = (sd[:, :, ot] > 0) & (sd[:, :, po] == 0) & tipped & upto
        cost += self.tipped_cost * np.mean(on_table, axis=1)
        return cost, landed
