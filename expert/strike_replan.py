"""The plan re-made at the strike: the flight model's plan, re-planned from the measured post-strike state.

:class:`StrikeReplanReplay` drives the env like :class:`~expert.replay.PlanReplay` (the planned palm pose
onto the servo reference each step, with the servo lead), with four closed-loop parts:

* **the servos where they start.** The command moves the servo reference *as estimated*
  (:attr:`~expert.estimation.StateEstimator.reference`: our commands integrated plus the estimated start
  offset) onto the target, and the target blends the start offset out (smoothstep over ``shift_blend`` s):
  a palm that starts off the plan's start pose joins the plan instead of tracking it with that offset;
* **the object where it stands.** The plan is made for the nominal object position; the palm's x follows
  it shifted by ``Δx = x̂_o − x̄_o`` (the state estimate of the standing object against the plan's), blended
  in with a smoothstep over ``shift_blend`` s;
* **the strike event.** The plan's clock runs from ``t = 0``; the strike is the estimator's first observed
  palm–object contact, and the re-plan is made ``hold`` s after it (the flight model's hold: the contact
  MuJoCo spreads over 9–17 ms has ended, and the object flies free);
* **the re-plan.** The remaining phases (flight, then catch or grasp) from ``x_0 = (x̄_r(t), x̂_o(t))``: the
  palm's own planned state (a position-servoed palm follows its plan; its measured velocity rings with the
  contact) and the object's estimate, in the plan's frame (``− Δx``). The tail keeps the plan's OCP but
  its own margins (:class:`StrikeReplanSettings`: clearance to the face through the flight and to the
  table after the landing, which the plan itself cannot afford from the end of the hold). It is posed
  with an elastic start (:func:`~expert.solver.elastic.elastic_start`: the measured state may already
  violate the first knot's rows) and solved by IPOPT warm from the plan's tail (``x_0`` a parameter: the
  transcription is built once per policy). A re-plan that IPOPT does not solve is not adopted: the
  current plan is kept and :attr:`StrikeReplanReplay.replan` says so.

Latency: ``latency=L`` (rounded up to control periods) re-plans at the event from the state predicted
``L`` s ahead (the palm's planned state then, the object's estimate carried ballistically) and adopts the
re-plan ``L`` s later, the palm following the current plan meanwhile; it is ``late`` where the measured
solve took longer. ``latency=0`` is the ideal bound (the solve takes no simulated time, not a real-time
controller); ``latency=None`` re-plans from the state at the event and adopts after the measured solve time
(rounded up; not reproducible from a seed).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from dyngrasp_env.envs.base import OBS_INDEX
from dyngrasp_env.vocabulary import GRAVITY, PlanStatus

from .estimation import StateEstimator
from .model.dynamics import NQ, X_O, Z_O
from .ocp import to_solver_problem
from .plan import PlanResult, durations_in_bounds, flight_ocp
from .replay import PlanReplay, plan_states, state_at
from .solver import IpoptTranscription
from .solver.elastic import elastic_guess, elastic_start, merge_start, start_relaxation

SETTINGS_FILE = Path(__file__).parent / "configs" / "strike_replan.yaml"


@dataclass(frozen=True)
class StrikeReplanSettings:
    """``expert/configs/strike_replan.yaml``: the re-planned tail's margins (in place of the plan's), the
    elastic start's penalty, IPOPT's iteration limit and the start blend (s)."""

    margins: dict[str, float]
    elastic_weight: float
    max_iter: int
    shift_blend: float

    @classmethod
    def load(cls, path: Path = SETTINGS_FILE) -> StrikeReplanSettings:
        d = yaml.safe_load(Path(path).read_text())
        return cls({k: float(v) for k, v in d["margins"].items()}, float(d["elastic_weight"]),
                   int(d["max_iter"]), float(d["shift_blend"]))


@dataclass
class StrikeReplan:
    """One re-plan: when the strike was seen, when the re-plan was made and adopted (episode time, s)."""

    contact_t: float
    made_t: float
    adopt_t: float = math.nan
    status: str = "pending"
    solve_time_s: float = math.nan
    iterations: int = 0
    start_relaxation: float = math.nan
    adopted: bool = False
    late: bool = False
    x0: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    def to_json(self) -> dict[str, Any]:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in self.__dict__.items() if k != "x0"}


class StrikeReplanner:
    """The tail of a flight-model plan (its ``flight`` phase on) as an elastic-start IPOPT transcription with
    ``x_0`` a parameter, built once; :meth:`solve` re-plans it from a state."""

    def __init__(self, result: PlanResult, settings: StrikeReplanSettings | None = None) -> None:
        settings = settings or StrikeReplanSettings.load()
        names = [ph.name for ph in result.ocp.phases]
        if "flight" not in names:
            raise ValueError(f"StrikeReplanner needs a flight-model plan, got phases {names}")
        self.result, self.i, self.settings = result, names.index("flight"), settings
        self.durations = durations_in_bounds(result)
        ocp = flight_ocp(result.ocp, margins=settings.margins)
        full = to_solver_problem(ocp, durations=self.durations)
        x_start = np.asarray(result.xs[self.i][0], float)
        tail = full.tail(self.i, 0, x_start, self.durations, free_current=True, free_later=True)
        self.problem = elastic_start(tail, settings.elastic_weight)
        self.nu = tail.phases[0].model.nu
        self.transcription = IpoptTranscription.of_problem(self.problem, max_iter=settings.max_iter)
        self.tail = tail
        self.guess = (result.xs[self.i:], result.us[self.i:], self.durations[self.i:])

    def solve(self, x0: np.ndarray, guess: tuple | None = None):
        """IPOPT from ``guess`` (the tail's ``(xs, us, durations)``; default the plan's own tail), from
        ``x0``: the IPOPT result and the tail's ``xs, us, durations`` (the elastic start joined back)."""
        xs, us, T = guess or self.guess
        n = self.tail.phases[0].n_knots
        durations = [T[0] / n, T[0] * (n - 1) / n, *T[1:]]
        r = self.transcription.solve(*elastic_guess(self.tail, xs, us), durations, x0=x0)
        xs, us, T = merge_start(r.xs, r.us, r.durations, self.nu)
        return r, xs, us, T


class StrikeReplanReplay(PlanReplay):
    """The plan replayed with its x shifted to the observed object and re-planned at the strike (module
    docstring)."""

    name = "strike-replan"

    def __init__(self, env: gym.Env, result: PlanResult, latency: float | None = 0.0,
                 replanner: StrikeReplanner | None = None) -> None:
        if latency is not None and not (math.isfinite(latency) and latency >= 0):
            raise ValueError(
                f"StrikeReplanReplay: latency must be None or a finite time >= 0 (s), got {latency!r}"
            )
        self.replanner = replanner or StrikeReplanner(result)
        super().__init__(env, result)
        self.env, self.plan, self.latency = env, result, latency
        self.shift_blend = self.replanner.settings.shift_blend
        self.hold = float(result.durations[self.replanner.i - 1])
        self.estimator = StateEstimator.for_env(env)
        self.x_object = float(np.asarray(result.xs[0])[0, X_O])
        self._base = (self.t.copy(), self.pose.copy(), self.lead.copy(), self.t_landing)
        self._ts, self._X = plan_states(result)  # what the re-plan reads of the plan
        self._t_touch = float(np.sum(result.durations[:self.replanner.i + 1]))  # the planned touchdown

    def reset(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> None:
        self.t, self.pose, self.lead, self.t_landing = (a.copy() if isinstance(a, np.ndarray) else a
                                                         for a in self._base)
        super().reset(obs, info)
        self.estimator.reset(obs)
        self.replan: StrikeReplan | None = None
        self._pending: tuple | None = None
        self._dx, self._command_v = 0.0, np.zeros(3)
        self._offset = self.estimator.reference - self.pose[0]  # the servos' start against the plan's

    def _blend(self, t: float) -> float:
        """The smoothstep from 0 at ``t = 0`` to 1 at ``shift_blend``."""
        s = min(max(t / self.shift_blend, 0.0), 1.0) if self.shift_blend > 0 else 1.0
        return 3 * s * s - 2 * s * s * s

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        t = float(obs[OBS_INDEX["time"]]) * self.t_max
        if t > 0:
            self.estimator.update(obs, self._command_v)
        x_hat = self.estimator.state  # [p_r, v_r, p_o, v_o]
        rp = self.replan
        if rp is None:
            if t < self.plan.phase_end_times[0]:  # the standing object, until the planned strike
                self._dx = float(x_hat[6]) - self.x_object
            if obs[OBS_INDEX["contact_palm_object"]] > 0.5:
                self.replan = rp = StrikeReplan(contact_t=t, made_t=t + self.hold)
        if self._pending is not None and t >= rp.adopt_t - 1e-9:  # at the earliest the step after it is made
            self.t, self.pose, self.lead, self.t_landing = self._pending
            self._pending, rp.adopted = None, True
        elif rp is not None and rp.status == "pending" and t >= rp.made_t - 1e-9:
            self._make(t, x_hat)
        s = self._blend(t)
        shift = np.array([s * self._dx, 0.0, 0.0]) + (1.0 - s) * self._offset
        a = self._command(t, self.reference_at(t + self.dt) + shift, self.estimator.reference)
        self._command_v = self.velocity  # what the servos integrate, for the estimator's next prediction
        return a

    def _make(self, t: float, x_hat: np.ndarray) -> None:
        """Re-plan at ``t`` from ``t_s = t + L`` (a fixed latency ``L``; the measured one: ``t_s = t``): the
        palm's planned state there and the object's estimate carried ballistically over ``L``."""
        i, rp = self.replanner.i, self.replan
        lag = 0.0 if self.latency is None else math.ceil(self.latency / self.dt - 1e-9) * self.dt
        t_s = t + lag
        x0 = state_at(t_s, self._ts, self._X)  # the palm's planned state; the object's estimate, plan's frame
        x0[3:6], x0[NQ + 3:] = x_hat[6:9] + lag * x_hat[9:12], x_hat[9:12]
        x0[Z_O] -= 0.5 * GRAVITY * lag * lag
        x0[NQ + Z_O] -= GRAVITY * lag
        x0[X_O] -= self._dx
        rp.made_t, rp.x0 = t, x0
        left = self._t_touch - t_s
        if left <= self.replanner.problem.phases[1].t_min + 1e-3:
            rp.status = f"not made: {left:.4f} s of flight left"
            return
        tk = np.linspace(t_s, self._t_touch, self.replanner.tail.phases[0].n_knots + 1)
        n, T_f = len(self.plan.us[i]), float(self.plan.durations[i])
        tu = float(np.sum(self.plan.durations[:i])) + np.arange(n) * T_f / n  # the flight's control intervals
        U_f = np.asarray(self.plan.us[i])
        guess = ([state_at(tk, self._ts, self._X), *self.plan.xs[i + 1:]],
                 [state_at(tk[:-1], tu, U_f), *self.plan.us[i + 1:]],
                 [left, *map(float, self.plan.durations[i + 1:])])
        t0 = time.perf_counter()
        r, xs, us, T = self.replanner.solve(x0, guess)
        rp.solve_time_s, rp.iterations, rp.status = time.perf_counter() - t0, r.iterations, r.status
        rp.start_relaxation = start_relaxation(r.us, self.replanner.nu)
        rp.adopt_t = t_s if self.latency is not None else t + math.ceil(rp.solve_time_s / self.dt) * self.dt
        rp.late = self.latency is not None and rp.solve_time_s > self.latency
        if not r.success:
            return
        # the plan's phases before the flight, the flight flown until t_s (the plan's), then the re-plan
        t_hold = float(np.sum(self.plan.durations[:i]))
        head_T = [float(d) for d in self.plan.durations[:i]]
        xs_h, us_h, names = list(self.plan.xs[:i]), list(self.plan.us[:i]), list(self.plan.ocp.phases[:i])
        if t_s > t_hold + 1e-9:
            n = max(1, round((t_s - t_hold) / self.dt))
            flown = np.linspace(t_hold, t_s, n + 1)
            xs_h.append(state_at(flown, self._ts, self._X))
            us_h.append(state_at(flown[:-1], tu, U_f))
            head_T.append(t_s - t_hold)
            names.append(self.plan.ocp.phases[i])
        else:  # an early strike: the hold is cut short
            head_T[-1] -= t_hold - t_s
            if head_T[-1] <= 0:
                rp.status = f"not adopted: the re-plan starts {-head_T[-1]:.4f} s before the plan's hold"
                return
        composite = SimpleNamespace(status=PlanStatus.CONVERGED, xs=[*xs_h, *xs], us=[*us_h, *us],
                                    durations=[*head_T, *T],
                                    ocp=SimpleNamespace(phases=[*names, *self.plan.ocp.phases[i:]]))
        f = len(xs_h)  # the re-planned flight's index in the composite
        cum = np.cumsum(composite.durations)
        composite.phase_end_times = [float(cum[1]), float(cum[2]), float(cum[f]), float(cum[-1])]
        tail = PlanReplay(self.env, composite)
        self._pending = (tail.t, tail.pose, tail.lead, tail.t_landing)
