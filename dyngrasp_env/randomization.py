"""Domain randomisation: documented ranges, three presets, sampled from the ``reset(seed=...)`` generator.

Scales multiply the nominal value of the task (so the same preset fits every object); offsets are
added in metres or radians. Every range is uniform and inclusive. ``"hard"`` is the range docs/environments.md
records open-loop trajectories to fail under (cuboid mass 0.2–0.45 kg, palm friction 0.4–0.7,
table friction 0.3–0.8 around the nominal 0.5, placement ±1 cm, size ±10 %).

| field | ``none`` | ``default`` | ``hard`` |
|---|---|---|---|
| object_mass_scale | 1 | 0.85 – 1.15 | 0.667 – 1.5 |
| object_size_scale | 1 | 0.95 – 1.05 | 0.9 – 1.1 |
| palm_friction_scale | 1 | 0.85 – 1.15 | 0.727 – 1.273 |
| table_friction_scale | 1 | 0.8 – 1.2 | 0.6 – 1.6 |
| object_x_offset (m) | 0 | ±0.005 | ±0.01 |
| palm_x_offset (m) | 0 | ±0.003 | ±0.005 |
| palm_z_offset (m) | 0 | 0 – 0.0005 | 0 – 0.001 |
| palm_angle_offset (rad) | 0 | 0 – 0.02 | 0 – 0.05 |
| servo_gain_scale | 1 | 0.9 – 1.1 | 0.7 – 1.3 |
| obs_noise_pos (m, rad) | 0 | 0.0005 | 0.001 |
| obs_noise_vel (m/s, rad/s) | 0 | 0.005 | 0.01 |

The palm's start tilt is only ever raised at the rear (a lowered rear would start inside the table).
Length and thickness of the object are scaled independently; ``servo_gain_scale`` is drawn once and
multiplies both kp and kv of all three palm servos (a softer or stiffer arm).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from dyngrasp_env.scene import SceneParams

Range = tuple[float, float]


@dataclass(frozen=True)
class RandomizationConfig:
    """Uniform ranges of every randomised quantity (see the module table)."""

    object_mass_scale: Range = (1.0, 1.0)
    object_size_scale: Range = (1.0, 1.0)
    palm_friction_scale: Range = (1.0, 1.0)
    table_friction_scale: Range = (1.0, 1.0)
    object_x_offset: Range = (0.0, 0.0)
    palm_x_offset: Range = (0.0, 0.0)
    palm_z_offset: Range = (0.0, 0.0)
    palm_angle_offset: Range = (0.0, 0.0)
    servo_gain_scale: Range = (1.0, 1.0)
    obs_noise_pos: float = 0.0
    obs_noise_vel: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            is_range = f.name not in ("obs_noise_pos", "obs_noise_vel")
            if not _is_number_or_range(v, is_range):
                want = ("a range [low, high] of two numbers (a fixed value x: [x, x])" if is_range
                        else "one number (a standard deviation)")
                raise ValueError(f"randomization {f.name}={v!r}: expected {want}")
            vals = v if isinstance(v, tuple) else (v,)
            if isinstance(v, tuple) and (len(v) != 2 or v[0] > v[1]):
                raise ValueError(f"randomization range {f.name}={v!r} must be (low, high) with low <= high")
            if not all(np.isfinite(vals)):
                raise ValueError(f"randomization {f.name}={v!r} must be finite")
        for name in ("object_mass_scale", "object_size_scale", "palm_friction_scale", "table_friction_scale",
                     "servo_gain_scale"):
            if getattr(self, name)[0] <= 0.0:
                raise ValueError(f"randomization {name}={getattr(self, name)!r} must be positive")
        for name in ("obs_noise_pos", "obs_noise_vel"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"randomization {name}={getattr(self, name)!r} must be non-negative")

    @property
    def is_trivial(self) -> bool:
        return self == PRESETS["none"]


def _is_number_or_range(v: Any, is_range: bool) -> bool:
    """``v`` is a real number (``is_range`` False) or a tuple of two (``is_range`` True)."""

    def number(x: Any) -> bool:
        return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)

    if not is_range:
        return number(v)
    return isinstance(v, tuple) and len(v) == 2 and all(number(x) for x in v)


PRESETS: dict[str, RandomizationConfig] = {
    "none": RandomizationConfig(),
    "default": RandomizationConfig(
        object_mass_scale=(0.85, 1.15), object_size_scale=(0.95, 1.05), palm_friction_scale=(0.85, 1.15),
        table_friction_scale=(0.8, 1.2), object_x_offset=(-0.005, 0.005), palm_x_offset=(-0.003, 0.003),
        palm_z_offset=(0.0, 0.0005), palm_angle_offset=(0.0, 0.02), servo_gain_scale=(0.9, 1.1),
        obs_noise_pos=0.0005, obs_noise_vel=0.005,
    ),
    "hard": RandomizationConfig(
        object_mass_scale=(0.667, 1.5), object_size_scale=(0.9, 1.1), palm_friction_scale=(0.727, 1.273),
        table_friction_scale=(0.6, 1.6), object_x_offset=(-0.01, 0.01), palm_x_offset=(-0.005, 0.005),
        palm_z_offset=(0.0, 0.001), palm_angle_offset=(0.0, 0.05), servo_gain_scale=(0.7, 1.3),
        obs_noise_pos=0.001, obs_noise_vel=0.01,
    ),
}


def make_config(randomization: str | RandomizationConfig | dict[str, Any]) -> RandomizationConfig:
    """A config from a preset name, a config, or a dict ``{"preset": name, field: value, ...}``."""
    if isinstance(randomization, RandomizationConfig):
        return randomization
    if isinstance(randomization, str):
        if randomization not in PRESETS:
            raise ValueError(
                f"unknown randomization preset {randomization!r}; valid presets: {', '.join(PRESETS)}"
            )
        return PRESETS[randomization]
    if isinstance(randomization, dict):
        overrides = dict(randomization)
        base = make_config(overrides.pop("preset", "none"))
        valid = [f.name for f in dataclasses.fields(RandomizationConfig)]
        bad = [k for k in overrides if k not in valid]
        if bad:
            raise ValueError(
                f"unknown randomization field(s) {bad}; valid fields: preset, {', '.join(valid)}"
            )
        overrides = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
        return dataclasses.replace(base, **overrides)
    raise TypeError(
        f"randomization must be a preset name, dict or RandomizationConfig, got {randomization!r}"
    )


@dataclass(frozen=True)
class Sample:
    """One draw: the scene's physical parameters and the initial-placement offsets."""

    params: SceneParams
    object_x_offset: float
    palm_offset: tuple[float, float, float]


def sample(config: RandomizationConfig, nominal: SceneParams, rng: np.random.Generator) -> Sample:
    """Draw one :class:`Sample` around ``nominal``; a trivial config returns ``nominal`` unchanged."""

    def u(r: Range) -> float:
        return float(r[0]) if r[0] == r[1] else float(rng.uniform(r[0], r[1]))

    obj = nominal.object
    obj = dataclasses.replace(
        obj,
        mass=obj.mass * u(config.object_mass_scale),
        length=obj.length * u(config.object_size_scale),
        thickness=obj.thickness * u(config.object_size_scale),
        friction=obj.friction * u(config.palm_friction_scale),
    )
    g = u(config.servo_gain_scale)
    params = nominal.replace(
        object=obj,
        table_friction=nominal.table_friction * u(config.table_friction_scale),
        servo_kp=tuple(k * g for k in nominal.servo_kp),
        servo_kv=tuple(k * g for k in nominal.servo_kv),
    )
    return Sample(
        params=params,
        object_x_offset=u(config.object_x_offset),
        palm_offset=(u(config.palm_x_offset), u(config.palm_z_offset), u(config.palm_angle_offset)),
    )
