"""Reference policies to compare the expert against (and for residual learning to start from).

* :class:`RandomPolicy` — uniform actions, seeded per episode (the reference minimum score).
* :class:`ZeroPolicy` — the zero action: the palm's velocity reference stays zero.
* :class:`SlideUnderPolicy` — the naive strike docs/environments.md measured: accelerate to Table I's
  impact speed, strike, slide the flat palm under the object and stop. It gets the object onto the palm
  every time and lands it hard every time (``hard_landing``).
* :class:`SpinMatchPolicy` — a feedback controller: strike as above, then tilt the palm up towards the
  object while it rolls and blend into matching its spin as the gap closes (observed ``rel_angle``
  γ_o − γ_r and ``object_spin`` ω_o), so that it lands softly; once landed, turn palm and object to
  Table I's final attitude (strategy II: close the finger). Nominal parameters succeed on some
  unrandomised starts and rarely under ``hard`` randomisation: a baseline with a large gap for
  residual learning.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from dyngrasp_env.envs.base import HOLD, OBS_INDEX
from dyngrasp_env.show import slide_under_action


class RandomPolicy:
    """Uniform actions from the env's action space, seeded per episode (``reference min score``)."""

    name = "random"

    def __init__(self, env: gym.Env, seed: int = 0) -> None:
        self.space = env.action_space
        self.base_seed = seed
        self.rng = np.random.default_rng(seed)

    def seed(self, episode_seed: int) -> None:
        """Actions of an episode depend only on (base seed, episode seed)."""
        self.rng = np.random.default_rng([self.base_seed, episode_seed])

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        pass

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return self.rng.uniform(self.space.low, self.space.high).astype(self.space.dtype)


class ZeroPolicy:
    """The zero action: the palm's velocity reference is zero (strategy II: finger at mid-range)."""

    name = "zero"

    def __init__(self, action_space: gym.spaces.Box) -> None:
        self._zero = np.zeros(action_space.shape, dtype=action_space.dtype)

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        pass

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return self._zero.copy()


class SlideUnderPolicy:
    """The naive strike of :func:`dyngrasp_env.show.slide_under_action` as a policy."""

    name = "slide-under"

    def __init__(self, env: gym.Env) -> None:
        self.env = env
        self.t_max = env.unwrapped.max_episode_seconds

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        pass

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """From the observation alone (its time and palm x)."""
        t = float(obs[OBS_INDEX["time"]]) * self.t_max
        return slide_under_action(self.env, t, palm_x=float(obs[OBS_INDEX["palm_x"]]))


class SpinMatchPolicy:
    """Strike, tilt up to meet the rolling object, match its spin as it lands, turn to the final attitude.

    ``meet_angle`` (rad) is where the palm waits for the object, ``k_up`` (1/s) how fast it goes there,
    ``blend_angle`` (rad) the relative angle below which the palm's spin follows the object's,
    ``roll_speed`` the palm's forward speed after the strike as a multiple of the impact speed,
    ``lift_speed`` (m/s) its upward speed then, ``k_attitude`` (1/s) and ``max_spin`` (rad/s) the
    turn to the final attitude after landing. Reads the env's ``info`` (phase and time).
    """

    name = "spin-match"

    def __init__(
        self,
        env: gym.Env,
        meet_angle: float = 0.7,
        k_up: float = 8.0,
        blend_angle: float = 0.5,
        roll_speed: float = 1.0,
        lift_speed: float = 0.2,
        k_attitude: float = 4.0,
        max_spin: float = 6.0,
    ) -> None:
        self._u = env.unwrapped
        self._shape, self._dtype = env.action_space.shape, env.action_space.dtype
        self.meet_angle, self.k_up, self.blend_angle = meet_angle, k_up, blend_angle
        self.roll_speed, self.lift_speed = roll_speed, lift_speed
        self.k_attitude, self.max_spin = k_attitude, max_spin

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        pass

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        u = self._u
        v, t_hit = u.task.impact_speed, u.task.paper_switching_times[0]
        palm_angle = float(obs[OBS_INDEX["palm_angle"]])
        obj_spin, rel_angle = float(obs[OBS_INDEX["object_spin"]]), float(obs[OBS_INDEX["rel_angle"]])
        phase = info["phase"]
        vz = 0.0
        if phase == 0:
            vx, w = -v * min(1.0, (info["time"] + u.dt) / t_hit), 0.0
        elif phase < HOLD:
            vx, vz = -self.roll_speed * v, self.lift_speed
            s = min(1.0, max(0.0, 1.0 - rel_angle / self.blend_angle))
            w = s * obj_spin + (1.0 - s) * self.k_up * (self.meet_angle - palm_angle)
        else:
            vx = 0.0
            w = float(
                np.clip(self.k_attitude * (u.target_attitude - palm_angle), -self.max_spin, self.max_spin)
            )
        a = np.zeros(self._shape, self._dtype)
        a[0], a[1] = vx / u.action_scale[0], vz / u.action_scale[1]
        a[2] = np.clip(w / u.action_scale[2], -1.0, 1.0)
        if a.shape[0] == 4:
            a[3] = 1.0 if phase == HOLD else -1.0
        return a
