"""The shared environment of the approach–collide–roll–catch/grasp tasks (Table I).

Subclasses (:mod:`.catch`, :mod:`.grasp`) only say what "held" means and add actions; the palm,
its velocity interface, the observation, the phase detector, the catch-quality measures, the
failure modes and the rewards live here.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import mujoco
import numpy as np
from gymnasium import logger, spaces, utils
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from dyngrasp_env.randomization import RandomizationConfig, make_config, sample
from dyngrasp_env.scene import (
    OBJECT_JOINTS,
    PALM_JOINTS,
    SCENE_XML,
    SceneParams,
    apply_params,
    build_model,
)
from dyngrasp_env.tasks import TaskSpec, get_object, get_task, upright_object_pose
from dyngrasp_env.vocabulary import FAILURES, GRAVITY, Failure, Phase, wrap_angle

APPROACH, COLLIDE, ROLL, HOLD = Phase
""":class:`~dyngrasp_env.vocabulary.Phase` of ``info["phase"]``; names in :attr:`DynGraspEnv.phase_names`."""
WORKSPACE = {"x": 1.3, "z_low": -0.1, "z_high": 1.5}
"""The object's centroid box (m): past the 2 m table's ends and the palm's reach (its edge within ±1 m, its
face 0.2 m long), below the table's top (it fell off the edge) or thrown this high, the object is lost and
the episode ends, so its observation stays inside the bounds."""

DEFAULT_CAMERA_CONFIG = {
    "trackbodyid": -1,
    "distance": 0.62,
    "lookat": np.array([-0.03, 0.0, 0.07]),
    "azimuth": 90.0,
    "elevation": -8.0,
}

OBS_NAMES_BASE = (
    "palm_x", "palm_z", "palm_angle", "palm_vx", "palm_vz", "palm_spin",
    "object_x", "object_z", "object_angle", "object_vx", "object_vz", "object_spin",
    "rel_x", "rel_z", "rel_angle", "rel_vx", "rel_vz", "rel_spin",
    "servo_err_x", "servo_err_z", "servo_err_angle",
    "contact_palm_object", "contact_object_table", "palm_object_force",
    "time",
)
"""Names of the observation entries every env has, in order (the table in :class:`~.catch.CatchEnv`)."""
FINGER_OBS_NAMES = ("finger_angle", "finger_speed", "contact_finger_object")
"""The entries strategy II's envs append (:class:`~.grasp.GraspEnv`)."""
OBS_INDEX: dict[str, int] = {name: i for i, name in enumerate(OBS_NAMES_BASE + FINGER_OBS_NAMES)}
"""Position of each named observation entry, ``obs[OBS_INDEX["object_spin"]]`` (finger: grasp envs only)."""


def _span(first: str, last: str) -> slice:
    return slice(OBS_INDEX[first], OBS_INDEX[last] + 1)


OBS_SLICE: dict[str, slice] = {
    "palm_pose": _span("palm_x", "palm_angle"),
    "palm_velocity": _span("palm_vx", "palm_spin"),
    "object_pose": _span("object_x", "object_angle"),
    "object_velocity": _span("object_vx", "object_spin"),
    "rel_pose": _span("rel_x", "rel_angle"),
    "rel_velocity": _span("rel_vx", "rel_spin"),
    "servo_err": _span("servo_err_x", "servo_err_angle"),
}
"""The observation's three-entry blocks (x, z, angle): ``obs[OBS_SLICE["palm_pose"]]``."""
_POS_DIMS = (0, 1, 2, 6, 7, 8, 12, 13, 14)
_VEL_DIMS = (3, 4, 5, 9, 10, 11, 15, 16, 17)
_POS_DIMS_A, _VEL_DIMS_A = np.array(_POS_DIMS), np.array(_VEL_DIMS)
_ANGLE_DIMS = (2, 8, 14)
"""palm_angle, object_angle, rel_angle: wrapped to [-π, π) after the noise, so they stay in the space."""


OBS_LIMITS = {"position": 2.0, "angle": math.pi, "speed": 20.0, "spin": 200.0, "rel_position": 4.0,
              "rel_speed": 100.0, "servo_err": 2.5, "servo_err_angle": 2.0 * math.pi + 1.0, "force": 1e3}
"""Observation bounds: physical limits of the scene (table 2 m long, servo ranges), not normalisation.
Palm (joint ranges ±1 m, −0.05–0.6 m) and object (:data:`WORKSPACE`, plus one control step of motion)
positions lie within ±2 m, so the object's position relative to the palm within ±4 m, and its relative
velocity, which includes the palm's spin times that distance, within ±100 m/s.
The servo errors are bounded by the reference's range (palm_x ±1 m, palm_rot ±π) plus the overshoot of the
soft joint limits: a blocked palm (on the object, at a joint limit) lets the reference run ahead of it."""


def observation_bounds(n_extra: int) -> tuple[np.ndarray, np.ndarray]:
    """Finite per-entry bounds of the observation Box (:data:`OBS_NAMES_BASE` order, then extras)."""
    lim = OBS_LIMITS
    pose = [lim["position"], lim["position"], lim["angle"]]
    vel = [lim["speed"], lim["speed"], lim["spin"]]
    rel_pose = [lim["rel_position"], lim["rel_position"], lim["angle"]]
    rel_vel = [lim["rel_speed"], lim["rel_speed"], lim["spin"]]
    flags = [1.0, 1.0, lim["force"], 1.0]
    extra = [lim["angle"], lim["spin"], 1.0][:n_extra]
    servo = [lim["servo_err"], lim["servo_err"], lim["servo_err_angle"]]
    high = np.array(pose + vel + pose + vel + rel_pose + rel_vel + servo + flags + extra)
    low = -high
    low[21:25] = 0.0
    if n_extra:
        low[27] = 0.0
    return low, high


class DynGraspEnv(MujocoEnv, utils.EzPickle):
    """Base class; see :class:`dyngrasp_env.envs.catch.CatchEnv` for the documentation of the spaces."""

    strategy: ClassVar[str] = ""
    extra_obs_names: ClassVar[tuple[str, ...]] = ()
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"]}

    def __init__(
        self,
        task: str = "catch-low",
        object: str | None = None,  # noqa: A002 - the paper's word, and the issue's kwarg
        object_mass: float | None = None,
        object_length: float | None = None,
        object_thickness: float | None = None,
        object_friction: float | None = None,
        table_friction: float = 0.5,
        servo_kp: tuple[float, float, float] = (2.0e4, 2.0e4, 300.0),
        servo_kv: tuple[float, float, float] = (300.0, 300.0, 6.0),
        frame_skip: int = 10,
        max_episode_seconds: float = 1.5,
        max_palm_speed: float = 2.0,
        max_palm_spin: float = 20.0,
        reward_type: str = "dense",
        randomization: str | dict[str, Any] | RandomizationConfig = "none",
        soft_landing_tol: float = 2.0,
        hold_time: float = 0.2,
        landing_angle: float = 0.05,
        attitude_tol: float = 0.12,
        rest_speed_tol: float = 0.05,
        rest_spin_tol: float = 0.3,
        palm_table_force_tol: float = 5.0,
        lost_contact_time: float = 0.1,
        collide_duration: float = 0.02,
        landing_window: float = 0.03,
        landing_gap: float = 0.005,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera_id: int | None = None,
        camera_name: str | None = None,
        default_camera_config: dict[str, Any] | None = None,
    ) -> None:
        ctor_kwargs = {k: v for k, v in locals().items() if k not in ("self", "__class__")}
        utils.EzPickle.__init__(self, **ctor_kwargs)  # every kwarg, so pickling rebuilds the same env
        self.task: TaskSpec = get_task(task)
        if self.task.strategy != self.strategy:
            raise ValueError(
                f"task {task!r} uses strategy {self.task.strategy!r} but {type(self).__name__} is for "
                f"{self.strategy!r}; use the env registered for it ({self.task.env_id})"
            )
        obj = get_object(self.task, object)
        overrides = {"mass": object_mass, "length": object_length, "thickness": object_thickness,
                     "friction": object_friction}
        for key, val in overrides.items():
            if val is not None:
                if not (math.isfinite(val) and val > 0):
                    raise ValueError(f"object_{key} must be a positive finite number, got {val!r}")
                obj = dataclasses.replace(obj, **{key: float(val)})
        if reward_type not in ("dense", "sparse"):
            raise ValueError(f"unknown reward_type {reward_type!r}; valid: 'dense', 'sparse'")
        if frame_skip < 1:
            raise ValueError(f"frame_skip must be >= 1, got {frame_skip!r}")
        positive = {"max_episode_seconds": max_episode_seconds, "soft_landing_tol": soft_landing_tol,
                    "max_palm_speed": max_palm_speed, "max_palm_spin": max_palm_spin}
        for name, val in positive.items():
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be a positive finite number, got {val!r}")
        self.nominal_params = SceneParams(
            object=obj, palm=self.task.palm, finger=self.task.finger, table_friction=float(table_friction),
            servo_kp=tuple(float(k) for k in servo_kp), servo_kv=tuple(float(k) for k in servo_kv),
        )
        self.randomization = make_config(randomization)
        self.params: SceneParams = self.nominal_params
        self.reward_type = reward_type
        self.max_episode_seconds = float(max_episode_seconds)
        self.action_scale = np.array([max_palm_speed, max_palm_speed, max_palm_spin])
        self.soft_landing_tol = float(soft_landing_tol)
        self.hold_time = float(hold_time)
        self.landing_angle = float(landing_angle)
        self.attitude_tol = float(attitude_tol)
        self.rest_speed_tol = float(rest_speed_tol)
        self.rest_spin_tol = float(rest_spin_tol)
        self.palm_table_force_tol = float(palm_table_force_tol)
        self.lost_contact_time = float(lost_contact_time)
        self.collide_duration = float(collide_duration)
        self.landing_window = float(landing_window)
        self.landing_gap = float(landing_gap)
        self.target_attitude = float(self.task.resolved_boundary()[3][0][2])  # Table I γ_r = γ_o at the end
        self.phase_names = self.task.phases

        low, high = observation_bounds(len(self.extra_obs_names))
        MujocoEnv.__init__(
            self, str(SCENE_XML), frame_skip, observation_space=spaces.Box(low, high, dtype=np.float64),
            render_mode=render_mode, width=width, height=height, camera_id=camera_id,
            camera_name=camera_name,
            default_camera_config=default_camera_config or DEFAULT_CAMERA_CONFIG,
        )
        self._dt = float(self.model.opt.timestep) * self.frame_skip
        self.metadata = {**type(self).metadata, "render_fps": int(np.round(1.0 / self.dt))}
        self._index_model()
        self._params_dirty = False
        self._reset_episode_state()

    @property
    def dt(self) -> float:
        """Control period ``timestep · frame_skip`` (s), read once at construction (hot path)."""
        return self._dt if hasattr(self, "_dt") else float(self.model.opt.timestep) * self.frame_skip

    # ------------------------------------------------------------------ MuJoCo plumbing
    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        model = build_model(self.nominal_params)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    def _set_action_space(self) -> spaces.Box:
        n = 3 + (1 if self.task.finger is not None else 0)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        return self.action_space

    def _index_model(self) -> None:
        m = self.model
        self._qp = [int(m.joint(j).qposadr[0]) for j in PALM_JOINTS]
        self._qo = [int(m.joint(j).qposadr[0]) for j in OBJECT_JOINTS]
        self._vp = [int(m.joint(j).dofadr[0]) for j in PALM_JOINTS]
        self._vo = [int(m.joint(j).dofadr[0]) for j in OBJECT_JOINTS]
        self._act = [int(m.actuator(f"{j}_pos").actadr[0]) for j in PALM_JOINTS]
        self._ctrl_palm = np.array([m.actuator(f"{j}_{k}").id for k in ("pos", "vel") for j in PALM_JOINTS])
        self._sens = {s: int(m.sensor(s).adr[0]) for s in ("palm_object", "object_table", "palm_table")}
        self._ctrl = np.zeros(m.nu)
        self._sd_view = memoryview(self.data.sensordata)  # MjData's arrays never move
        self._qpos_view = memoryview(self.data.qpos)
        d = self.data
        self._arrays = (d.qpos, d.qvel, d.sensordata, d.act)  # cached wrappers (hot path)
        self._ctrl_array = d.ctrl
        # the servos' ctrlrange is the action scale: MuJoCo would otherwise clamp commands silently
        for k, j in (("pos", PALM_JOINTS), ("vel", PALM_JOINTS)):
            for name, lim in zip(j, self.action_scale, strict=True):
                m.actuator_ctrlrange[m.actuator(f"{name}_{k}").id] = (-lim, lim)
        n = len(self._ctrl_palm)
        self._ctrl_palm_slice = slice(0, n) if list(self._ctrl_palm) == list(range(n)) else None
        self._scale = self.action_scale.tolist()

    def _step_mujoco_simulation(self, ctrl: np.ndarray, n_frames: int) -> None:
        """Step substep by substep, reading the contact monitors after each (catch quality at 1 ms).

        The hot loop reads MuJoCo's arrays through memoryviews (plain floats, no numpy scalars)."""
        m, d = self.model, self.data
        self._ctrl_array[:] = ctrl
        sd, qpos = self._sd_view, self._qpos_view
        po, pt = self._sens["palm_object"], self._sens["palm_table"]
        track = self._phase >= Phase.ROLL
        watch_landing = self._phase >= Phase.COLLIDE and not self._landed
        first_contact = self._first_contact_time is None
        q_or, q_pr = self._qo[2], self._qp[2]
        tol = self.landing_angle
        pi, two_pi = math.pi, 2.0 * math.pi
        peak, table_peak = self._peak_force, self._palm_table_peak
        step = mujoco.mj_step
        sqrt = math.sqrt
        for _ in range(n_frames):
            step(m, d)
            if sd[po]:
                if first_contact:
                    self._first_contact_time = float(d.time)
                    first_contact = False
                    watch_landing = True
                if track:
                    f = sqrt(sd[po + 1] ** 2 + sd[po + 2] ** 2 + sd[po + 3] ** 2)
                    if f > peak:
                        peak = f
            if sd[pt]:
                f = sqrt(sd[pt + 1] ** 2 + sd[pt + 2] ** 2 + sd[pt + 3] ** 2)
                if f > table_peak:
                    table_peak = f
            if watch_landing and abs((qpos[q_or] - qpos[q_pr] + pi) % two_pi - pi) < tol \
                    and self._object_on_palm_face(qpos):
                self._landed = True
                self._landing_time = float(d.time)
                qvel = d.qvel
                self._landing_spin = float(abs(qvel[self._vo[2]] - qvel[self._vp[2]]))
                watch_landing = False
                track = True
        self._peak_force, self._palm_table_peak = peak, table_peak

    def _object_on_palm_face(self, qpos) -> bool:
        """Is the object's centroid over the palm and within ``landing_gap`` of lying on its top face?

        Together with a relative angle below ``landing_angle`` this is a landing; the angle alone
        would also fire for an object still centimetres above the palm, and the height alone for an
        object lying flat on the table beside a flat palm."""
        qp, qo = self._qp, self._qo
        c, s = math.cos(qpos[qp[2]]), math.sin(qpos[qp[2]])
        dx, dz = qpos[qo[0]] - qpos[qp[0]], qpos[qo[1]] - qpos[qp[1]]
        rel_x, rel_z = c * dx + s * dz, -s * dx + c * dz
        rest = self.params.palm.thickness + self.params.object.thickness / 2.0
        return 0.0 <= rel_x <= self.params.palm.length and rel_z < rest + self.landing_gap

    # ------------------------------------------------------------------ Gymnasium API
    def reset_model(self) -> np.ndarray:
        self._reset_episode_state()
        obj_dx, palm_off = 0.0, (0.0, 0.0, 0.0)
        if not self.randomization.is_trivial:
            draw = sample(self.randomization, self.nominal_params, self.np_random)
            self.params = draw.params
            obj_dx, palm_off = draw.object_x_offset, draw.palm_offset
        elif self.params is not self.nominal_params:
            self.params = self.nominal_params
        if not self.randomization.is_trivial or self._params_dirty:
            apply_params(self.model, self.params, self.data)
            mujoco.mj_resetData(self.model, self.data)
            self._params_dirty = not self.randomization.is_trivial
        ox, oz, og = upright_object_pose(self.params.object)
        px, pz, pg = self.task.palm_start
        self.set_scene_state(
            palm_pose=(px + palm_off[0], pz + palm_off[1], pg + palm_off[2]),
            object_pose=(ox + obj_dx, oz, og),
        )
        return self._get_obs()

    def set_scene_state(
        self,
        palm_pose: tuple[float, float, float],
        object_pose: tuple[float, float, float],
        palm_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
        object_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Put palm and object in a given planar state, the servo reference on the palm's pose.

        For tests and for starting from a planned state; ``reset`` calls it with the task's start.
        The episode's phase bookkeeping is not reset (``reset`` does that).
        """
        for name, v in (("palm_pose", palm_pose), ("object_pose", object_pose),
                        ("palm_velocity", palm_velocity), ("object_velocity", object_velocity)):
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"{name} must be 3 finite numbers (x, z, angle), got {v!r}")
        qpos = self.init_qpos.copy()
        qvel = np.zeros_like(self.init_qvel)
        qpos[self._qp], qpos[self._qo] = palm_pose, object_pose
        qvel[self._vp], qvel[self._vo] = palm_velocity, object_velocity
        self._init_finger(qpos)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        self.data.act[self._act] = palm_pose  # the servo reference starts at the palm's pose
        mujoco.mj_forward(self.model, self.data)
        self._measure()

    def _init_finger(self, qpos: np.ndarray) -> None:
        """Strategy II opens its finger here."""

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action)
        # ints, bools and floats convert to float64 exactly as asked; complex, str, object or None do not
        if not np.can_cast(a.dtype, np.float64, casting="same_kind"):
            raise ValueError(f"action must be numeric (int or float), got dtype {a.dtype}: {action!r}")
        a = a.astype(np.float64, copy=False)
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"action has shape {a.shape}, expected {self.action_space.shape} for {self.task.env_id}"
            )
        al = a.tolist()
        if not all(map(math.isfinite, al)):
            raise ValueError(f"action contains non-finite values: {al}")
        self._action_clipped = min(al) < -1.0 - 1e-6 or max(al) > 1.0 + 1e-6
        if self._action_clipped:
            if not self._warned_clip:
                logger.warn(f"action {al} outside [-1, 1] was clipped (info['action_clipped'])")
                self._warned_clip = True
            al = [min(1.0, max(-1.0, x)) for x in al]
        self._step_mujoco_simulation(self._action_to_ctrl(al), self.frame_skip)
        self._measure()
        self._update_phase()
        terminated, failure = self._check_outcome()
        truncated = False
        if not terminated and self._snap["t"] >= self.max_episode_seconds - 1e-9:
            truncated, failure = True, Failure.TIMEOUT
        self._failure = failure
        obs = self._get_obs()
        reward = self._reward()
        info = self._get_info()
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _action_to_ctrl(self, a: list[float]) -> np.ndarray:
        """Normalised action (a list, already checked and clipped) → ctrl of all actuators."""
        ctrl = self._ctrl
        sx, sz, sg = self._scale
        v = [a[0] * sx, a[1] * sz, a[2] * sg]
        ctrl[self._ctrl_palm if self._ctrl_palm_slice is None else self._ctrl_palm_slice] = v + v
        return ctrl

    def _get_reset_info(self) -> dict[str, Any]:
        return self._get_info()

    # ------------------------------------------------------------------ measurements
    def _measure(self) -> None:
        """Read the state once per control step into plain floats (palm, object, relative, contacts)."""
        d = self.data
        qa, va, sa, aa = self._arrays
        q, v, sd, act = qa.tolist(), va.tolist(), sa.tolist(), aa.tolist()
        qp, qo, vp, vo = self._qp, self._qo, self._vp, self._vo
        pr = [q[qp[0]], q[qp[1]], q[qp[2]]]
        vr = [v[vp[0]], v[vp[1]], v[vp[2]]]
        po = [q[qo[0]], q[qo[1]], wrap_angle(q[qo[2]])]
        vo_ = [v[vo[0]], v[vo[1]], v[vo[2]]]
        c, s = math.cos(pr[2]), math.sin(pr[2])
        dx, dz = po[0] - pr[0], po[1] - pr[1]
        dvx = vo_[0] - vr[0] + vr[2] * dz
        dvz = vo_[1] - vr[1] - vr[2] * dx
        rel_p = [c * dx + s * dz, -s * dx + c * dz, wrap_angle(po[2] - pr[2])]
        rel_v = [c * dvx + s * dvz, -s * dvx + c * dvz, vo_[2] - vr[2]]
        a = self._sens["palm_object"]
        f_po = math.sqrt(sd[a + 1] ** 2 + sd[a + 2] ** 2 + sd[a + 3] ** 2)
        self._snap = {
            "pr": pr, "vr": vr, "po": po, "vo": vo_, "rel_p": rel_p, "rel_v": rel_v,
            "servo_err": [act[i] - x for i, x in zip(self._act, pr, strict=True)],
            "c_po": sd[a] > 0.0, "f_po": f_po,
            "c_ot": sd[self._sens["object_table"]] > 0.0,
            "sd": sd, "q": q, "v": v, "t": float(d.time),
        }

    def palm_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Palm pose ``(x_r, z_r, γ_r)`` and velocity, the paper's x_r (at the last step or reset)."""
        return np.array(self._snap["pr"]), np.array(self._snap["vr"])

    def object_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Object centroid pose ``(x_o, z_o, γ_o)`` (angle wrapped) and velocity."""
        return np.array(self._snap["po"]), np.array(self._snap["vo"])

    def relative_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Object pose and velocity in the palm frame: ``(x, z, γ_o − γ_r)`` and ``(v_x, v_z, ω_o − ω_r)``."""
        return np.array(self._snap["rel_p"]), np.array(self._snap["rel_v"])

    def _get_obs(self) -> np.ndarray:
        sn = self._snap
        weight = self.params.object.mass * GRAVITY
        obs = np.array(
            sn["pr"] + sn["vr"] + sn["po"] + sn["vo"] + sn["rel_p"] + sn["rel_v"] + sn["servo_err"]
            + [float(sn["c_po"]), float(sn["c_ot"]), sn["f_po"] / weight,
               sn["t"] / self.max_episode_seconds]
            + self._extra_obs()
        )
        cfg = self.randomization
        if cfg.obs_noise_pos > 0.0:
            obs[_POS_DIMS_A] += self.np_random.normal(0.0, cfg.obs_noise_pos, len(_POS_DIMS))
        if cfg.obs_noise_vel > 0.0:
            obs[_VEL_DIMS_A] += self.np_random.normal(0.0, cfg.obs_noise_vel, len(_VEL_DIMS))
        # last, after the noise: a noisy angle near ±π, or the palm pushed past its soft ±π joint limit,
        # is still an angle of [-π, π) (entries already inside are left bit for bit as they were)
        for i in _ANGLE_DIMS:
            if not -math.pi <= obs[i] < math.pi:
                obs[i] = wrap_angle(float(obs[i]))
        return obs

    def _extra_obs(self) -> list[float]:
        return []

    @property
    def phase_name(self) -> str:
        return self.phase_names[self._phase]

    @property
    def failure_name(self) -> str:
        return FAILURES[self._failure]

    def _get_info(self) -> dict[str, Any]:
        sn = self._snap
        obj = self.params.object
        return {
            "phase": self._phase,
            "is_success": self._success,
            "failure": self._failure,
            "landed": self._landed,
            "landing_spin": self._landing_spin,
            "relative_angle": sn["rel_p"][2],
            "relative_velocity": np.array(sn["rel_v"][:2]),
            "relative_spin": sn["rel_v"][2],
            "contact_force": sn["f_po"],
            "peak_contact_force": self._peak_force,
            "time": sn["t"],
            "action_clipped": bool(self._action_clipped),
            "object_mass": obj.mass,
            "object_length": obj.length,
            "object_thickness": obj.thickness,
            "object_friction": obj.friction,
        }

    # ------------------------------------------------------------------ phases and outcome
    def _reset_episode_state(self) -> None:
        self._phase = Phase.APPROACH
        self._first_contact_time: float | None = None
        self._landed = False
        self._landing_time = math.nan
        self._landing_spin = -1.0  # sentinel: not landed yet (NaN would break info equality checks)
        self._peak_force = 0.0
        self._palm_table_peak = 0.0
        self._hold = 0.0
        self._no_contact = 0.0
        self._on_table = 0.0
        self._success = False
        self._failure = Failure.NONE
        self._action_clipped = False
        if not hasattr(self, "_warned_clip"):
            self._warned_clip = False

    def _update_phase(self) -> None:
        """Phase from contacts (monotonic): approach → collide (first palm–object contact, for
        ``collide_duration``) → roll → catch/grasp (the object lands flat on the palm)."""
        t = self._snap["t"]
        if self._phase == Phase.APPROACH and self._first_contact_time is not None:
            self._phase = Phase.COLLIDE
        if self._phase == Phase.COLLIDE and t - self._first_contact_time >= self.collide_duration - 1e-9:
            self._phase = Phase.ROLL
        if self._landed and self._phase < Phase.HOLD:
            self._phase = Phase.HOLD

    def _check_outcome(self) -> tuple[bool, Failure]:
        """``(terminated, failure)``; success sets ``self._success``."""
        sn, dt = self._snap, self._dt
        x_o, z_o = sn["po"][0], sn["po"][1]
        if abs(x_o) > WORKSPACE["x"] or not WORKSPACE["z_low"] <= z_o <= WORKSPACE["z_high"]:
            return True, Failure.OBJECT_LOST
        if self._palm_table_peak > self.palm_table_force_tol:
            return True, Failure.PALM_HIT_TABLE
        if self._landed and self._landing_spin > self.soft_landing_tol:
            # the outcome is decided; terminate after the window, so that the slam's force is seen
            done = sn["t"] - self._landing_time >= self.landing_window - 1e-9
            return done, Failure.HARD_LANDING if done else Failure.NONE
        # time without palm contact *since landing*: a landing is declared up to ``landing_gap`` above the
        # palm, so an object that has not touched it for a while before (a soft landing) is no fall
        self._no_contact = 0.0 if sn["c_po"] or not self._landed else self._no_contact + dt
        tipped = abs(wrap_angle(sn["po"][2] - math.pi / 2.0)) > 0.6
        if self._phase >= Phase.ROLL and sn["c_ot"] and not sn["c_po"] and tipped:
            self._on_table += dt
        else:
            self._on_table = 0.0
        if self._on_table > self.lost_contact_time + 1e-9:
            return True, Failure.FELL_OFF_PALM if self._landed else Failure.FELL_ON_TABLE
        if self._landed and self._no_contact > self.lost_contact_time + 1e-9:
            return True, Failure.FELL_OFF_PALM
        if self._landed and self._held():
            self._hold += dt
        else:
            self._hold = 0.0
        if self._hold >= self.hold_time - 1e-9:
            self._success = True
            return True, Failure.NONE
        return False, Failure.NONE

    def _held(self) -> bool:
        """Object at rest on the palm at the target attitude, palm at rest (Table I, last stage)."""
        sn = self._snap
        pr, vr, rel_p, rel_v = sn["pr"], sn["vr"], sn["rel_p"], sn["rel_v"]
        return (
            sn["c_po"] and not sn["c_ot"]
            and abs(rel_p[2]) < self.attitude_tol
            and 0.0 <= rel_p[0] <= self.params.palm.length
            and abs(wrap_angle(pr[2] - self.target_attitude)) < self.attitude_tol
            and math.hypot(vr[0], vr[1]) < self.rest_speed_tol
            and abs(vr[2]) < self.rest_spin_tol
            and math.hypot(rel_v[0], rel_v[1]) < self.rest_speed_tol
            and abs(rel_v[2]) < self.rest_spin_tol
        )

    def _reward(self) -> float:
        """Sparse: 1 on the success step. Dense (per step, see the env docstring for the terms)."""
        if self.reward_type == "sparse":
            return 1.0 if self._success else 0.0
        sn = self._snap
        pr, vr, po, vo = sn["pr"], sn["vr"], sn["po"], sn["vo"]
        # the attitude terms count in every phase, or never striking outscores a failed strike
        # (docs/notes/2026-12-13-scene-and-rewards.md)
        g = self.target_attitude
        cost = abs(wrap_angle(po[2] - g)) + abs(wrap_angle(pr[2] - g)) + 0.5 * abs(sn["rel_p"][2])
        if self._phase == Phase.APPROACH:
            face_x = po[0] + self.params.object.thickness / 2.0
            cost += abs(pr[0] - face_x) + abs(pr[1] - self.params.palm.clearance)
        elif self._phase == Phase.HOLD:
            cost += 0.5 * (math.hypot(vr[0], vr[1]) + math.hypot(vo[0], vo[1]))
        reward = -cost * self._dt
        if self._success:
            reward += 10.0
        elif self._failure:  # a timeout too: an unfinished task must not outscore a failed catch
            reward -= 5.0
        return float(reward)
