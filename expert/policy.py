"""The planner as a policy: a Table I plan tracked in the MuJoCo env through its velocity interface.

:class:`ExpertPolicy` plans the task once (the hybrid model's multi-phase OCP, Eq. 9; grasp-exp, whose OCP
is infeasible, with the planner's object friction raised, :data:`PLAN_FRICTION`). The plan sets
the approach (its palm x on its own clock, shifted to where the object actually stands, the palm's
actual start pose blended in) and the impact velocity; the rest is a feedback law on the observed
object, because the model's rolling phase (struck point pinned to the palm's top edge, Eq. 5) is not
what MuJoCo does (the palm's front face strikes the object's bottom; the object flies or slides).

* approach — the plan's x(t) on a clock running at ``approach_speed`` (1: the plan's; < 1 strikes later
  and slower, plan time = ``approach_speed`` · t), but *flat and skimming* (z = ``skim_height``, γ_r = 0):
  the plan's tilt at impact gives a weak strike after which the object falls back (docs/environments.md);
  late strike: keep the planned impact velocity until contact (with ``average_object_x`` the shift follows
  the mean of the object's observed x until the strike, not the first observation's); the palm's observed
  start height and tilt are blended out over ``start_blend`` s (levelling a start tilt of 0.05 rad within
  one control step drives the rear, 20 cm behind the hinge, into the table);
* strike hold (the first ``strike_hold`` s of contact, 0 = off) — the palm keeps its tilt and the planned
  impact velocity instead of starting the rolling law while the strike contact is still on;
* roll (from the first contact) — palm spin ω_r = ω_o + c(φ), the observed object spin plus a
  closing speed of the relative angle φ = γ_o − γ_r: c = √(2 a (φ − φ₀)) below a knee (constant
  relative deceleration a = ``closing_decel``, so |φ̇| ≈ 1.4 rad/s where the env measures the landing
  spin, φ = 0.05), linear with gain ``closing_gain`` above it, capped; ω_r ≤ ``max_upward_spin``,
  γ_r ≤ min(``max_tilt``, predicted γ_o), and a braking curve ω_r ≥ −√(2 ``braking_decel`` (γ_r − γ_f))
  so the palm can always stop at the final attitude with its rear off the table. The palm's x velocity
  relaxes (time constant ``strike_time_constant``) from the impact velocity to the object's, minus a
  slide speed ``slide_gain`` · (``slide_target`` − centroid's palm-frame x) that brings the object
  onto the palm; x is corrected by th·Δsin γ_r so the top leading edge does not push the object while tilting;
  z keeps the rear and the leading edge off the table (``roll_height``); while the object is off the
  table the palm target also moves along the palm normal so that the gap to the object's lowest
  corner (predicted one step ahead, ballistically) shrinks at ``gap_gain`` · gap (≤ ``gap_speed``):
  a flying object is met instead of dropping onto the palm (and the env's angle-only landing is not
  taken while the object floats centimetres above the palm); with ``gap_on_table`` also while the object
  still stands on the table (grasp-low: the finger, which closes at the law's landing switch, otherwise
  slaps an object standing up to 6 mm off the palm face onto it at 3–7 rad/s);
* catch/grasp (|φ| < ``landing_tol``) — a quintic from the observed landing state (γ_L = palm angle,
  ω_L = object spin, which the two share after a matched landing) to Table I's final attitude at rest
  over T = 2 (γ_f − γ_L)/ω_L (the constant-deceleration time, for which the quintic is monotone: no
  overshoot of the rear into the table) clipped to ``final_duration``; the palm's x velocity is brought
  to rest over the same T. Strategy II closes the finger at landing. With ``corotate`` the quintic waits
  for the object's first touch: until then the palm turns with the object (ω_r = its observed spin,
  predicted half a step ahead), because in MuJoCo the switch comes 80–100 ms before the object is on the
  palm (it leans on its table corner ≈ 15 mm above the palm face), and a quintic started there slaps it
  down at 2–4 rad/s (2026-12-14: CatchLow ``default`` 51 → 76/100 with the other gains unchanged).

Each control step the servo reference is moved exactly onto the target pose (``v = (p* − ref)/Δt``,
clamped to the actuators' ctrlrange and the expert's spin limit ``MAX_SPIN``). ``ref`` is dead-reckoned: the
integral of our own clamped commands plus the running mean of its offset from the observed ``pose +
servo error`` (with 0.5 mm of observation noise, using the observation directly jitters a 1 mm skim
into the table). ``feedback=False`` gives the open-loop baseline: the plan replayed on its own clock
from t = 0 (through the same dead-reckoned reference).

Gains: :data:`DEFAULT_GAINS`, hand-tuned on the nominal episodes, with per-task overrides
:data:`TUNED_GAINS` found by random search on tuning seeds (``benchmarks/tune_expert.py``).

Measured (``benchmarks/expert_success.py``, README, 2026-12-14): every nominal episode with a plan succeeds
(deterministic scenes); under ``randomization="default"`` CatchLow 86 %, CatchHigh 83 %, CatchExp 87 %,
GraspLow 93 %, GraspHigh 41 %, GraspExp 94 % of seeds 0–99 (GraspLow and GraspExp with ``gap_on_table``,
CatchHigh and CatchExp with ``average_object_x``).
All but CatchLow strike at ``approach_speed`` < 1 (at the plan's speed MuJoCo's strike spins the high tasks'
object at ≈ 16 rad/s and every landing is hard).

``replan=True`` (off by default; README) re-plans the approach in a receding horizon (:mod:`expert.replan`):
every ``replan_period`` s a warm FT-CDDP re-solve of the task's OCP, from the observed palm x and x velocity
carried ``replan_latency`` s ahead along the current plan (the palm's z and tilt, which the flat strike does
not follow, and the standing object stay the plan's), runs in a worker process and is adopted that many
control steps later; the approach and the impact velocity then come from the newest plan. The contact
phases are feedback laws whatever the plan says, so re-planning stops at first contact.

``ddp_gains=True`` (off by default; README) adds the FT-CDDP solution's feedback ``δu = K δx`` (Eq. 16) on the
palm's x in the approach, injected through the x servo as a reference offset ``δf_x / k_p``
(:mod:`expert.tracking`): the servo's own stiffness (k_p = 2·10⁴ N/m) is 4–600× the gains' (34–5 200 N/m on
catch-low), so the tracker already follows the plan's x to the servo's lag (0.4 mm median).

``mpc=True`` (off by default, not adopted: 33/100 vs 31/100 on CatchLow ``default``, README) replaces the
rolling law's command, while |φ| < ``mpc_phi_max``, by the best of a few candidates scored by MuJoCo
rollouts (predictive sampling, :mod:`expert.mpc`): the law run in closed loop on the predicted state with
its spin offset by ``mpc_candidates``, scored by the predicted landing spin over ``mpc_horizon``.

``estimate_state=True`` (a gain: per task in :data:`TUNED_GAINS` or a keyword) runs the law on the state
estimate of :class:`expert.estimation.StateEstimator` instead of the raw observation: every pose and velocity
entry of palm, object and object-in-palm is the filter's (the palm from the servo model, the standing object
static, so it is located by its estimate as with ``average_object_x``, the struck object constant-velocity),
and the servo reference is the filter's. Measured: ``docs/notes/2026-12-22-state-estimation.md``.

Everything is computed from the observation (so SB3's ``predict(obs)`` works) except what
:data:`PRIVILEGED_INFO` names: read from ``info`` at :meth:`ExpertPolicy.reset` only, when given (the env
documents these keys there). Without them (``info`` empty, as through :class:`expert.sb3.SB3Policy`,
whose ``predict`` has no ``info``) the expert uses the task's nominal object.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from dyngrasp_env.envs.base import OBS_INDEX, OBS_SLICE, DynGraspEnv
from dyngrasp_env.tasks import ObjectSpec, TaskSpec, get_task
from dyngrasp_env.vocabulary import GRAVITY, Phase, PlanStatus, wrap_angle
from expert.estimation import StateEstimator
from expert.model.constraints import PALM_REAR_CLEARANCE
from expert.model.dynamics import G_O, G_R, NQ, NX, PALM, X_O, X_R
from expert.mpc import RollingMPC
from expert.plan import plan
from expert.replan import RecedingHorizon, Replan, warm_start_for
from expert.tracking import FX, ApproachGains

_PLAN_CACHE: dict[tuple, Any] = {}

PRIVILEGED_INFO = ("object_length", "object_thickness", "object_mass", "object_friction")
"""The ``info`` keys :meth:`ExpertPolicy.reset` reads, the episode's true object (privileged: not in the
observation): ``object_length`` and ``object_thickness`` always (the contact laws' geometry); with
``mpc=True`` also ``object_mass`` and ``object_friction`` (the predictive model's object); with
``episode_plan=True`` all four (the object the episode's plan is made for). ``act`` reads no ``info``."""

MAX_SPIN = {"catch": 12.0, "grasp": 20.0}
"""The expert's palm spin limit (rad/s) per strategy. Measured on the nominal episodes: with 12 the
catch law lands CatchLow/CatchExp softly and GraspLow hard; with 20 (the env's limit) the reverse.
A tuning point of a sensitive law, not a principle (see README)."""

PLAN_FRICTION: dict[str, float] = {"grasp-exp": 0.7}
"""The friction coefficient the *planner* assumes for the object, per task whose own OCP is infeasible
(``plan_friction`` of :class:`ExpertPolicy`). grasp-exp: the model's plastic impulse at the palm's edge
needs μ ≥ 0.634 to stick (:func:`expert.plan.required_sticking_friction`) and the shaker has 0.45, so the
task's OCP has no solution; at μ 0.7 IPOPT converges (0.65 does not: dynamics violated by 0.09) and the
plan serves as the approach and impact velocity of a surrogate task. Whether the impact sticks is MuJoCo's
to decide (its soft contact at μ 0.45 rolls the shaker onto the palm, measured); the contact phases are
feedback laws on the observation."""

DEFAULT_GAINS: dict[str, Any] = {
    "landing_tol": 0.06, "closing_decel": 20.0, "closing_offset": 0.02, "closing_knee": 0.2,
    "closing_gain": 30.0, "max_closing_spin": 20.0, "max_upward_spin": 15.0, "max_tilt": 1.0,
    "skim_height": 0.001, "roll_height": 0.003, "slide_gain": 3.0, "slide_target": 0.1,
    "max_slide_speed": 0.4, "strike_time_constant": 0.015, "braking_decel": 400.0,
    "final_duration": (0.03, 0.25), "gap_gain": 10.0, "gap_speed": 0.5, "start_blend": 0.05,
    "strike_hold": 0.0, "approach_speed": 1.0, "corotate": False, "corotate_x_tau": 0.095,
    "gap_on_table": False, "average_object_x": False, "estimate_state": False,
    # predictive sampling in the rolling phase (``mpc=True``, :mod:`expert.mpc`)
    "mpc_horizon": 0.06, "mpc_phi_max": 0.6, "mpc_no_landing_cost": 2.5, "mpc_margin": 0.5,
    # (δω rad/s, α rad/s², δn m/s) per candidate; spin offsets only: the measured best set (README)
    "mpc_candidates": ((-3.0, 0.0, 0.0), (-1.5, 0.0, 0.0), (1.5, 0.0, 0.0), (3.0, 0.0, 0.0)),
}
"""The feedback law's gains (module doc); hand-tuned on the nominal episodes."""

TUNED_GAINS: dict[str, dict[str, Any]] = {
    # Co-rotation in the final phase, then benchmarks/tune_expert.py --env dyngrasp/CatchLow-v0 --episodes 100
    # --random 1 --local 250 --search-seed 8 --set strike_hold=0.01 --set corotate=1 --start <the previous
    # catch-low gains> (README, 2026-12-14, ninth session): 91/100 on seeds 1000..1099; held out `default`
    # 0..99 86/100, 100..299 182/200, `hard` 100..299 108/200, against 76/100 and 160/200 for the previous
    # gains with co-rotation, 51/100 and 97/200 without it (env's fell_off_palm fix included). A second round
    # (--search-seed 9, also corotate_x_tau and approach_speed) found nothing better. Full precision.
    # The previous gains: a 40-episode search (31/100 held out) plus the one-step strike hold (44/100).
    "catch-low": {
        "closing_decel": 41.61206492669896, "closing_offset": 0.03779644890567811,
        "closing_knee": 0.12291003715488567, "closing_gain": 27.68352768973687,
        "max_upward_spin": 21.74732836782803, "max_tilt": 0.9975016301052048,
        "slide_gain": 0.6961939942877926, "slide_target": 0.045535345568663205,
        "strike_time_constant": 0.03807793851704928, "gap_gain": 20.504612547580223,
        "gap_speed": 0.06670187923465637, "landing_tol": 0.05624442048326465, "max_spin": 10.644334013731187,
        "braking_decel": 102.05228143677547,
        # one control step flat at the impact velocity after first contact (README, 2026-12-13)
        "strike_hold": 0.01,
        "corotate": True,
    },
    # benchmarks/tune_expert.py --env dyngrasp/CatchHigh-v0 --episodes 100 --random 1 --local 300
    # --search-seed 8 --space approach_speed=0.3:1.0 --set strike_hold=0.01 --start <the first catch-high
    # gains> (README, 2026-12-14): 58/100 on seeds 1000..1099; held out `default` 0..99 65/100, 100..299
    # 120/200, `hard` 22/100, against 37, 97 and 20 for the first gains (0 for DEFAULT_GAINS). Those came
    # from a 40-episode search (--random 100 --local 400 --search-seed 6 --start <catch-low's gains,
    # approach_speed 0.5>). The approach replayed at 0.48 of the plan's speed: MuJoCo's strike at the
    # planned speed spins the object at 16 rad/s. The strike hold was chosen on seeds 100..299 (97 against
    # 80/200 with the first gains; seeds 0..99 37 either way). Full precision.
    # Fourteenth session (README): with the standing object located by its mean observation
    # (average_object_x), benchmarks/tune_expert.py --env dyngrasp/CatchHigh-v0 --episodes 100 --random 1
    # --local 250 --search-seed 10 --set strike_hold=0.01 --space approach_speed=0.3:1.0 --start <the previous
    # catch-high gains>: 78/100 on seeds 1000..1099; held out `default` 0..99 83/100, 100..299 164/200, `hard`
    # 35/100, against 78, 147/200 and 36 for the previous gains (which scored 67 on the tuning seeds with the
    # mean, 77 / 141/200 held out). A second round (--search-seed 11) found nothing better. Full precision.
    "catch-high": {
        "closing_decel": 15.850444242025361, "closing_offset": 0.012150061100983359,
        "closing_knee": 0.15114487426104514, "closing_gain": 41.297024173339146,
        "max_upward_spin": 24.52897552881783, "max_tilt": 6.804702743677529,
        "slide_gain": 11.226507666163544, "slide_target": 0.025537402468822096,
        "strike_time_constant": 0.1195306805379896, "gap_gain": 9.361268876324806,
        "gap_speed": 0.042587771794951906, "landing_tol": 0.05321795933816518, "max_spin": 6.528240026895218,
        "braking_decel": 558.7201800143324, "approach_speed": 0.48082259608635297,
        "strike_hold": 0.01, "average_object_x": True,
    },
    # benchmarks/tune_expert.py --env dyngrasp/CatchExp-v0 --episodes 100 --random 1 --local 250 --search-seed
    # 8 --set corotate=0 --space approach_speed=0.6:1.25 --start <the previous catch-exp gains> (README,
    # 2026-12-14, ninth session, after the env's fell_off_palm fix): 78/100 on seeds 1000..1099; held out
    # `default` 0..99 73/100 against 27 for the previous gains (22 before the fix). The same search with
    # co-rotation: 79 there, 71 held out (a tie on the tuning seeds: the simpler law is shipped); second
    # rounds (--search-seed 9) found nothing better. The approach at 0.75 of the plan's speed. Full precision.
    # The previous gains came from --random 400 --local 300 --search-seed 2 on 40 episodes.
    "catch-exp": {
        "closing_decel": 49.928463677221494, "closing_offset": 0.048289712315176224,
        "closing_knee": 0.03313561826818318, "closing_gain": 60.1225710979389,
        "max_upward_spin": 17.97995889342523, "max_tilt": 0.782535536153326, "slide_gain": 0.6220558204068086,
        "slide_target": 0.24115457636450438, "strike_time_constant": 0.015440842236383076,
        "gap_gain": 13.697252240967163, "gap_speed": 0.3255059905053697, "landing_tol": 0.031690521305849303,
        "max_spin": 15.796607439555414, "braking_decel": 140.29004896736805,
        "approach_speed": 0.7528072985061622,
        # the standing object located by the mean of its observations before the strike (README, fourteenth
        # session): `default` 0..99 87/100, 100..299 169/200, tuning seeds 1000..1099 89/100, `hard` 0..99
        # 33/100, against 73, 158/200, 78 and 26 with the first observation (a re-tune from here,
        # --search-seed 10 --local 250, found nothing better)
        "average_object_x": True,
    },
    # gap_on_table (the rolling law's gap closing also while the object stands on the table: the finger,
    # closing at the landing switch, slapped an object standing up to 6 mm off the palm onto it), then
    # benchmarks/tune_expert.py --env dyngrasp/GraspLow-v0 --episodes 100 --random 1 --local 150 --search-seed
    # 11 --space approach_speed=0.15:1.25 --space max_tilt=0.8:3.2 --set gap_on_table=1 --start <the previous
    # grasp-low gains> (README, 2026-12-14, twelfth session): 98/100 on seeds 1000..1099 (--search-seed 10:
    # 93); held out `default` 0..99 93/100, 100..299 188/200, `hard` 0..99 68/100, against 57, 141/200 and 54
    # for the previous gains (76/100 with gap_on_table alone). The approach at 0.51 of the plan's speed, the
    # palm's spin limited to 2.4 rad/s. Full precision. The previous gains came from two rounds of the same
    # search without gap_on_table (72/100 there), which started from a 40-episode search's.
    "grasp-low": {
        "closing_decel": 24.33758071049422, "closing_offset": 0.00891288731625538,
        "closing_knee": 0.09430774253796104, "closing_gain": 23.65293519511928,
        "max_upward_spin": 15.356110765873805, "max_tilt": 1.688555916660245,
        "slide_gain": 1.896340684419287, "slide_target": 0.05070981487137153,
        "strike_time_constant": 0.06877685497480715, "gap_gain": 66.73055030322197,
        "gap_speed": 0.054391551739898444, "landing_tol": 0.023054850346514204,
        "max_spin": 2.4255480417259148, "braking_decel": 185.29290913818772,
        "approach_speed": 0.509291904208896, "gap_on_table": True,
        # the law on the state estimate (expert.estimation; notes 2026-12-22-state-estimation): held out
        # (seeds 2000..2199, never used for a choice) `default` 200/200 against 189/200 on the raw
        # observation, `hard` 178/200 against 133/200; no gain changed
        "estimate_state": True,
    },
    # benchmarks/tune_expert.py --env dyngrasp/GraspHigh-v0 --episodes 100 --random 1 --local 250
    # --search-seed 9 --space approach_speed=0.15:1.25 --space max_tilt=0.8:3.0 --start <the previous
    # grasp-high gains> (README, 2026-12-14, ninth session, after the env's fell_off_palm fix): 34/100 on
    # seeds 1000..1099 (the previous gains 31); held out `default` 0..99 41/100, 100..299 80/200, `hard` 0..99
    # 19/100, against 31, 52/200 and 18 for the previous gains (approach_speed 0.24, from --search-seed 8 on
    # 100 episodes, which came from a 40-episode search). The approach at 0.28 of the plan's speed. No strike
    # hold. Full precision.
    "grasp-high": {
        "closing_decel": 2.215648311298903, "closing_offset": 0.0007228681365267311,
        "closing_knee": 0.20431282166921363, "closing_gain": 36.22488808117667,
        "max_upward_spin": 11.473188421673006, "max_tilt": 1.6238964798536586,
        "slide_gain": 2.501831336130472, "slide_target": 0.09987184459590044,
        "strike_time_constant": 0.034680482503606426, "gap_gain": 13.822111903005306,
        "gap_speed": 0.19248552182085235, "landing_tol": 0.07476706361651955, "max_spin": 35.06437950338531,
        "braking_decel": 1011.8381219457787, "approach_speed": 0.2832734421814678,
        # the law on the state estimate (expert.estimation; notes 2026-12-22-state-estimation): held out
        # (seeds 2000..2199, never used for a choice) `hard` 64/200 against 36/200 on the raw observation,
        # `default` 73/200 against 64/200 (within noise); no gain changed
        "estimate_state": True,
    },
    # The planner's friction PLAN_FRICTION["grasp-exp"] (0.7; the task's own OCP is infeasible) and
    # gap_on_table, then benchmarks/tune_expert.py --env dyngrasp/GraspExp-v0 --episodes 100 --random 1
    # --local 150 --search-seed 11 --space approach_speed=0.15:1.25 --space max_tilt=0.8:3.2
    # --set gap_on_table=1 --start <the previous grasp-exp gains> (README, 2026-12-14, twelfth session):
    # 98/100 on seeds 1000..1099 (the previous gains 80, 74 with gap_on_table); held out `default` 0..99
    # 94/100, 100..299 192/200, `hard` 0..99 80/100, against 84, 159/200 and 70 for the previous gains. The
    # approach at 0.35 of the plan's speed. Full precision. The previous gains came from the same search
    # without gap_on_table, started at the grasp-low gains of the ninth session.
    "grasp-exp": {
        "closing_decel": 18.31966844524801, "closing_offset": 0.017702735232419657,
        "closing_knee": 0.07561842437377879, "closing_gain": 15.736543380594917,
        "max_upward_spin": 4.310005732717568, "max_tilt": 2.7044638600078628,
        "slide_gain": 1.5201758878727074, "slide_target": 0.12460766926787657,
        "strike_time_constant": 0.056886163477589166, "gap_gain": 33.37305952706888,
        "gap_speed": 0.1645589790533945, "landing_tol": 0.04249246367784535,
        "max_spin": 4.756215704926909, "braking_decel": 295.6617725981914,
        "approach_speed": 0.34788990688720123, "gap_on_table": True,
        # the law on the state estimate (expert.estimation; notes 2026-12-22-state-estimation): held out
        # (seeds 2000..2199, never used for a choice) `hard` 190/200 against 166/200 on the raw observation,
        # `default` 193/200 against 190/200 (within noise); no gain changed
        "estimate_state": True,
    },
}
"""Per-task overrides of :data:`DEFAULT_GAINS` found by ``benchmarks/tune_expert.py`` (full precision: the
nominal episodes are sensitive to rounding); keyword arguments of :class:`ExpertPolicy` override both. The
figures in the comments are those of the search that found each entry; README has the current ones (the
env's fell_off_palm fix of 2026-12-14 moved CatchHigh's, whose gains it did not change, from 65 to 78 %)."""


PLAN_PHASES = (Phase.APPROACH, Phase.ROLL, Phase.HOLD)
"""The pinned model's plan phases in order (its collide takes no time: the impact map, Eq. 4)."""


@dataclass(frozen=True)
class PalmPlan:
    """The parts of a plan a tracker needs, on one time axis (s)."""

    t: np.ndarray  # (K,) knot times
    pose: np.ndarray  # (K, 3) palm x, z, γ_r
    object_angle: np.ndarray  # (K,) γ_o
    phase: np.ndarray  # (K,) each knot's Phase: APPROACH, ROLL, HOLD (boundaries duplicated)
    phase_end: tuple[float, float, float]
    object_x0: float
    palm_start: np.ndarray
    roll_phi: np.ndarray  # rolling phase: relative angle φ = γ_o − γ_r, increasing order
    roll_phidot: np.ndarray  # φ̇ = ω_o − ω_r at those φ
    final_angle: np.ndarray  # final phase: γ_r (= γ_o), in the order of the plan
    final_spin: np.ndarray  # ω_r there

    @classmethod
    def from_result(cls, res) -> PalmPlan:
        ts, poses, angles, phases = [], [], [], []
        t0 = 0.0
        for i, (X, T) in enumerate(zip(res.xs, res.durations, strict=True)):
            n = len(X) - 1
            ts.append(t0 + np.linspace(0.0, T, n + 1))
            poses.append(np.asarray(X)[:, PALM])
            angles.append(np.asarray(X)[:, G_O])
            phases.append(np.full(n + 1, PLAN_PHASES[i]))
            t0 += T
        ends = np.cumsum(res.durations)
        R, F = np.asarray(res.xs[1]), np.asarray(res.xs[2])
        phi, phidot = R[:, G_O] - R[:, G_R], R[:, NQ + G_O] - R[:, NQ + G_R]
        order = np.argsort(phi)
        return cls(np.concatenate(ts), np.vstack(poses), np.concatenate(angles), np.concatenate(phases),
                   (float(ends[0]), float(ends[1]), float(ends[2])), float(res.xs[0][0][X_O]),
                   np.asarray(res.xs[0][0][PALM], float), phi[order], phidot[order], F[:, G_R],
                   F[:, NQ + G_R])

    def pose_at(self, t: float, phase: Phase | None = None) -> np.ndarray:
        """Palm pose at plan time ``t`` (linear between knots), optionally within one phase."""
        if phase is None:
            tt, pp = self.t, self.pose
        else:
            m = self.phase == phase
            tt, pp = self.t[m], self.pose[m]
        return np.array([np.interp(t, tt, pp[:, j]) for j in range(3)])

    def roll_pose_at_angle(self, gamma_o: float) -> np.ndarray:
        """Palm pose the rolling phase plans for object angle ``gamma_o`` (γ_o decreases while rolling)."""
        m = self.phase == Phase.ROLL
        g, pp = self.object_angle[m][::-1], self.pose[m][::-1]
        return np.array([np.interp(gamma_o, g, pp[:, j]) for j in range(3)])

    @property
    def landing_angle(self) -> float:
        return float(self.object_angle[self.phase == Phase.ROLL][-1])


def plan_for(task: str, object_name: str | None, solver: str, friction: float | None = None) -> Any:
    """Solve (once per process) the task's OCP, with the planner's object ``friction`` when given
    (:data:`PLAN_FRICTION`); raises if the plan is not converged."""
    key = (task, object_name, solver)
    if friction is not None:
        spec = get_task(task)
        obj = dataclasses.replace(spec.objects[object_name or spec.default_object], friction=friction)
        res = plan_for_object(spec, obj, solver)  # cached there
    elif key in _PLAN_CACHE:
        res = _PLAN_CACHE[key]
    else:
        res = plan(task, solver=solver, object_name=object_name)
    if res.status != PlanStatus.CONVERGED:
        raise RuntimeError(
            f"no plan for {task!r} ({solver})"
            + (f" with the planner's friction {friction}" if friction else "") + f": {res.status}"
            + (f"; violated: {res.violated_constraint}" if res.violated_constraint else "")
        )
    if friction is None:
        _PLAN_CACHE[key] = res
    return res


EPISODE_OBJECT = "episode"
"""Name of the per-episode object in the task copy :func:`plan_for_object` plans (``episode_plan``)."""


def object_key(task: TaskSpec, obj: ObjectSpec, solver: str) -> tuple:
    """The cache key of a plan for ``obj`` (to 0.1 g / 0.1 mm / 0.001 friction)."""
    return (task.name, round(obj.mass, 4), round(obj.length, 4), round(obj.thickness, 4),
            round(obj.friction, 3), solver)


def plan_for_object(task: TaskSpec, obj: ObjectSpec, solver: str) -> Any:
    """Solve (once per process and object, to 0.1 g / 0.1 mm / 0.001 friction) the task's OCP with the
    object ``obj`` (an episode's randomised one); returns the result, converged or not."""
    key = object_key(task, obj, solver)
    if key not in _PLAN_CACHE:
        spec = dataclasses.replace(obj, name=EPISODE_OBJECT)
        t = dataclasses.replace(task, objects={**task.objects, EPISODE_OBJECT: spec})
        _PLAN_CACHE[key] = plan(t, solver=solver, object_name=EPISODE_OBJECT)
    return _PLAN_CACHE[key]


@dataclass
class EpisodePlan:
    """One episode's plan for its own object (``episode_plan=True``)."""

    object_x: float  # the object's observed x at reset
    mass: float
    length: float
    thickness: float
    friction: float
    status: str  # the planner's status
    solve_time_s: float  # 0 when the plan came from the cache
    adopted: bool  # False: not converged, the nominal plan is tracked instead


class ExpertPolicy:
    """Plan once (``replan=True``: re-plan the approach every ``replan_period``), track the approach, then
    the contact phases' feedback laws (see module doc).

    Args:
        env: the dyngrasp env (wrapped or not) the policy acts in.
        solver: ``"ipopt"`` or ``"ftcddp"`` for the plan.
        feedback: ``False`` replays the plan on its own clock (the open-loop baseline).
        replan: receding-horizon re-planning of the approach (:mod:`expert.replan`): every
            ``replan_period`` s a warm FT-CDDP re-solve from the observed state (predicted
            ``replan_latency`` s ahead, rounded up to whole control periods; default: the period) runs in a
            worker process and its plan is adopted that many control steps later. Needs ``feedback``.
        object_name: the task's object whose plan to use (default: the env's nominal object).
        max_spin: the expert's palm spin limit (rad/s); default per task/strategy (:data:`MAX_SPIN`).
        mpc: predictive sampling in the rolling phase (:mod:`expert.mpc`; ``mpc_*`` gains); off by default.
        plan_friction: the object friction the planner assumes (default: :data:`PLAN_FRICTION` for the
            task, else the object's own); the env's friction is not changed.
        ddp_gains: add the FT-CDDP solution's feedback ``δu = K δx`` on the palm's x in the approach
            (:mod:`expert.tracking`; an IPOPT plan gets its gains from an FT-CDDP solve started at its
            solution, :func:`expert.replan.warm_start_for`, 11–15 s once per process and plan); off by
            default (within noise on seeds 0–99, worse on held-out CatchExp: README).
        **gains: overrides of the feedback law's gains (:data:`DEFAULT_GAINS` names, e.g.
            ``landing_tol``, |γ_o − γ_r| below which the object counts as landed for the tracker);
            the task's :data:`TUNED_GAINS` apply first. An unknown name raises ``ValueError``.
    """

    name = "expert"

    def __init__(self, env: gym.Env, solver: str = "ipopt", feedback: bool = True, replan: bool = False,
                 object_name: str | None = None, max_spin: float | None = None, mpc: bool = False,
                 replan_period: float = 0.1, replan_latency: float | None = None, episode_plan: bool = False,
                 plan_friction: float | None = None, ddp_gains: bool = False, **gains: Any) -> None:
        u: DynGraspEnv = env.unwrapped  # type: ignore[assignment]
        if replan and not feedback:
            raise ValueError("replan=True needs feedback=True (the open-loop baseline replays one plan)")
        if ddp_gains and not feedback:
            raise ValueError("ddp_gains=True needs feedback=True (the open-loop baseline replays one plan)")
        if replan and episode_plan:
            raise ValueError("replan=True and episode_plan=True: re-planning warm-starts from the nominal "
                             "plan; choose one")
        for name, v in (("replan_period", replan_period), ("replan_latency", replan_latency)):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"ExpertPolicy {name} must be a positive number of seconds, got {v!r}")
        self.env_id = u.task.env_id
        self.dt = u.dt
        self.scale = u.action_scale.copy()
        self.n_act = u.action_space.shape[0]
        self.t_max = u.max_episode_seconds
        self.feedback = feedback
        bad = sorted(set(gains) - set(DEFAULT_GAINS))
        if bad:
            raise ValueError(f"unknown ExpertPolicy gain(s) {bad}; valid: {sorted(DEFAULT_GAINS)}")
        tuned = dict(TUNED_GAINS.get(u.task.name, {}))
        tuned_spin = tuned.pop("max_spin", None)
        resolved = {**DEFAULT_GAINS, **tuned, **gains}
        for name, value in resolved.items():
            setattr(self, name, value)
        self.gains = resolved
        if max_spin is None:
            max_spin = tuned_spin
        self._obj_len = float(u.nominal_params.object.length)
        self._obj_th = float(u.nominal_params.object.thickness)
        self.strategy = u.task.strategy
        if self.corotate and self.strategy != "catch":
            raise ValueError(f"corotate={self.corotate!r} is for the catch strategy (the palm turns down "
                             f"with the object to a flat final attitude); {self.env_id} is a {self.strategy} "
                             "task")
        self.target_attitude = u.target_attitude
        obj = object_name
        if obj is None and u.task.default_object in u.task.objects:
            obj = next((k for k, v in u.task.objects.items() if v.mass == u.nominal_params.object.mass
                        and v.friction == u.nominal_params.object.friction), None)
        if plan_friction is None:
            plan_friction = PLAN_FRICTION.get(u.task.name)
        if plan_friction is not None and not (math.isfinite(plan_friction) and plan_friction > 0):
            raise ValueError(f"ExpertPolicy plan_friction must be a positive number, got {plan_friction!r}")
        self.plan_friction = None if plan_friction is None else float(plan_friction)
        if replan and self.plan_friction is not None:
            raise ValueError(f"replan=True re-solves {u.task.name}'s own OCP, which plan_friction="
                             f"{self.plan_friction} replaces; choose one")
        t0 = time.perf_counter()
        self.result = plan_for(u.task.name, obj, solver, friction=self.plan_friction)
        self.plan_time_s = time.perf_counter() - t0
        self.plan = self._base_plan = PalmPlan.from_result(self.result)
        self._base_result = self.result
        self._plan_key = (u.task.name, obj, solver) + (() if self.plan_friction is None
                                                       else ("plan_friction", self.plan_friction))
        self.ddp_gains = bool(ddp_gains)
        self._servo_kp_x = float(u.nominal_params.servo_kp[0])
        self._gains: ApproachGains | None = None
        if self.ddp_gains:
            self._gains = self._base_gains = self._approach_gains(self.result, self._plan_key)
        self._task, self._solver, self.episode_plan = u.task, solver, bool(episode_plan)
        self._nominal_object = u.nominal_params.object
        self.episode_plans: list[EpisodePlan] = []
        self.replans: list[Replan] = []
        self.last_replan_wait_s = 0.0  # of the last act(): excluded from latencies_s and rollout latency
        self._rh: RecedingHorizon | None = None
        if replan:
            self._rh = RecedingHorizon(self.result, self._plan_key)  # the gains' warm-start cache key too
            self.replan_period = float(replan_period)
            steps = math.ceil((replan_period if replan_latency is None else replan_latency) / self.dt - 1e-9)
            self.replan_latency = max(steps, 1) * self.dt
        # the plan's palm x velocity at impact (< 0), scaled with the approach's clock
        v_impact = float(self.result.xs[0][-1][NQ + X_R])
        self._v_impact = self._base_v_impact = v_impact * float(self.approach_speed)
        body = self.result.ocp.body  # the planner's two-body geometry (same bodies as the env)
        self._c_o = body.object_contact_local
        self._palm_thickness = body.palm.thickness
        self._palm_length = body.palm.length
        self._clearance = body.palm.clearance
        # the velocity references the servos integrate are clamped to the actuators' ctrlrange (the env
        # sets it to its action scale): the dead-reckoned reference clamps too. The expert's own palm
        # spin limit ``max_spin`` (default: MAX_SPIN per strategy, tuned on the nominal episodes) may be
        # lower than the env's.
        m = u.model
        ids = [m.actuator(f"{j}_pos").id for j in ("palm_x", "palm_z", "palm_rot")]
        self._v_lo = np.maximum(m.actuator_ctrlrange[ids, 0], -self.scale)
        self._v_hi = np.minimum(m.actuator_ctrlrange[ids, 1], self.scale)
        self._v_exec = (self._v_lo.copy(), self._v_hi.copy())  # what the env can execute (any policy's)
        self.max_spin = MAX_SPIN[self.strategy] if max_spin is None else float(max_spin)
        self._v_lo[2] = max(self._v_lo[2], -self.max_spin)
        self._v_hi[2] = min(self._v_hi[2], self.max_spin)
        self.latencies_s: list[float] = []
        self._mpc = None
        if mpc:
            self._mpc = RollingMPC(u, self.mpc_candidates, horizon=self.mpc_horizon,
                                   landing_tol=self.landing_tol, no_landing_cost=self.mpc_no_landing_cost,
                                   margin=self.mpc_margin)
        self.mpc_choices: list[int] = []
        self._estimator = StateEstimator.for_env(env) if self.estimate_state else None
        self._reset_state()

    # ------------------------------------------------------------------ episode
    def _reset_state(self) -> None:
        self._mode = 0
        self._t_contact: float | None = None
        self._t_land: float | None = None
        self._corotating = False
        self._corot_w: float | None = None
        self._corot_vx = 0.0
        self._land_offset = np.zeros(3)
        self._dx = 0.0
        self._obj_x_sum, self._obj_x_n, self._obj_x_t = 0.0, 0, -1.0
        self._start_offset = np.zeros(3)
        self._start_pose = np.zeros(3)
        self._last_t = -1.0
        self._ref_dr: np.ndarray | None = None  # dead-reckoned servo reference (what was executed)
        self._last_v: np.ndarray | None = None  # the velocity command of the last act()
        self._exec_v = np.zeros(3)  # the palm velocity the env executes after the last act()
        self._ref_bias = np.zeros(3)  # running mean of (observed reference − dead-reckoned)
        self._ref_n = 0
        if getattr(self, "_gains", None) is not None:
            if getattr(self, "_rh", None) is not None:
                self._gains = self._base_gains
            self._gains.reset()
        if getattr(self, "_rh", None) is not None:  # the episode starts from the first plan again
            self.plan, self._v_impact = self._base_plan, self._base_v_impact
            self._rh_prev, self._rh_tau0 = self._rh.base, 0.0
            self._rh_pending: tuple[Replan, Any] | None = None
            self._next_replan = 0.0

    def _reference(self, obs: np.ndarray) -> np.ndarray:
        """The servo reference: the integral of our own (clamped) velocity commands, its offset from the
        observed ``pose + servo error`` averaged over the episode, so observation noise does not jitter
        the reference (0.5 mm of noise on a 1 mm skim puts the palm on the table)."""
        obs_ref = (np.asarray(obs[OBS_SLICE["palm_pose"]], float)
                   + np.asarray(obs[OBS_SLICE["servo_err"]], float))
        if self._ref_dr is None:
            self._ref_dr = obs_ref.copy()
        self._ref_n += 1
        self._ref_bias += (obs_ref - self._ref_dr - self._ref_bias) / self._ref_n
        return self._ref_dr + self._ref_bias

    def reset(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> None:
        """New episode: shift the plan to the observed object, note the palm's start offset."""
        self._reset_state()
        if self._estimator is not None:
            self._estimator.reset(obs)
            obs = self._estimator.observation(obs)
        if self.episode_plan:
            self._plan_episode(obs, info)
        x_o, t = float(obs[OBS_INDEX["object_x"]]), float(obs[OBS_INDEX["time"]]) * self.t_max
        palm = np.asarray(obs[OBS_SLICE["palm_pose"]], float)
        self._dx = x_o - self.plan.object_x0
        self._obj_x_sum, self._obj_x_n, self._obj_x_t = x_o, 1, t
        self._start_offset = palm - (self.plan.palm_start + [self._dx, 0.0, 0.0])
        self._start_pose = palm.copy()
        self._last_t = t
        if info and "object_length" in info:  # privileged: the episode's true object size (env info)
            self._obj_len, self._obj_th = float(info["object_length"]), float(info["object_thickness"])
            if self._mpc is not None:
                self._mpc.set_object(info.get("object_mass"), info["object_length"],
                                     info["object_thickness"], info.get("object_friction"))
        else:  # no info: the nominal object, not the size the last episode's info gave
            self._obj_len = float(self._nominal_object.length)
            self._obj_th = float(self._nominal_object.thickness)
            if self._mpc is not None:
                self._mpc.set_object()

    def _plan_episode(self, obs: np.ndarray, info: dict[str, Any] | None) -> None:
        """``episode_plan``: plan for the episode's object (its mass, size and friction from ``info``, which
        the env exposes; the nominal object where it does not); a plan that does not converge is recorded
        and the nominal plan tracked."""
        info = info or {}
        o = self._nominal_object
        obj = dataclasses.replace(o, mass=float(info.get("object_mass", o.mass)),
                                  length=float(info.get("object_length", o.length)),
                                  thickness=float(info.get("object_thickness", o.thickness)),
                                  friction=self.plan_friction
                                  or float(info.get("object_friction", o.friction)))
        t0 = time.perf_counter()
        res = self._base_result if obj == o else plan_for_object(self._task, obj, self._solver)
        ok = res.status == PlanStatus.CONVERGED
        self.episode_plans.append(EpisodePlan(float(obs[OBS_INDEX["object_x"]]), obj.mass, obj.length,
                                              obj.thickness, obj.friction, str(res.status),
                                              time.perf_counter() - t0, ok))
        self.result = res if ok else self._base_result
        self.plan = PalmPlan.from_result(self.result)
        self._v_impact = float(self.result.xs[0][-1][NQ + X_R]) * float(self.approach_speed)
        if self.ddp_gains:
            key = ("episode", *object_key(self._task, obj, self._solver))
            self._gains = (self._base_gains if self.result is self._base_result
                           else self._approach_gains(self.result, key))
            self._gains.reset()

    # ------------------------------------------------------------------ control
    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        t_start = time.perf_counter()
        t = float(obs[OBS_INDEX["time"]]) * self.t_max
        if t < self._last_t - 1e-9:  # a new episode we were not told about (SB3 predict)
            self.reset(obs)
        self._last_t = t
        est = self._estimator
        if est is not None:  # the law acts on the estimate; the command is the one the env executed
            est.update(obs, self._exec_v)
            self._reference(obs)  # the dead-reckoned reference stays in step (observe_applied_action)
            obs = est.observation(obs)
            self._ref = est.reference
        else:
            self._ref = self._reference(obs)
        if ((self.average_object_x or est is not None) and self._mode == 0
                and obs[OBS_INDEX["contact_palm_object"]] < 0.5 and abs(obs[OBS_INDEX["object_spin"]]) <= 1.0
                and t > self._obj_x_t + 1e-9):  # a new observation of the standing object
            self._obj_x_t = t
            if est is not None:  # the estimate of the standing object is already the mean
                self._locate_object(float(obs[OBS_INDEX["object_x"]]))
            else:
                self._update_object_x(float(obs[OBS_INDEX["object_x"]]))
        if self._rh is not None:
            # waiting for a re-solve is simulation running faster than real time, not the control step's
            self.last_replan_wait_s = self._replan_step(obs, t)
            t_start += self.last_replan_wait_s
        target = self._target(obs, t)
        v = np.clip((target - self._ref) / self.dt, self._v_lo, self._v_hi)
        if (self._mpc is not None and self._mode == 1
                and abs(float(obs[OBS_INDEX["rel_angle"]])) < self.mpc_phi_max):
            v_mpc, k = self._mpc.plan(obs, self._ref, self._ref + v * self.dt, self._floor,
                                      self._law_spin)
            v = np.clip(v_mpc, self._v_lo, self._v_hi)
            self.mpc_choices.append(k)
        if self._ref_dr is not None:
            self._ref_dr = self._ref_dr + v * self.dt
        self._last_v = v
        a = np.clip(v / self.scale, -1.0, 1.0)
        if self.n_act == 4:
            a = np.append(a, 1.0 if self._mode == 2 else -1.0)
        self.latencies_s.append(time.perf_counter() - t_start)
        self._last_a = a.astype(np.float32)
        # what the env will execute: the float32 action times the scale (the estimator's servo model input)
        self._exec_v = np.clip(self._last_a[:3].astype(float) * self.scale, *self._v_exec)
        return self._last_a.copy()

    def _update_object_x(self, x_obs: float) -> None:
        """``average_object_x``: until the strike the object stands still, so where it stands is the mean
        of every observed centroid x so far, not the first one; the plan's shift ``_dx`` follows the mean
        (the start offset is kept so the palm's start pose does not jump). A 0.5 mm error in the first
        observation alone (``default``'s observation noise) took GraspHigh from 100 to 58/100 (README)."""
        self._obj_x_sum += x_obs
        self._obj_x_n += 1
        self._locate_object(self._obj_x_sum / self._obj_x_n)

    def _locate_object(self, x_o: float) -> None:
        """The standing object is at ``x_o``: shift the plan there, keeping the palm's start pose."""
        dx = x_o - self.plan.object_x0
        self._start_offset[0] -= dx - self._dx
        self._dx = dx

    def observe_applied_action(self, action: np.ndarray) -> None:
        """The action the env executed after the last :meth:`act` (e.g. ours plus a residual, or a DAgger
        learner's): the dead-reckoned servo reference integrates it instead of our own command. The
        env's position servos integrate the commanded velocity (MuJoCo ``intvelocity``), so without this
        any executed difference stays in the reference as a drift that only the episode-long mean of
        the observed offset (weight 1/n) corrects: on GraspLow ``hard`` a constant per-episode offset of
        sd 0.006 action units on the palm in the collide and roll phases drops the expert from 77 to
        4/100, with this call to 66/100 (``benchmarks/expert_noise_sensitivity.py --kind constant
        --observe``)."""
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape[0] != self.n_act or not np.all(np.isfinite(a)):
            raise ValueError(f"applied action {a!r}: expected {self.n_act} finite values")
        if self._ref_dr is None or self._last_v is None:
            raise RuntimeError("observe_applied_action() before act(): there is no command to replace")
        if np.array_equal(a[:3], self._last_a[:3]):  # our own action (bit for bit): nothing to replace
            return
        v = np.clip(a[:3] * self.scale, *self._v_exec)
        self._ref_dr = self._ref_dr + (v - self._last_v) * self.dt
        self._last_v = self._exec_v = v

    # ------------------------------------------------------------------ receding horizon
    def _replan_step(self, obs: np.ndarray, t: float) -> float:
        """Adopt a re-solve whose step has come, launch the next one (:mod:`expert.replan`); returns the
        seconds spent waiting for an unfinished re-solve (simulation only runs faster than real time)."""
        wait = 0.0
        if self._mode != 0:  # re-planning covers the approach; the contact laws take over at first contact
            self._rh_pending = None
            return wait
        if self._rh_pending is not None and t >= self._rh_pending[0].adopt_t - 1e-9:
            rec, fut = self._rh_pending
            self._rh_pending = None
            w0 = time.perf_counter()
            r, rec.solve_time_s, err = fut.result()
            wait = rec.wait_s = time.perf_counter() - w0
            if err is not None:  # the solver refused the start (e.g. a rollout that is not finite)
                rec.status, rec.message = "error", err
            else:
                rec.status, rec.cost, rec.message = r.status.value, float(r.cost), r.message
            if r is not None and r.converged:
                self._adopt(r, rec.tau0)
                rec.adopted = True
        if self._rh_pending is None and t >= self._next_replan - 1e-9:
            self._next_replan += self.replan_period
            self._launch_replan(obs, t)
        return wait

    def _plan_state(self, tau: float) -> np.ndarray:
        """The current plan's approach state (Eq. 9's x, 12 entries) at plan time ``tau``."""
        X = np.asarray(self._rh_prev.xs[0], float)
        tk = self._rh_tau0 + np.linspace(0.0, float(self._rh_prev.durations[0]), len(X))
        return np.array([np.interp(tau, tk, X[:, j]) for j in range(X.shape[1])])

    def _launch_replan(self, obs: np.ndarray, t: float) -> None:
        """Re-solve from the observed state carried ``replan_latency`` s ahead along the current plan."""
        s = float(self.approach_speed)
        prev, tau0 = self._rh_prev, self._rh_tau0
        dt0 = self._rh.knot_dt(prev)
        n = round((s * (t + self.replan_latency) - tau0) / dt0)
        if n < 0 or n > prev.us[0].shape[0] - 2:  # under two approach knots left at adoption: keep this plan
            return
        tau_new = tau0 + n * dt0
        # the observed palm in the plan's frame (x relative to the object's shift) and on its clock (÷ s)
        x_obs = np.zeros(NX)
        x_obs[PALM] = obs[OBS_SLICE["palm_pose"]]
        x_obs[NQ:][PALM] = np.asarray(obs[OBS_SLICE["palm_velocity"]], float) / s
        x_obs[X_R] -= self._dx
        x_now, x0 = self._plan_state(s * t), self._plan_state(tau_new)
        # the palm's x from the observation carried along the plan; its z and tilt (and their rates) stay
        # the plan's: the tracker skims flat instead of following them (module doc), and a re-plan from
        # the flat palm would put off the impact each time to tilt first
        xs = [X_R, NQ + X_R]  # the palm's x and its rate
        x0[xs] += x_obs[xs] - x_now[xs]
        # the object stays the plan's: it stands where the plan was shifted to (``_dx``) until struck, and
        # the model's object is the nominal one (a randomised size puts its observed centroid elsewhere)
        rec = Replan(launched_t=t, adopt_t=t + self.replan_latency, tau0=tau_new, x0=x0)
        try:
            fut = self._rh.launch(prev, n, tau_new, x0)
        except ValueError as e:  # no approach duration left within its bounds
            rec.status, rec.message = "not_launched", str(e)
            self.replans.append(rec)
            return
        self.replans.append(rec)
        self._rh_pending = (rec, fut)

    def _adopt(self, r: Any, tau0: float) -> None:
        """Track the re-solve's plan from plan time ``tau0`` on (its impact velocity included)."""
        p = PalmPlan.from_result(r)
        self.plan = dataclasses.replace(p, t=p.t + tau0, phase_end=tuple(e + tau0 for e in p.phase_end))
        self._v_impact = float(r.xs[0][-1][NQ + X_R]) * float(self.approach_speed)
        self._start_offset = np.zeros(3)  # the re-plan starts where the palm is (its x0)
        self._rh_prev, self._rh_tau0 = r, tau0
        if self._gains is not None:  # the re-solve's own gains, from its first knot on
            self._gains = ApproachGains(r, tau0=tau0)

    @property
    def replanning(self) -> bool:
        """Whether this expert re-plans (``replan=True``); :attr:`replans` then lists its re-solves."""
        return self._rh is not None

    def close(self) -> None:
        """Stop the re-planning worker (``replan=True``)."""
        if self._rh is not None:
            self._rh.close()

    def _target(self, obs: np.ndarray, t: float) -> np.ndarray:
        p = self.plan
        shift = np.array([self._dx, 0.0, 0.0])
        t_next = t + self.dt
        if not self.feedback:
            return p.pose_at(t_next) + shift
        touched = obs[OBS_INDEX["contact_palm_object"]] > 0.5 or abs(obs[OBS_INDEX["object_spin"]]) > 1.0
        if self._mode == 0 and touched:
            self._mode, self._t_contact = 1, t
        phi = wrap_angle(float(obs[OBS_INDEX["object_angle"]]) - float(obs[OBS_INDEX["palm_angle"]]))
        if self._mode == 1 and abs(phi) < self.landing_tol:
            self._mode = 2
            # co-rotation: until the object first touches the palm, then the quintic from there
            self._corotating = bool(self.corotate) and obs[OBS_INDEX["contact_palm_object"]] < 0.5
            self._corot_vx = float(obs[OBS_INDEX["palm_vx"]])
            if not self._corotating:
                self._start_final(obs, t)
        elif self._mode == 2 and self._corotating and obs[OBS_INDEX["contact_palm_object"]] > 0.5:
            self._corotating = False
            self._start_final(obs, t)
        if self._mode == 0:
            t_imp = p.phase_end[0]
            tau = self.approach_speed * t_next  # plan time: the approach replayed at approach_speed
            blend = max(0.0, 1.0 - tau / t_imp)
            if tau <= t_imp:
                pose = p.pose_at(tau, phase=Phase.APPROACH)
            else:  # late strike: keep the planned impact velocity until contact
                v_imp = (p.pose_at(t_imp, 0) - p.pose_at(t_imp - self.dt, 0)) / self.dt
                pose = p.pose_at(t_imp, 0) + v_imp * (tau - t_imp)
            pose = pose + shift + blend * self._start_offset
            if self._gains is not None:
                pose[0] += self._ddp_offset(obs, t)
            # strike flat, skimming: a tilted strike is weak in MuJoCo (docs/environments.md)
            pose[1], pose[2] = self.skim_height, 0.0
            if self.start_blend > 0.0:  # from the observed start height and tilt over start_blend s
                b = max(0.0, 1.0 - t_next / self.start_blend)
                pose[1:] += b * (self._start_pose[1:] - pose[1:])
            return pose
        if self._mode == 1:
            return self._roll_target(obs, phi, t_next)
        if self._corotating:
            return self._corotate_target(obs)
        return self._final_target(obs, t_next - self._t_land)

    @staticmethod
    def _approach_gains(result: Any, key: tuple) -> ApproachGains:
        """The approach gains of ``result`` (FT-CDDP's own, or of an FT-CDDP solve from its solution)."""
        return ApproachGains(warm_start_for(result, key))

    def _ddp_offset(self, obs: np.ndarray, t: float) -> float:
        """``ddp_gains``: the servo reference's x offset ``δf_x / k_p`` that adds the FT-CDDP force correction
        for the palm x deviation observed now (:mod:`expert.tracking`; the nominal is the plan shifted to the
        object with the blended start offset; ``k_p`` is the nominal servo's, the episode's is not known)."""
        g, s = self._gains, float(self.approach_speed)
        tau, t_imp = s * t, self.plan.phase_end[0]
        x_nom, v_nom = g.nominal(tau)
        blend = max(0.0, 1.0 - tau / t_imp)
        x_nom += self._start_offset[0] * blend
        if blend > 0.0:
            v_nom -= self._start_offset[0] / t_imp
        x, vx = float(obs[OBS_INDEX["palm_x"]]), float(obs[OBS_INDEX["palm_vx"]])
        du = g.force(x - self._dx - x_nom, vx - s * v_nom, tau, s)
        return float(du[FX]) / self._servo_kp_x

    def _start_final(self, obs: np.ndarray, t: float) -> None:
        """The final phase's quintic starts at ``t`` from the observed landing state."""
        self._t_land = t
        ref = self._ref
        # the object's spin is the landing spin both bodies share (they were matched)
        self._land_state = (float(ref[2]), float(obs[OBS_INDEX["object_spin"]]))
        self._land_palm = (float(ref[0]), float(ref[1]), float(obs[OBS_INDEX["palm_vx"]]))
        g_l, w_l = self._land_state
        g_f = self.target_attitude
        t_lo, t_hi = self.final_duration
        T = 2 * (g_f - g_l) / w_l if w_l * (g_f - g_l) > 0 else t_hi
        self._final_duration = min(max(T, t_lo), t_hi)

    def _corotate_target(self, obs: np.ndarray) -> np.ndarray:
        """Co-rotation (``corotate``): from the landing switch until the object first touches the palm,
        the palm turns with it, ω_r = ω_o + ½ α̂_o Δt (the object's spin predicted to mid-step from its
        observed angular acceleration), within the braking curve and never past the final attitude; its
        x velocity decays with time constant ``corotate_x_tau``. In MuJoCo the switch (|φ| below
        ``landing_tol``) comes 80–100 ms before the object is on the palm (it leans on its table corner
        ≈ 15 mm above the palm face); a quintic started there slaps it down at 2–4 rad/s."""
        ref = self._ref
        w_o = float(obs[OBS_INDEX["object_spin"]])
        w_prev = self._corot_w if self._corot_w is not None else w_o
        self._corot_w = w_o
        w_r = w_o + 0.5 * (w_o - w_prev)
        w_r = max(w_r, -self._braking_spin(ref[2]))
        g = max(ref[2] + w_r * self.dt, self.target_attitude)
        self._corot_vx *= math.exp(-self.dt / self.corotate_x_tau)
        z = float(self._floor(np.asarray(g))[0])
        return np.array([ref[0] + self._corot_vx * self.dt, z, g])

    def _closing_speed(self, phi: float) -> float:
        """Relative spin |φ̇*| the palm closes the gap with: constant relative deceleration
        ``closing_decel`` near landing (so |φ̇| < 2 rad/s where the env measures it, φ = 0.05), steeper
        (``closing_gain``) above the knee, capped."""
        ph = phi - self.closing_offset
        knee = self.closing_knee
        if ph < knee:
            c = math.sqrt(2.0 * self.closing_decel * max(ph, 0.0))
        else:
            c = math.sqrt(2.0 * self.closing_decel * knee) + self.closing_gain * (ph - knee)
        return min(c, self.max_closing_spin)

    def _roll_target(self, obs: np.ndarray, phi: float, t_next: float) -> np.ndarray:
        """Rolling: palm spin = observed object spin + closing speed of the relative angle; palm x
        velocity relaxes from the impact velocity to the object's, minus a slide that brings the object's
        centroid ``slide_target`` onto the palm; the top leading edge is held still while tilting."""
        ref = self._ref
        th = self._palm_thickness
        if t_next - self._t_contact <= self.strike_hold + 1e-9:
            # strike hold: flat, at the impact velocity, through the first control step(s) of the contact
            z = float(self._floor(np.asarray(ref[2]))[0])
            return np.array([ref[0] + self._v_impact * self.dt, z, ref[2]])
        w_o = float(obs[OBS_INDEX["object_spin"]])
        g_o_next = float(obs[OBS_INDEX["object_angle"]]) + w_o * self.dt
        w_r = min(w_o + self._closing_speed(phi), self.max_upward_spin)
        # braking curve: spin down only as fast as the palm can still stop at the final attitude
        w_r = max(w_r, -self._braking_spin(ref[2]))
        g_r = min(ref[2] + w_r * self.dt, self.max_tilt, g_o_next)
        tc = t_next - self._t_contact
        rel_x = float(obs[OBS_INDEX["rel_x"]])
        vx_f = float(obs[OBS_INDEX["object_vx"]]) - min(self.slide_gain * max(self.slide_target - rel_x, 0.0),
                                                        self.max_slide_speed)
        vx = vx_f + (self._v_impact - vx_f) * math.exp(-tc / self.strike_time_constant)
        x_r = ref[0] + vx * self.dt + th * (math.sin(g_r) - math.sin(ref[2]))
        z_floor = max(self.roll_height + th * (1 - math.cos(g_r)),
                      PALM_REAR_CLEARANCE - self._palm_length * math.sin(g_r))
        z_r = z_floor
        off_table = obs[OBS_INDEX["contact_object_table"]] < 0.5
        if self.gap_gain > 0.0 and (self.gap_on_table or off_table):  # close the gap to its lowest corner
            x_r, z_r = self._close_gap(obs, x_r, z_r, g_r, th)
        return np.array([x_r, max(z_r, z_floor), g_r])

    def _law_spin(self, g_o: np.ndarray, w_o: np.ndarray, g_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rolling law's palm spin command (:meth:`_roll_target`, vectorised, for :mod:`expert.mpc`)."""
        phi = wrap_angle(g_o - g_ref)
        ph = phi - self.closing_offset
        knee = self.closing_knee
        c = np.where(ph < knee, np.sqrt(2.0 * self.closing_decel * np.maximum(ph, 0.0)),
                     math.sqrt(2.0 * self.closing_decel * knee) + self.closing_gain * (ph - knee))
        w_r = np.minimum(w_o + np.minimum(c, self.max_closing_spin), self.max_upward_spin)
        w_r = np.maximum(w_r, -self._braking_spin(g_ref))
        g_r = np.minimum(np.minimum(g_ref + w_r * self.dt, self.max_tilt), g_o + w_o * self.dt)
        return (g_r - g_ref) / self.dt, g_r

    def _braking_spin(self, g):
        """The braking curve: the fastest downward palm spin √(2 ``braking_decel`` (γ_r − γ_f)⁺) from which
        the palm can still stop at the final attitude (scalar or array ``g``)."""
        excess = np.maximum(np.asarray(g, float) - self.target_attitude, 0.0)
        return np.sqrt(2.0 * self.braking_decel * excess)

    def _floor(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rolling law's geometry at tilt(s) ``g`` (for :mod:`expert.mpc`): the lowest palm z that
        keeps its rear and leading edge off the table, and the x shift th·sin γ that keeps the top
        leading edge still."""
        th = self._palm_thickness
        z = np.maximum(self.roll_height + th * (1 - np.cos(g)),
                       PALM_REAR_CLEARANCE - self._palm_length * np.sin(g))
        return z, th * np.sin(g)

    def _close_gap(self, obs: np.ndarray, x_r: float, z_r: float, g_r: float,
                   th: float) -> tuple[float, float]:
        """Move the palm target along its normal so that the gap between its top surface and the object's
        lowest corner (predicted one step ahead, ballistic) shrinks at ``gap_gain`` · gap, at most
        ``gap_speed``: a flying object is met rather than left to fall onto the palm."""
        dt = self.dt
        ox, oz, og = (float(v) for v in obs[OBS_SLICE["object_pose"]])
        ovx, ovz, ow = (float(v) for v in obs[OBS_SLICE["object_velocity"]])
        g_o = og + ow * dt
        cx = ox + ovx * dt
        cz = oz + ovz * dt - 0.5 * GRAVITY * dt * dt
        co, so = math.cos(g_o), math.sin(g_o)
        nx, nz = -math.sin(g_r), math.cos(g_r)
        a, b = 0.5 * self._obj_len, 0.5 * self._obj_th
        h = min((cx + sx * a * co - sy * b * so - x_r) * nx + (cz + sx * a * so + sy * b * co - z_r) * nz
                for sx in (-1, 1) for sy in (-1, 1)) - th
        rel_z, rel_angle = float(obs[OBS_INDEX["rel_z"]]), float(obs[OBS_INDEX["rel_angle"]])
        h_now = rel_z - th - b * math.cos(rel_angle) - a * abs(math.sin(rel_angle))
        h_des = max(h_now - min(self.gap_gain * max(h_now, 0.0), self.gap_speed) * dt, 0.0)
        d = h - h_des
        return x_r + nx * d, z_r + nz * d

    def _final_target(self, obs: np.ndarray, tau: float) -> np.ndarray:
        """Catch/grasp: a quintic from the observed landing state (γ_L, ω_L) to Table I's final attitude
        at rest, over T = 2 (γ_f − γ_L) / ω_L (constant-deceleration time) clipped to ``final_duration``;
        the palm's x velocity at landing is brought to rest over the same T."""
        g_l, w_l = self._land_state
        g_f = self.target_attitude
        T = self._final_duration
        s = min(tau / T, 1.0)
        h = 10 * s**3 - 15 * s**4 + 6 * s**5
        hv = s - 6 * s**3 + 8 * s**4 - 3 * s**5
        g = g_l + w_l * T * hv + (g_f - g_l) * h
        g = max(g, g_f) if g_f <= g_l else min(g, g_f)  # never past γ_f (T clipped up overshoots)
        x_l, z_l, v_l = self._land_palm
        x = x_l + v_l * T * hv + 0.5 * v_l * T * h
        th = self._palm_thickness
        z = max(self.roll_height + th * (1 - math.cos(g)),
                PALM_REAR_CLEARANCE - self._palm_length * math.sin(g))
        return np.array([x, z, g])
