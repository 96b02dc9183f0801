"""Build the MuJoCo scene of a task from ``assets/scene.xml`` and the physical parameters.

The XML holds the structure (bodies, joints, contact pairs, servos) and the solver settings that
docs/environments.md measured to work; :class:`SceneParams` holds every number a user may change. The spec is
edited with ``mujoco.MjSpec`` before compiling, and :func:`apply_params` writes a new sample of
parameters into an already-compiled model in place (for domain randomisation at ``reset``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from dyngrasp_env.tasks import FingerSpec, ObjectSpec, PalmSpec

SCENE_XML = Path(__file__).parent / "assets" / "scene.xml"

PALM_JOINTS = ("palm_x", "palm_z", "palm_rot")
OBJECT_JOINTS = ("object_x", "object_z", "object_rot")
PALM_POS_ACTUATORS = ("palm_x_pos", "palm_z_pos", "palm_rot_pos")
PALM_VEL_ACTUATORS = ("palm_x_vel", "palm_z_vel", "palm_rot_vel")
FINGER_GAP = 0.002
"""Clearance between the closed finger bar and the top face of a flat-lying object (m)."""


@dataclass(frozen=True)
class SceneParams:
    """Every physical number of the scene that the environment exposes as a kwarg."""

    object: ObjectSpec
    palm: PalmSpec = field(default_factory=PalmSpec)
    finger: FingerSpec | None = None
    table_friction: float = 0.5
    finger_friction: float = 1.0
    servo_kp: tuple[float, float, float] = (2.0e4, 2.0e4, 300.0)
    """Position gains of the palm servos (x, z, rotation), N/m and N m/rad."""
    servo_kv: tuple[float, float, float] = (300.0, 300.0, 6.0)
    """Velocity gains of the palm servos, N s/m and N m s/rad."""

    def replace(self, **changes) -> SceneParams:
        return dataclasses.replace(self, **changes)


def _box_inertia(mass: float, half: np.ndarray) -> np.ndarray:
    x, y, z = 2.0 * half
    return mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])


def object_half_sizes(obj: ObjectSpec) -> np.ndarray:
    """MuJoCo box half sizes of the object geom: body x = length, y = depth, z = thickness."""
    return np.array([obj.length, obj.depth, obj.thickness]) / 2.0


def finger_layout(finger: FingerSpec, obj: ObjectSpec, palm: PalmSpec) -> dict[str, np.ndarray]:
    """Finger hinge position and geom sizes/positions so the closed bar lies over the lying object."""
    post_h = obj.thickness + FINGER_GAP + finger.thickness / 2.0  # hinge (palm top) to bar centre
    hinge_x = min(obj.length + 0.02, palm.length - finger.thickness)
    return {
        "hinge_pos": np.array([hinge_x, 0.0, palm.thickness]),
        "post_size": np.array([finger.thickness / 2.0, finger.width / 2.0, post_h / 2.0]),
        "post_pos": np.array([0.0, 0.0, post_h / 2.0]),
        "bar_size": np.array([finger.bar_length / 2.0, finger.width / 2.0, finger.thickness / 2.0]),
        "bar_pos": np.array([-finger.bar_length / 2.0, 0.0, post_h]),
    }


def build_model(params: SceneParams) -> mujoco.MjModel:
    """Compile the scene for ``params`` (the finger is removed when ``params.finger`` is None)."""
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    if params.finger is None:
        for name in ("finger_object", "finger_post_object"):
            spec.delete(spec.pair(name))
        spec.delete(spec.actuator("finger"))
        spec.delete(spec.sensor("finger_object"))
        spec.delete(spec.body("finger"))
    model = spec.compile()
    apply_params(model, params)
    return model


def apply_params(model: mujoco.MjModel, params: SceneParams, data: mujoco.MjData | None = None) -> None:
    """Write ``params`` into a compiled model in place and recompute its derived constants.

    Sizes, masses and inertias, contact-pair frictions and servo gains are changed; ``mj_setConst``
    then recomputes what MuJoCo derives from them (subtree masses, inverse weights).
    """
    obj, palm = params.object, params.palm
    _set_box(model, "object", object_half_sizes(obj))
    oid = model.body("object").id
    model.body_mass[oid] = obj.mass
    model.body_inertia[oid] = _box_inertia(obj.mass, object_half_sizes(obj))

    palm_half = np.array([palm.length, palm.width, palm.thickness]) / 2.0
    _set_box(model, "palm", palm_half)
    model.geom_pos[model.geom("palm").id] = [palm_half[0], 0.0, palm_half[2]]
    pid = model.body("palm").id
    finger_mass = 0.0
    if params.finger is not None:
        lay = finger_layout(params.finger, obj, palm)
        fid = model.body("finger").id
        model.body_pos[fid] = lay["hinge_pos"]
        for g in ("post", "bar"):
            gid = model.geom(f"finger_{g}").id
            _set_box(model, f"finger_{g}", lay[f"{g}_size"])
            model.geom_pos[gid] = lay[f"{g}_pos"]
        finger_mass = float(model.body_mass[fid])
    model.body_mass[pid] = palm.mass - finger_mass if params.finger is not None else palm.mass
    model.body_ipos[pid] = [palm_half[0], 0.0, palm_half[2]]
    model.body_inertia[pid] = _box_inertia(float(model.body_mass[pid]), palm_half)

    _set_pair_friction(model, "palm_object", obj.friction)
    _set_pair_friction(model, "object_table", params.table_friction)
    _set_pair_friction(model, "palm_table", params.table_friction)
    if params.finger is not None:
        _set_pair_friction(model, "finger_object", params.finger_friction)
        _set_pair_friction(model, "finger_post_object", params.finger_friction)

    for name, kp in zip(PALM_POS_ACTUATORS, params.servo_kp, strict=True):
        aid = model.actuator(name).id
        model.actuator_gainprm[aid, 0] = kp
        model.actuator_biasprm[aid, 1] = -kp
    for name, kv in zip(PALM_VEL_ACTUATORS, params.servo_kv, strict=True):
        aid = model.actuator(name).id
        model.actuator_gainprm[aid, 0] = kv
        model.actuator_biasprm[aid, 2] = -kv

    scratch = data if data is not None else mujoco.MjData(model)
    mujoco.mj_setConst(model, scratch)


def _set_box(model: mujoco.MjModel, geom: str, half: np.ndarray) -> None:
    gid = model.geom(geom).id
    model.geom_size[gid] = half
    model.geom_rbound[gid] = float(np.linalg.norm(half))
    model.geom_aabb[gid] = np.concatenate([np.zeros(3), half])


def _set_pair_friction(model: mujoco.MjModel, pair: str, mu: float) -> None:
    if not (math.isfinite(mu) and mu >= 0.0):
        raise ValueError(f"friction of contact pair {pair!r} must be finite and >= 0, got {mu!r}")
    pid = model.pair(pair).id
    model.pair_friction[pid, :2] = mu
