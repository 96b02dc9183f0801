"""State estimation: a Kalman filter over the palm and the object that knows the phases.

The observation (``README`` "Observations") carries the palm's and the object's pose and velocity, the
object relative to the palm in the palm frame, and the servo tracking error, with N(0, σ_p²) noise on every
pose entry and N(0, σ_v²) on every velocity entry (the env's ``obs_noise_pos`` / ``obs_noise_vel``); the servo
error, the contact flags and the time are exact. :class:`StateEstimator` fuses all eighteen noisy entries
with three models, each the one that predicts best in its phase (``docs/notes/2026-12-22-state-estimation.md``
has the numbers; ``benchmarks/estimator_models.py`` measures them):

* **the servo-tracked palm.** The palm's position servo integrates our velocity command ``u`` into its
  reference (MuJoCo ``intvelocity``), so the reference is the dead-reckoned ``r_k = r_0 + Σ u Δt`` (clipped to
  the actuators' ``actrange``) up to the unknown start offset ``b = r_0 − r̂_0``; with the exact servo error
  ``e_k`` the palm's pose is ``p_r = r_k − e_k + b``: one constant 3-vector to estimate, which the filter
  does to σ_p/√n. The palm's velocity follows from the servo law ``m a = k_p e + k_v (u − v)`` at its fast
  equilibrium, ``v_r(t+Δt) = u + (k_p/k_v) e(t+Δt) + w_r`` (``k_p/k_v`` per axis, unchanged by the env's
  servo gain randomisation, which scales both), with ``w_r`` ~ N(0, ``servo_velocity_sd``²): 0.3 mm/s while
  the palm is free, 1 cm/s in contact, against 3–14 cm/s for a constant-velocity palm.
* **the standing object** (before the strike: static to 1 µm in x and the angle, 15 µm of settling in z):
  ``p_o`` constant, ``v_o = 0`` exactly; its pose is the mean of its measurements, σ_p/√(2n) with the
  relative pose fused (the expert's ``average_object_x`` is the first entry of this, σ_p/√n).
* **the struck object.** At the strike (first palm–object contact, or an observed spin above
  ``impact_spin``) the filter is re-initialised from the measurements: the object's velocity prior becomes
  N(0, ``impact_velocity_sd``²) and its pose prior is widened by ``impact_position_sd``. From then on the
  object is a constant-velocity body driven by continuous white acceleration of spectral density
  ``q = a² Δt`` per axis (``a`` = ``object_accel_sd``, the RMS of the measured Δv/Δt): ``p⁺ = p + Δt v``,
  ``v⁺ = v``, ``Q = q [[Δt³/3, Δt²/2], [Δt²/2, Δt]]``. Unlike a piecewise-constant acceleration (whose
  rank-one ``Q`` claims ``p⁺ − p = Δt (v + v⁺)/2`` exactly and, with a spin measured to 5 mrad/s, trusts the
  angle to 0.05 mrad), this ``Q`` leaves the trapezoid rule an error of sd √(q Δt³/12): 0.13 mm and 4.8 mrad,
  the measured 0.12–0.15 mm and 4.4–5.4 mrad. The model's rolling phase (the struck point pinned to the
  palm's edge, Eq. 5) and the object carried rigidly by the palm predict worse than this in every contact
  phase; the impact map (Eq. 4) misses the post-impact velocity by 10–200 σ_v.

State ``x = [b, v_r, p_o, v_o]`` (12: each ``(x, z, angle)``), Gaussian ``N(x̂, P)``. Each step, with the
command ``u`` executed since the last observation and the new observation ``z`` (entries 0–17):

* predict: ``r ← clip(r + u Δt)``, ``c = r − e`` (``e``: the new servo error, exact);
  ``x̂⁻ = F x̂ + G``, ``P⁻ = F P Fᵀ + Q`` with ``F`` = identity on ``b``, zero on ``v_r`` (``G`` puts the servo
  model's ``u + (k_p/k_v) e`` there, ``Q`` its variance), the object's model above;
* update (extended Kalman filter): ``h(x) = [c + b, v_r, p_o, v_o, Rᵀ(p_o − p_r), ω_o − ω_r, Rᵀ(v_o − v_r
  + ω_r × (p_o − p_r))]`` with ``R = R(γ_r)``, ``p_r = c + b`` (the env's own relative pose and velocity, in
  the observation's order), ``H = ∂h/∂x`` at ``x̂⁻``, ``S = H P⁻ Hᵀ + R_z``, ``K = P⁻ Hᵀ S⁻¹``,
  ``x̂ = x̂⁻ + K (z − h(x̂⁻))`` (angle innovations wrapped to [−π, π)),
  ``P = (I − K H) P⁻ (I − K H)ᵀ + K R_z Kᵀ`` (Joseph form), ``R_z = diag(σ_p² or σ_v² per entry)``.

:meth:`StateEstimator.observation` gives an observation with entries 0–17 replaced by ``h(x̂)``, so any
observation-fed law (the expert's) can act on the estimate unchanged. Its parameters are data:
``expert/configs/estimator.yaml`` (:class:`EstimatorSettings`); σ_p and σ_v are the env's randomisation spec.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from scipy.stats import chi2

from dyngrasp_env.envs.base import OBS_INDEX, OBS_SLICE
from dyngrasp_env.vocabulary import wrap_angle

CONFIG_PATH = Path(__file__).parent / "configs" / "estimator.yaml"
"""The shipped estimator settings."""

class EstimatorMode(str, enum.Enum):
    """Which model the estimator predicts the object with (:attr:`StateEstimator.phase`), decided from the
    measurements: not the env's :class:`~dyngrasp_env.vocabulary.Phase` (the strike is detected here)."""

    STANDING = "standing"
    """The object stands on the table, static."""
    STRUCK = "struck"
    """From the detected strike on: the object moves at constant velocity."""

    def __str__(self) -> str:
        return self.value


STANDING, STRUCK = EstimatorMode.STANDING, EstimatorMode.STRUCK

NZ = 18
"""Observation entries the filter measures: poses and velocities of palm, object and object-in-palm."""
_POS_Z = np.array([0, 1, 2, 6, 7, 8, 12, 13, 14])
_ANGLE_Z = np.array([2, 8, 14])
B, VR, PO, VO = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
"""Blocks of the state ``x = [b, v_r, p_o, v_o]``."""


def _triple(name: str, v: Any, positive: bool = True) -> tuple[float, float, float]:
    try:
        t = tuple(float(x) for x in v)
    except TypeError as e:
        raise ValueError(f"estimator setting {name} must be three numbers (x, z, angle), got {v!r}") from e
    if len(t) != 3 or not all(math.isfinite(x) and (x > 0 if positive else x >= 0) for x in t):
        raise ValueError(f"estimator setting {name} must be three finite {'positive' if positive else ''} "
                         f"numbers (x, z, angle), got {v!r}")
    return t  # type: ignore[return-value]


@dataclass(frozen=True)
class EstimatorSettings:
    """The filter's parameters (module doc); :meth:`load` reads ``expert/configs/estimator.yaml``.

    Triples are (x, z, angle). Every entry is validated: a missing, unknown, non-finite or non-positive one
    raises ``ValueError`` with its name.
    """

    servo_velocity_sd_standing: tuple[float, float, float]
    servo_velocity_sd_moving: tuple[float, float, float]
    object_accel_sd: tuple[float, float, float]
    impact_spin: float
    impact_position_sd: tuple[float, float, float]
    impact_velocity_sd: tuple[float, float, float]
    noise_floor_pos: float
    noise_floor_vel: float
    initial_sd: tuple[float, float, float]
    model_gate: float

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                object.__setattr__(self, f.name, _triple(f.name, v))
            elif not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"estimator setting {f.name} must be a finite positive number, got {v!r}")
        if not self.model_gate < 1.0:
            raise ValueError(f"estimator setting model_gate must be a probability below 1, got "
                             f"{self.model_gate!r}")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EstimatorSettings:
        """From the YAML layout (``servo_velocity_sd: {standing: [...], moving: [...]}``, the rest flat)."""
        if not isinstance(d, dict):
            raise ValueError(f"estimator settings must be a mapping, got {type(d).__name__}")
        d = dict(d)
        servo = d.pop("servo_velocity_sd", None)
        if not isinstance(servo, dict) or set(servo) != {"standing", "moving"}:
            raise ValueError(f"estimator setting servo_velocity_sd must map standing and moving to three "
                             f"numbers each, got {servo!r}")
        d["servo_velocity_sd_standing"], d["servo_velocity_sd_moving"] = servo["standing"], servo["moving"]
        names = {f.name for f in dataclasses.fields(cls)}
        unknown, missing = sorted(set(d) - names), sorted(names - set(d))
        if unknown or missing:
            raise ValueError(f"estimator settings: unknown {unknown}, missing {missing}")
        tuples = {f.name for f in dataclasses.fields(cls) if "tuple" in str(f.type)}
        return cls(**{k: tuple(v) if k in tuples and isinstance(v, (list, tuple)) else v
                      for k, v in d.items()})

    @classmethod
    def load(cls, path: str | Path | None = None) -> EstimatorSettings:
        """The settings in ``path`` (default :data:`CONFIG_PATH`)."""
        with open(CONFIG_PATH if path is None else path) as f:
            return cls.from_dict(yaml.safe_load(f))


class StateEstimator:
    """The phase-aware Kalman filter of the module doc over the palm and the object.

    Args:
        dt: the control period (s): the time between observations.
        pos_sd: the observation noise sd on poses (m, rad); zero is replaced by the settings' noise floor.
        vel_sd: the observation noise sd on velocities (m/s, rad/s); zero likewise.
        servo_ratio: ``k_p / k_v`` of the palm's x, z and hinge servos (1/s).
        act_range: ``(low, high)`` of the servo references (the position actuators' ``actrange``).
        settings: default :meth:`EstimatorSettings.load`.

    :meth:`for_env` reads all of these from an env. Use: :meth:`reset` with the first observation, then
    :meth:`update` with each new observation and the velocity command executed since the previous one.
    """

    def __init__(self, dt: float, pos_sd: float, vel_sd: float, servo_ratio: Any, act_range: tuple[Any, Any],
                 settings: EstimatorSettings | None = None) -> None:
        for name, v in (("dt", dt), ("pos_sd", pos_sd), ("vel_sd", vel_sd)):
            sd = "sd" in name
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= (0 if sd else 1e-9)):
                kind = "non-negative" if sd else "positive"
                raise ValueError(f"StateEstimator {name} must be a finite {kind} number, got {v!r}")
        self.settings = EstimatorSettings.load() if settings is None else settings
        s = self.settings
        self.dt = float(dt)
        self.pos_sd = max(float(pos_sd), s.noise_floor_pos)
        self.vel_sd = max(float(vel_sd), s.noise_floor_vel)
        self.servo_ratio = np.array(_triple("servo_ratio", servo_ratio))
        self.act_low = np.asarray(act_range[0], float).reshape(3)
        self.act_high = np.asarray(act_range[1], float).reshape(3)
        sd = np.full(NZ, self.vel_sd)
        sd[_POS_Z] = self.pos_sd
        self._r = sd * sd
        self._R = np.diag(self._r)
        self._R_vel3 = self.vel_sd**2 * np.eye(3)
        self._I12 = np.eye(12)
        a = np.asarray(s.object_accel_sd)
        h = self.dt
        q = a**2 * h  # the spectral density that gives Var(Δv) = (a Δt)²
        self._Q_object = np.block([[np.diag(q * h**3 / 3), np.diag(q * h**2 / 2)],
                                   [np.diag(q * h**2 / 2), np.diag(q * h)]])
        self._Q_servo = {STANDING: np.diag(np.square(s.servo_velocity_sd_standing)),
                         STRUCK: np.diag(np.square(s.servo_velocity_sd_moving))}
        self._F_hold = np.eye(12)  # standing, and the strike's own step
        self._F_hold[VR, VR] = 0.0
        self._F_hold[VO, VO] = 0.0
        self._F_struck = np.eye(12)
        self._F_struck[VR, VR] = 0.0
        self._F_struck[PO, VO] = h * np.eye(3)
        self._H0 = np.zeros((NZ, 12))
        self._H0[0:12, 0:12] = np.eye(12)
        self._H0[14, 8], self._H0[14, 2] = 1.0, -1.0
        self._H0[17, 11], self._H0[17, 5] = 1.0, -1.0
        self._gate_nis = float(chi2.ppf(s.model_gate, 3))
        self.gated = 0  # velocity priors widened by the model-failure gate (this episode)
        self._x: np.ndarray | None = None
        self._P = np.zeros((12, 12))
        self._ref = np.zeros(3)
        self._c = np.zeros(3)
        self._t = -math.inf
        self.phase = STANDING

    @classmethod
    def for_env(cls, env: gym.Env, settings: EstimatorSettings | None = None) -> StateEstimator:
        """The estimator for ``env``: its control period, its randomisation spec's observation noise, its
        servos' ``k_p/k_v`` and reference ranges."""
        u = env.unwrapped
        cfg = u.randomization
        p = u.nominal_params
        ratio = np.asarray(p.servo_kp, float) / np.asarray(p.servo_kv, float)
        m = u.model
        ids = [m.actuator(f"{j}_pos").id for j in ("palm_x", "palm_z", "palm_rot")]
        rng = m.actuator_actrange[ids]
        return cls(u.dt, cfg.obs_noise_pos, cfg.obs_noise_vel, ratio, (rng[:, 0], rng[:, 1]), settings)

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> np.ndarray:
        """The estimated ``[p_r, v_r, p_o, v_o]`` (12; poses (x, z, angle), angles not wrapped)."""
        x = self._require()
        return np.concatenate([self._c + x[B], x[VR], x[PO], x[VO]])

    @property
    def covariance(self) -> np.ndarray:
        """Covariance of :attr:`state` (12 × 12; ``c`` is known, so it is that of ``x``)."""
        self._require()
        return self._P.copy()

    @property
    def reference(self) -> np.ndarray:
        """The estimated servo reference (the dead-reckoned one plus the estimated offset ``b``)."""
        return self._ref + self._require()[B]

    def _require(self) -> np.ndarray:
        if self._x is None:
            raise RuntimeError("StateEstimator used before reset(obs)")
        return self._x

    # ------------------------------------------------------------------ filter
    def _check_obs(self, obs: Any) -> np.ndarray:
        z = np.asarray(obs, dtype=float)
        if z.ndim != 1 or z.shape[0] <= OBS_INDEX["time"]:
            raise ValueError(f"observation must be a flat vector of at least {OBS_INDEX['time'] + 1} entries "
                             f"(the env's layout), got shape {z.shape}")
        if not np.all(np.isfinite(z)):
            bad = np.flatnonzero(~np.isfinite(z)).tolist()
            raise ValueError(f"observation has non-finite entries at {bad}")
        return z

    def reset(self, obs: Any) -> None:
        """A new episode from its first observation: the palm and the object at rest, the object standing;
        broad priors (``initial_sd``) on the servo offset and the object's pose: the observation sets them."""
        z = self._check_obs(obs)
        e = z[OBS_SLICE["servo_err"]]
        self._ref = z[OBS_SLICE["palm_pose"]] + e  # dead reckoning starts at the first observed reference
        self._c = self._ref - e
        self._t = float(z[OBS_INDEX["time"]])
        self.phase = STANDING
        self.gated = 0
        s = np.asarray(self.settings.initial_sd)
        self._x = np.zeros(12)
        self._x[VR] = self.servo_ratio * e  # the palm at the servo model's velocity for a zero command
        self._x[PO] = z[OBS_SLICE["object_pose"]]
        self._P = np.zeros((12, 12))
        self._P[B, B] = np.diag(s * s)
        self._P[VR, VR] = np.diag(np.square(self.settings.servo_velocity_sd_standing))
        self._P[PO, PO] = np.diag(s * s)
        self._update(z)

    def update(self, obs: Any, command: Any) -> None:
        """Predict over one control period with the palm velocity ``command`` (m/s, m/s, rad/s) that the env
        executed since the last observation, then correct with ``obs``. An observation already seen (same
        time) is not used twice; an earlier time means a new episode: :meth:`reset`."""
        z = self._check_obs(obs)
        u = np.asarray(command, dtype=float)
        if u.shape != (3,) or not np.all(np.isfinite(u)):
            raise ValueError(f"command must be 3 finite palm velocities (v_x, v_z, ω), got {command!r}")
        self._require()
        t = float(z[OBS_INDEX["time"]])
        if t < self._t - 1e-12:
            self.reset(z)
            return
        if t <= self._t + 1e-12:
            return
        self._t = t
        self._predict(z, u)
        self._update(z)

    def _struck(self, z: np.ndarray) -> bool:
        return bool(z[OBS_INDEX["contact_palm_object"]] > 0.5
                    or abs(z[OBS_INDEX["object_spin"]]) > self.settings.impact_spin)

    def _predict(self, z: np.ndarray, u: np.ndarray) -> None:
        s, x, P, h = self.settings, self._x, self._P, self.dt
        e = z[OBS_SLICE["servo_err"]]
        self._ref = np.clip(self._ref + u * h, self.act_low, self.act_high)
        self._c = self._ref - e
        strike = self.phase == STANDING and self._struck(z)
        if strike:
            self.phase = STRUCK
        # F: identity on b and p_o, zero on v_r; v_o ← v_o (struck), 0 (standing); p_o += Δt v_o (struck)
        F = self._F_struck if self.phase == STRUCK and not strike else self._F_hold
        x = F @ x
        P = F @ P @ F.T
        x[VR] = u + self.servo_ratio * e
        P[VR, VR] += self._Q_servo[self.phase]
        if strike:  # re-initialisation: a broad prior that the next measurements set
            x[VO] = 0.0
            P[VO, :] = 0.0
            P[:, VO] = 0.0
            P[VO, VO] = np.diag(np.square(s.impact_velocity_sd))
            P[PO, PO] += np.diag(np.square(s.impact_position_sd))
        elif self.phase == STRUCK:
            P[6:12, 6:12] += self._Q_object
        self._x, self._P = x, P

    def _h(self, x: np.ndarray, jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        c = self._c
        prx, prz, g = float(c[0] + x[0]), float(c[1] + x[1]), float(c[2] + x[2])
        vrx, vrz, w, pox, poz, go, vox, voz, wo = (float(v) for v in x[3:12])
        C, S = math.cos(g), math.sin(g)
        dx, dz = pox - prx, poz - prz
        dvx, dvz = vox - vrx + w * dz, voz - vrz - w * dx
        rx, rz = C * dx + S * dz, -S * dx + C * dz
        rvx, rvz = C * dvx + S * dvz, -S * dvx + C * dvz
        hz = np.array([prx, prz, g, vrx, vrz, w, pox, poz, go, vox, voz, wo,
                       rx, rz, go - g, rvx, rvz, wo - w])
        if not jacobian:
            return hz, None
        H = self._H0.copy()  # the constant entries: identities on the absolute blocks, ±1 on the angles
        # relative pose: ∂/∂(dx, dz) is the rotation, ∂/∂γ_r the rotation's derivative; dx = x_o − x_r
        H[12, 6], H[12, 7], H[13, 6], H[13, 7] = C, S, -S, C
        H[12, 0], H[12, 1], H[13, 0], H[13, 1] = -C, -S, S, -C
        H[12, 2], H[13, 2] = rz, -rx
        # relative velocity: dv = v_o − v_r + ω_r × (p_o − p_r), rotated
        H[15, 9], H[15, 10], H[16, 9], H[16, 10] = C, S, -S, C
        H[15, 3], H[15, 4], H[16, 3], H[16, 4] = -C, -S, S, -C
        H[15, 5], H[16, 5] = C * dz - S * dx, -S * dz - C * dx  # R · ∂dv/∂ω_r, ∂dv/∂ω_r = (dz, −dx)
        # R · ∂dv/∂(dx, dz), ∂dv/∂(dx, dz) = [[0, ω_r], [−ω_r, 0]]
        a, b, cc, d = -S * w, C * w, -C * w, -S * w
        H[15, 6], H[15, 7], H[16, 6], H[16, 7] = a, b, cc, d
        H[15, 0], H[15, 1], H[16, 0], H[16, 1] = -a, -b, -cc, -d
        H[15, 2], H[16, 2] = rvz, -rvx
        return hz, H

    def measure(self, x: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(h(x), H)``: the observation's entries 0–17 that the state ``x`` (default the estimate) predicts,
        and their Jacobian ``∂h/∂x`` (18 × 12)."""
        hz, H = self._h(self._require() if x is None else np.asarray(x, float), True)
        return hz, H  # type: ignore[return-value]

    def _gate(self, z: np.ndarray) -> None:
        """Model failure: where a velocity's innovation ``y`` (palm; object once struck) has a normalised
        square ``yᵀ S⁻¹ y`` above the χ²(3) quantile ``model_gate``, the prior of that velocity (the object's:
        and of its pose, which an impulse within the step moves too) is widened by that square over 3
        (``P ← D P D``, ``D`` = its square root on those entries), so the measurement carries the step."""
        blocks = ((VR, VR), (VO, slice(6, 12))) if self.phase == STRUCK else ((VR, VR),)
        for blk, widen in blocks:
            y = z[blk] - self._x[blk]  # the velocity entries of z and x have the same indices (3–5, 9–11)
            S = self._P[blk, blk] + self._R_vel3
            nis = float(y @ np.linalg.solve(S, y))
            if nis > self._gate_nis:
                d = np.ones(12)
                d[widen] = math.sqrt(nis / 3.0)
                self._P = self._P * np.outer(d, d)
                self.gated += 1

    def _update(self, z: np.ndarray) -> None:
        self._gate(z)
        x, P = self._x, self._P
        hz, H = self._h(x, True)
        y = z[:NZ] - hz
        y[_ANGLE_Z] = wrap_angle(y[_ANGLE_Z])
        PHt = P @ H.T
        Sm = H @ PHt + self._R
        K = np.linalg.solve(Sm, PHt.T).T
        self._x = x + K @ y
        A = self._I12 - K @ H
        self._P = A @ P @ A.T + (K * self._r) @ K.T

    # ------------------------------------------------------------------ output
    def observation(self, obs: Any) -> np.ndarray:
        """``obs`` with its entries 0–17 (poses and velocities of palm, object and object-in-palm) replaced by
        the estimate's (angles wrapped to [−π, π) as the env's); flags, servo error, force, time and the
        finger's entries are the observation's."""
        z = self._check_obs(obs).copy()
        hz, _ = self._h(self._require(), False)
        hz[_ANGLE_Z] = wrap_angle(hz[_ANGLE_Z])
        z[:NZ] = hz
        return z
