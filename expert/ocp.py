"""The multi-phase optimal control problem of Eq. (9) for one column of Table I.

``build_ocp(task)`` returns a :class:`TaskOCP`: three shooting phases (approach, rolling,
catching/grasping) joined by the impact map of Eq. 3–4 (the colliding phase of Table I has zero duration,
``t_f^[2] = t_f^[1]``). Every phase is a set of casadi expressions in ``x`` (12), ``u`` and ``Δt``: the
same expressions feed FT-CDDP (:func:`to_solver_problem`) and the independent IPOPT transcription
(:func:`solve_ipopt`).

Boundary conditions of Table I (resolved by :meth:`TaskSpec.resolved_boundary`):

* **Hard** (terminal equalities), because the hybrid model needs them to be what it is:
  end of approach — the palm's striking edge ``C_r`` touches the object's face at the impact point
  (this is what Table I's ``x_r = −0.1, y_r = 0`` means; the palm *frame* sits 1 cm lower and, when
  tilted, slightly behind) and the palm moves at Table I's impact velocity
  ``[ẋ_r, ẏ_r, γ̇_r] = [−v, 0, 0]``; end of rolling — the
  object's face lands flat on the palm (``γ_o = γ_r``) with no relative spin (``γ̇_o = γ̇_r``), the state
  Case III starts from; end of catching/grasping — palm (and with it the object) at rest.
* **Soft** (terminal cost ``x̃ᵀ Q_f x̃``): the remaining numbers of the table (attitudes, palm velocities).
* **Free**: ``◇``, and the object's post-impact velocity (Table I's ``γ̇_o = −3`` at 0.5 m/s): the impact
  map decides it from the palm's geometry and speed; the plain-edge palm gives ≈ −6.4 rad/s, as the
  MuJoCo scene does (−6.8), so a cost pulling it to −3 could only be met by distorting the impact.

Control bounds are the robot's limits in :data:`ROBOT_LIMITS`.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import yaml

from dyngrasp_env.tasks import IMPACT_X, TaskSpec, get_task
from dyngrasp_env.vocabulary import GRAVITY, Phase

from .model import constraints as cs
from .model import spatial as sp
from .model.dynamics import G_O, G_R, NQ, NX, OBJECT, PALM, X_O, X_R, Z_O, Z_R, TwoBody, initial_state
from .model.impact import impact_map
from .model.strike import StrikeMap, load_strike_map
from .solver import CasadiActionModel, IpoptResult, IpoptTranscription, PhaseFunctions, Problem, ResetMap
from .solver import Phase as SolverPhase

ROBOT_LIMITS = {"force": 60.0, "torque": 6.0, "palm_spin": 18.0}
"""Palm force (N, per axis) and torque (N m) limits of a plausible arm carrying a 0.5 kg palm, and its
largest angular velocity (rad/s), inside the environment's ``max_palm_spin`` = 20 rad/s so that the
tracker has room to correct. A landing with matched spin needs ≈ 13–14 rad/s with our plain palm edge
(the impact spins the object faster than Table I's palm did), so the limit must stay above that."""
OBJECT_WRENCH_BOX = {"force": 100.0, "torque": 10.0}
"""Loose box on the object wrench ``f̂_o`` (it is fixed by the force linkage; the box only bounds it)."""
CONTACT_FORCE_BOX = 100.0
"""Loose box on contact-force controls; the real bounds are Eq. 8's inequalities."""

KNOTS = {"approach": 20, "coast": 5, "collide": 6, "roll": 20, "flight": 20, "catch": 25, "grasp": 25}
DURATION_BOUNDS = {
    "approach": (0.05, 0.40),
    "coast": (0.015, 0.015),
    "collide": (0.018, 0.018),
    "roll": (0.04, 0.30),
    "flight": (0.02, 0.30),
    "catch": (0.10, 0.60),
    "grasp": (0.10, 0.60),
}


STAGES = {"approach": Phase.APPROACH, "coast": Phase.APPROACH, "collide": Phase.COLLIDE, "flight": Phase.ROLL,
          "roll": Phase.ROLL, "catch": Phase.HOLD, "grasp": Phase.HOLD}
"""The task :class:`~dyngrasp_env.vocabulary.Phase` each OCP phase plans (its Table I boundary state and
switching time; the flight model's coast is the approach's end, its flight the rolling phase)."""
CONTACT_MODELS = ("pinned", "flight")
FLIGHT_FILE = Path(__file__).parent / "configs" / "flight.yaml"
MAX_STRIKE_FIT_ERROR = 0.05
"""The flight model plans only on a strike map whose leave-one-out spin error is below this (relative)."""


@dataclass(frozen=True)
class Margins:
    """What keeps an optimum off the edge of the model: table clearances (m), the palm's gap to the flying
    object's face, the landing funnel and the rolling contact's force floor and friction margin.

    The servos track to 1–3 mm, and a plan with zero margin scrapes the table in simulation: before the
    first contact the palm's leading corner keeps ``palm_before_contact`` (the skimming height), after
    it ``palm_after_contact``; the rear corner always ``palm_rear``; the flying object ``object``."""

    palm_before_contact: float = 0.0
    palm_after_contact: float = 0.0
    palm_rear: float = cs.PALM_REAR_CLEARANCE
    object: float = 0.0
    face_gap: float = 0.0
    """Flight: the gap the palm's edge keeps from the struck face between strike and landing
    (:func:`~.model.constraints.palm_edge_outside_face`)."""
    landing_spin: float = 0.5
    landing_slope: float = 10.0
    landing_curvature: float = 20.0
    """Flight: the landing funnel ``|φ̇| ≤ landing_spin + landing_slope · φ + landing_curvature · φ²``
    (:func:`~.model.constraints.landing_funnel`): ≤ 1 rad/s where the env starts to call it a landing
    (φ < 0.05), loose (≈ 30 rad/s) a radian before."""
    touchdown_speed: float = 0.02
    touchdown_rate: float = 20.0
    """Flight model: the touchdown funnel, closing speed ≤ ``touchdown_speed + touchdown_rate · d`` (m/s, 1/s;
    :func:`~.model.constraints.touchdown_funnel`)."""


@dataclass(frozen=True)
class FlightSettings:
    """The flight model's settings, ``expert/configs/flight.yaml``: how the strike is measured, the margins
    and weights it is planned with and IPOPT's continuation over the landing funnel."""

    strike: dict
    margins: Margins
    weights: Weights
    funnel_schedule: list[tuple[float, float, float]]

    @classmethod
    def load(cls, path: Path = FLIGHT_FILE) -> FlightSettings:
        d = yaml.safe_load(path.read_text())
        return cls(d["strike"], Margins(**d["margins"]), Weights(**d["weights"]),
                   [tuple(float(v) for v in f) for f in d["funnel_schedule"]])


@dataclass(frozen=True)
class Weights:
    """Cost weights of Eq. 9 (running ``Q``, ``R``; terminal ``Q_f``)."""

    r_force: float = 1e-3
    r_torque: float = 1e-1
    r_object: float = 1e-4
    r_contact: float = 1e-4
    q_angle: float = 1.0
    qf_angle: float = 100.0
    qf_velocity: float = 1.0
    qf_angular_velocity: float = 0.1
    qf_impact_velocity: float = 10.0
    """Flight model: Table I's impact speed ``|ẋ_r|``, soft (speed and lift are free in the measured box)."""
    q_post_impact_spin: float = 1.0
    """Flight model: Table I's post-impact object spin ``ẋ̄^[2]``, soft (running cost over the flight,
    where the free object's spin is the post-impact one)."""


class ConstraintKind(enum.Enum):
    """How a block of constraint rows is held, as Aligator's constraint sets: what a violation of it is."""

    DYNAMICS = "dynamics"
    """``x_{k+1} = f(x_k, u_k, Δt)``: the defect between knots."""
    EQUALITY = "equality"
    """``g(x_k, u_k, Δt) = 0`` on every knot of the phase."""
    INEQUALITY = "inequality"
    """``h(x_k, u_k, Δt) ≤ 0`` on every knot (the negative orthant)."""
    TERMINAL = "terminal"
    """``g_f(x_N, Δt) = 0`` at the phase's end."""
    BOUNDS = "bounds"
    """``u_lb ≤ u_k ≤ u_ub`` (a box)."""

    @property
    def is_inequality(self) -> bool:
        """Whether a violation is the excess over a bound (else the absolute residual of an equality)."""
        return self in (ConstraintKind.INEQUALITY, ConstraintKind.BOUNDS)


@dataclass(frozen=True)
class ConstraintBlock:
    """One named block of a phase's constraint rows: its name, its number of rows and its kind."""

    name: str
    size: int
    kind: ConstraintKind


@dataclass
class PhaseOCP:
    name: str
    case: str
    x: ca.SX
    u: ca.SX
    dt: ca.SX
    x_next: ca.SX
    running_cost: ca.SX
    terminal_cost: ca.SX
    eq: ca.SX | None
    ineq: ca.SX | None
    terminal_eq: ca.SX | None
    n_knots: int
    duration: float
    t_min: float
    t_max: float
    u_lb: np.ndarray
    u_ub: np.ndarray
    u_names: list[str]
    eq_names: list[tuple[str, int]] = field(default_factory=list)
    ineq_names: list[tuple[str, int]] = field(default_factory=list)
    te_names: list[tuple[str, int]] = field(default_factory=list)

    @property
    def nu(self) -> int:
        return int(self.u.numel())

    @property
    def constraints(self) -> list[ConstraintBlock]:
        """The phase's constraint blocks with their kinds, in row order within each kind."""
        kinds = ((self.eq_names, ConstraintKind.EQUALITY), (self.ineq_names, ConstraintKind.INEQUALITY),
                 (self.te_names, ConstraintKind.TERMINAL))
        return [ConstraintBlock(nm, n, kind) for names, kind in kinds for nm, n in names]

    @property
    def stage(self) -> Phase:
        """The task phase this OCP phase plans (:data:`STAGES`)."""
        return STAGES[self.name]


@dataclass
class TaskOCP:
    task: TaskSpec
    body: TwoBody
    x0: np.ndarray
    phases: list[PhaseOCP]
    resets: list[tuple[ca.SX, ca.SX, str] | None]
    weights: Weights
    impact_speed: float | None = None
    """``|ẋ_r|`` the approach's terminal equality imposes at impact (Table I's, or the override); the
    flight model's soft target."""
    contact_model: str = "pinned"
    """``"pinned"``: the paper's rolling about the palm's edge (Case II); ``"flight"``: the separated case,
    the struck object flies until the landing guard (:func:`build_ocp`)."""
    strike_map: StrikeMap | None = None
    """The flight model's measured strike (:mod:`expert.model.strike`)."""
    margins: Margins | None = None
    object_name: str | None = None


def _stack(blocks):
    blocks = [(n, e) for n, e in blocks if e is not None]
    if not blocks:
        return None, []
    return ca.vertcat(*[e for _, e in blocks]), [(n, int(e.numel())) for n, e in blocks]


def _palm_bounds():
    F, T = ROBOT_LIMITS["force"], ROBOT_LIMITS["torque"]
    return [-T, -F, -F], [T, F, F], ["tau_r", "fx_r", "fz_r"]


def _object_bounds():
    F, T = OBJECT_WRENCH_BOX["force"], OBJECT_WRENCH_BOX["torque"]
    return [-T, -F, -F], [T, F, F], ["tau_o", "fx_o", "fz_o"]


def _soft(expr_target_weight):
    return sum(w * (e - t) ** 2 for e, t, w in expr_target_weight if t is not None and w > 0)


def build_ocp(
    task: TaskSpec | str,
    object_name: str | None = None,
    weights: Weights | None = None,
    knots: dict | None = None,
    impact_speed: float | None = None,
    contact_model: str = "pinned",
    margins: Margins | None = None,
    strike_map: StrikeMap | None = None,
) -> TaskOCP:
    """The OCP of Eq. 9 for one Table I column. ``impact_speed`` overrides Table I's ``|ẋ_r|`` at impact.

    ``contact_model="pinned"``: approach, impact, rolling about the palm's edge (Case II), catch/grasp.
    ``"flight"``: the separated case of Sec. IV-A, approach, coast, measured strike, flight (the object
    ballistic, the palm free and outside its face), landing guard (:func:`~.model.constraints.landing_match`),
    catch/grasp; Table I's impact velocity and post-impact spin are soft there, so the strike's speed and
    lift can meet them as far as the flight allows. ``margins``: :class:`Margins` (default: the flight
    model's from ``expert/configs/flight.yaml``, none for the pinned model; ``weights`` likewise).
    """
    if contact_model not in CONTACT_MODELS:
        raise ValueError(f"unknown contact_model {contact_model!r}; valid: {', '.join(CONTACT_MODELS)}")
    flight = FlightSettings.load() if contact_model == "flight" else None
    clr = margins or (flight.margins if flight else Margins())
    task = get_task(task) if isinstance(task, str) else task
    W = weights or (flight.weights if flight else Weights())
    kn = {**KNOTS, **(knots or {})}
    body = TwoBody.from_task(task, object_name)
    bc = task.resolved_boundary()
    mu = body.obj.friction
    x0 = initial_state(body, task)
    v_imp = task.impact_speed if impact_speed is None else impact_speed

    phases: list[PhaseOCP] = []
    final = task.strategy  # "catch" | "grasp"
    if contact_model == "pinned":
        smap, names_ = None, ("approach", "roll", final)
    else:
        smap = strike_map or load_strike_map(task.name)
        if smap.residuals.get("spin_rel", 0.0) > MAX_STRIKE_FIT_ERROR:
            raise ValueError(
                f"the measured strike map of {task.name!r} is no model to plan on: its fit misses MuJoCo's "
                f"post-strike spin by up to {100 * smap.residuals['spin_rel']:.0f} % (leave-one-out; limit "
                f"{100 * MAX_STRIKE_FIT_ERROR:.0f} %): the strike keeps the object on the table over part of "
                "the measured grid"
            )
        names_ = ("approach", "coast", "collide", "flight", final)
        body = TwoBody.from_task(task, object_name, strike_height=smap.strike_height)
    cases = {"approach": "I", "coast": "I", "collide": "F", "roll": "II", "flight": "F", "catch": "III",
             "grasp": "III"}
    for pname in names_:
        case = cases[pname]
        x = ca.SX.sym("x", NX)
        dt = ca.SX.sym("dt")
        q, v = x[:NQ], x[NQ:]
        f_r = ca.SX.sym("f_r", 3)
        lb, ub, names = _palm_bounds()
        ucost = W.r_torque * f_r[0] ** 2 + W.r_force * (f_r[1] ** 2 + f_r[2] ** 2)
        eq_blocks, ineq_blocks, te_blocks = [], [], []
        if case in ("I", "F"):
            u = f_r
            x_next = body.step(case, x, f_r, None, dt)
            if pname in ("coast", "collide"):
                eq_blocks.append(("strike_hold", (x_next[NQ:][PALM] - v[PALM]) / dt))
            if pname == "coast":
                vn, qn_ = x_next[NQ:], x_next[:NQ]
                box = [(-vn[X_R], smap.ranges["speed"]), (vn[Z_R], smap.ranges["lift"]),
                       (qn_[G_R], smap.ranges["tilt"])]
                ineq_blocks.append(("strike_in_measured_range",
                                    ca.vertcat(*[e for y, (lo, hi) in box for e in (lo - y, y - hi)])))
            if pname == "flight":
                qn = x_next[:NQ]
                ineq_blocks.append(("object_above_table", cs.object_above_table(body, qn, clr.object)))
                ineq_blocks.append(("palm_edge_outside_face",
                                    cs.palm_edge_outside_face(body, qn, clr.face_gap)))
                ineq_blocks.append(("roll_angle_bounds", cs.roll_angle_bounds(qn)))
                ineq_blocks.append(("touchdown_funnel", cs.touchdown_funnel(
                    body, qn, x_next[NQ:], clr.touchdown_speed, clr.touchdown_rate)))
                ineq_blocks.append(("landing_funnel", cs.landing_funnel(
                    qn, x_next[NQ:], clr.landing_spin, clr.landing_slope, clr.landing_curvature)))
        else:
            f_o = ca.SX.sym("f_o", 3)
            olb, oub, onames = _object_bounds()
            lb, ub, names = lb + olb, ub + oub, names + onames
            ucost += W.r_object * ca.sumsqr(f_o)
            parts = [f_r, f_o]
            contacts = []
            if pname == "roll":
                contacts = [("C1", body.object_contact_local)]
            elif pname == "catch":
                contacts = [("C1", body.object_contact_local), ("C2", body.object_far_corner_local)]
            fcs = []
            for cname, _ in contacts:
                fc = ca.SX.sym(f"f_{cname}", 2)
                fcs.append(fc)
                parts.append(fc)
                lb += [-CONTACT_FORCE_BOX] * 2
                ub += [CONTACT_FORCE_BOX] * 2
                names += [f"fn_{cname}", f"ft_{cname}"]
                ucost += W.r_contact * ca.sumsqr(fc)
            u = ca.vertcat(*parts)
            x_next = body.step(case, x, f_r, f_o, dt)
            qn = x_next[:NQ]
            if pname == "roll":
                eq_blocks.append(("motion_linkage_eq5", cs.motion_linkage_roll(body, qn) / dt))
            else:
                eq_blocks.append(("motion_linkage_eq5", cs.motion_linkage_stick(body, qn) / dt))
            if contacts:
                eq_blocks.append(
                    (
                        "force_linkage_eq7",
                        cs.force_linkage(
                            body, q, f_o, [(loc, fc) for (_, loc), fc in zip(contacts, fcs, strict=True)]
                        ),
                    )
                )
                for (cname, _), fc in zip(contacts, fcs, strict=True):
                    ineq_blocks.append((f"friction_cone_eq8_{cname}", cs.friction_cone(fc, mu)))
            ineq_blocks.append(("object_above_table", cs.object_above_table(body, qn)))
            if pname == "roll":
                ineq_blocks.append(("roll_angle_bounds", cs.roll_angle_bounds(qn)))
        qn = x_next[:NQ]
        front = clr.palm_before_contact if pname in ("approach", "coast") else clr.palm_after_contact
        ineq_blocks.insert(
            0, ("palm_above_table", cs.palm_above_table(body, qn, max(clr.palm_rear, front), front))
        )
        w_max = ROBOT_LIMITS["palm_spin"]
        w_r = x_next[NQ + G_R]
        ineq_blocks.append(("palm_spin_limit", ca.vertcat(w_r - w_max, -w_r - w_max)))

        # ---- costs (Eq. 9): running x̃ᵀQx̃ + uᵀRu (integral: × Δt), terminal x̃ᵀQ_f x̃
        stage = STAGES[pname]
        pose, vel = bc[stage]
        running = dt * (
            ucost + _soft([(q[G_R], pose[2], W.q_angle), (q[G_O], pose[3], W.q_angle if case != "I" else 0)])
        )
        if case == "F":
            running = dt * (ucost + _soft([(v[G_O], bc[1][1][3], W.q_post_impact_spin)]))
        elif smap is not None and pname in ("approach", "coast"):
            # the flight model strikes with C_r (tilt in the measured range), not at Table I's impact tilt
            running = dt * ucost
        if pname == "approach" and contact_model == "pinned":
            cr = body.palm_point(q, body.palm_contact_local)
            te_blocks.append(
                ("impact_contact_point", ca.vertcat(cr[0] - IMPACT_X, cr[1] - body.contact_height))
            )
            te_blocks.append(("impact_velocity", ca.vertcat(v[X_R] + v_imp, v[Z_R], v[G_R])))
            term = _soft([(q[G_R], pose[2], W.qf_angle)])
        elif pname == "approach":
            term = ca.SX(0)
        elif pname == "coast":
            cr = body.palm_point(q, body.palm_contact_local)
            te_blocks.append(
                ("impact_contact_point", ca.vertcat(cr[0] - IMPACT_X, cr[1] - body.contact_height))
            )
            te_blocks.append(("impact_palm_spin", ca.vertcat(v[G_R])))
            term = _soft([(v[X_R], -v_imp, W.qf_impact_velocity)])
        elif pname in ("roll", "flight"):
            if pname == "roll":
                te_blocks.append(("landing_attitude", ca.vertcat(q[G_O] - q[G_R])))
                te_blocks.append(("landing_relative_spin", ca.vertcat(v[G_O] - v[G_R])))
            else:
                te_blocks.append(("landing_guard", cs.landing_match(body, q, v)))
            term = _soft(
                [
                    (q[G_R], pose[2], W.qf_angle),
                    (v[X_R], vel[0], W.qf_velocity),
                    (v[Z_R], vel[1], W.qf_velocity),
                    (v[G_R], vel[2], W.qf_angular_velocity),
                ]
            )
        elif pname == "collide":
            term = ca.SX(0)
        else:
            te_blocks.append(("at_rest", ca.vertcat(v[X_R], v[Z_R], v[G_R])))
            term = _soft([(q[G_R], pose[2], W.qf_angle)])
        eq, eq_names = _stack(eq_blocks)
        ineq, ineq_names = _stack(ineq_blocks)
        te, te_names = _stack(te_blocks)
        tmin, tmax = DURATION_BOUNDS[pname]
        dur = task.paper_switching_times[stage] - (task.paper_switching_times[stage - 1] if stage else 0.0)
        if smap is not None and pname in ("coast", "collide"):
            tmin = tmax = dur = smap.coast if pname == "coast" else smap.hold
        elif smap is not None and pname == "approach":
            dur -= smap.coast
        phases.append(
            PhaseOCP(
                pname,
                case,
                x,
                u,
                dt,
                x_next,
                running,
                ca.SX(term) if not isinstance(term, ca.SX) else term,
                eq,
                ineq,
                te,
                kn[pname],
                float(np.clip(dur, tmin, tmax)),
                tmin,
                tmax,
                np.array(lb, float),
                np.array(ub, float),
                names,
                eq_names,
                ineq_names,
                te_names,
            )
        )

    xi = ca.SX.sym("x", NX)
    x_plus = impact_map(body, xi) if smap is None else smap.reset_map(body, xi, kn["collide"])
    k_imp = 1 if smap is None else 2  # the impact enters the phase after the approach (and the coast)
    resets: list = [None] * len(phases)
    resets[k_imp] = (xi, x_plus, "impact")
    return TaskOCP(task, body, x0, phases, resets, W, float(v_imp), contact_model, smap,
                   clr, object_name)


# --------------------------------------------------------------------------- initial guess
def _smooth(s):
    return s * s * (3 - 2 * s)


def initial_guess(ocp: TaskOCP) -> tuple[list[np.ndarray], list[np.ndarray], list[float]]:
    """A kinematically consistent guess (constant acceleration, object pinned on the palm's edge while
    rolling, rigidly carried afterwards); controls from inverse dynamics of Eq. 18–19."""
    body, task = ocp.body, ocp.task
    bc = task.resolved_boundary()
    Xs, Us, Ts = [], [], []
    x = ocp.x0.copy()
    for i, ph in enumerate(ocp.phases):
        if i > 0 and ocp.resets[i] is not None:
            x = np.asarray(ca.Function("r", [ocp.resets[i][0]], [ocp.resets[i][1]])(x)).ravel()
        N, T = ph.n_knots, ph.duration
        dt = T / N
        s = np.linspace(0.0, 1.0, N + 1)
        Q = np.zeros((N + 1, NQ))
        if ph.name == "approach":
            v, lift, g1 = task.impact_speed, 0.0, float(np.clip(bc[0][0][2], 0.0, 0.9))
            xr1, zr1 = body.impact_palm_pose(g1)
            if ocp.contact_model == "flight":  # the approach ends where the coast into the strike begins
                coast = ocp.phases[1]
                v = float(np.clip(v, *_range(ocp, "speed")))
                lift = float(np.mean(_range(ocp, "lift")))
                g1 = float(np.clip(FLIGHT_IMPACT_TILT_GUESS, *_range(ocp, "tilt")))
                xr1, zr1 = body.impact_palm_pose(g1)
                xr1, zr1 = xr1 + v * coast.duration, zr1 - lift * coast.duration
            # x(s) reaches the impact point with speed v: quadratic in s
            xs0 = x[X_R]
            d = xr1 - xs0
            a2 = -v * T - d  # x = xs0 + b s + a2 s^2 with x(1) = xr1, dx/ds(1) = -v T
            b = d - a2
            Q[:, X_R] = xs0 + b * s + a2 * s * s
            dz = zr1 - x[Z_R]  # cubic in s from rest to the lift speed
            Q[:, Z_R] = x[Z_R] + (3 * dz - lift * T) * s * s + (lift * T - 2 * dz) * s**3
            Q[:, G_R] = x[G_R] + (g1 - x[G_R]) * _smooth(s)
            Q[:, OBJECT] = x[OBJECT]
        elif ph.name == "coast":
            Q = np.hstack([x[PALM] + np.outer(s * T, x[NQ:][PALM]), np.tile(x[OBJECT], (N + 1, 1))])
        elif ph.name in ("collide", "flight"):
            Q, V = _flight_guess(body, ph, x, T, hold=ph.name == "collide")
        else:
            pose, vel = bc[2] if ph.name == "roll" else bc[3]
            gr0 = x[G_R]
            gr1 = pose[2] if pose[2] is not None else gr0
            vx = [x[NQ + X_R]] * 2 if ph.name != "roll" else [x[NQ + X_R], vel[0]]
            if ph.name == "roll":
                vz = [x[NQ + Z_R], vel[1]]
                Q[:, X_R] = x[X_R] + T * (vx[0] * s + 0.5 * (vx[1] - vx[0]) * s * s)
                Q[:, Z_R] = x[Z_R] + T * (vz[0] * s + 0.5 * (vz[1] - vz[0]) * s * s)
                go0 = x[G_O]
                Q[:, G_R] = gr0 + (gr1 - gr0) * _smooth(s)
                # object: from go0 to gr1 with its initial spin, ending with the palm's
                w0 = x[NQ + G_O] * T
                c = 3 * (gr1 - go0) - 2 * w0 - 0.0
                Q[:, G_O] = go0 + w0 * s + c * s * s + (gr1 - go0 - w0 - c) * s**3
                Q[:, G_O] = np.maximum(Q[:, G_O], Q[:, G_R])
            else:
                v0 = x[NQ:][[X_R, Z_R]]
                # decelerate linearly to rest over T: x = x0 + v0 T (s - s^2/2)
                Q[:, X_R] = x[X_R] + v0[0] * T * (s - 0.5 * s * s)
                Q[:, Z_R] = x[Z_R] + v0[1] * T * (s - 0.5 * s * s)
                w0 = x[NQ + G_R] * T
                # cubic from gr0 (slope w0) to gr1 (slope 0)
                a3 = w0 - 2 * (gr1 - gr0)
                a2 = 3 * (gr1 - gr0) - 2 * w0
                Q[:, G_R] = gr0 + w0 * s + a2 * s * s + a3 * s**3
                Q[:, G_O] = Q[:, G_R]
            for n in range(N + 1):
                co = body.palm_point(Q[n], body.palm_contact_local)
                lx, lz = body.object_contact_local
                gx = np.cos(Q[n, G_O]) * lx - np.sin(Q[n, G_O]) * lz
                gz = np.sin(Q[n, G_O]) * lx + np.cos(Q[n, G_O]) * lz
                Q[n, X_O], Q[n, Z_O] = co[0] - gx, co[1] - gz
        if ph.name not in ("collide", "flight"):
            Q[0] = x[:NQ]
            V = np.zeros((N + 1, NQ))
            V[0] = x[NQ:]
            V[1:] = np.diff(Q, axis=0) / dt
        X = np.hstack([Q, V])
        U = np.zeros((N, ph.nu))
        for n in range(N):
            qdd = (V[n + 1] - V[n]) / dt
            U[n] = _inverse_dynamics(body, ph, Q[n], V[n], qdd)
        U = np.clip(U, ph.u_lb, ph.u_ub)
        Xs.append(X)
        Us.append(U)
        Ts.append(T)
        x = X[-1].copy()
    return Xs, Us, Ts


FLIGHT_IMPACT_TILT_GUESS = 0.9
"""The flight model's guess of the palm's tilt at impact (rad): tilted up, it only has to turn down with
the falling object to meet it, not first up past it."""


def _range(ocp: TaskOCP, name: str) -> tuple[float, float]:
    lo, hi = ocp.strike_map.ranges[name]
    return lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo)


def _flight_guess(body: TwoBody, ph: PhaseOCP, x: np.ndarray, T: float, hold: bool = False):
    """The object ballistic from the post-impact state ``x`` (the discrete dynamics, exactly); the palm on a
    cubic from its post-impact pose and velocity to the landing guard's (its edge on the struck point, its
    face along the face, moving with it) at ``T``; ``hold``: the palm keeps its velocity (the strike)."""
    N = ph.n_knots

    def ballistic(t_end):
        h = t_end / N
        q, v = x[:NQ].copy(), x[NQ:].copy()
        Qo, Vo = [q[OBJECT].copy()], [v[OBJECT].copy()]
        for _ in range(N):
            v[Z_O] -= GRAVITY * h
            q[OBJECT] += h * v[OBJECT]
            Qo.append(q[OBJECT].copy())
            Vo.append(v[OBJECT].copy())
        return np.array(Qo), np.array(Vo)

    Qo, Vo = ballistic(T)
    if hold:
        h = T / N
        V = np.tile(x[NQ:], (N + 1, 1))
        V[:, OBJECT] = Vo
        Qr = x[PALM] + np.arange(N + 1)[:, None] * h * x[NQ:][PALM]
        return np.hstack([Qr, Qo]), V
    g, w = Qo[-1, 2], Vo[-1, 2]
    ox, oz = sp.rotate(g, body.palm_contact_local)
    co = body.object_point(np.r_[0, 0, 0, Qo[-1]], body.object_contact_local)
    vco = body.object_point_velocity(np.r_[0, 0, 0, Qo[-1]], np.r_[0, 0, 0, Vo[-1]],
                                     body.object_contact_local)
    p1 = np.array([co[0] - ox, co[1] - oz, g])
    v1 = np.array([vco[0] + w * oz, vco[1] - w * ox, w])
    p0, v0 = x[PALM], x[NQ:][PALM]
    s = np.linspace(0.0, 1.0, N + 1)[:, None]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    Qr = h00 * p0 + h10 * T * v0 + h01 * p1 + h11 * T * v1
    Q = np.hstack([Qr, Qo])
    V = np.zeros((N + 1, NQ))
    V[0] = x[NQ:]
    V[1:, PALM] = np.diff(Qr, axis=0) / (T / N)
    V[:, OBJECT] = Vo
    return Q, V


def _inverse_dynamics(body: TwoBody, ph: PhaseOCP, q, v, qdd):
    """Controls that produce ``qdd`` through Eq. 18–19 (object wrench split on the contacts by least
    squares)."""
    def a_hat(ref, vref, w, acc, dw):
        # inverse of spatial.classical_acceleration
        return np.array([dw, acc[0] + dw * ref[1] + w * vref[1], acc[1] - dw * ref[0] - w * vref[0]])

    a_r = a_hat((q[X_R], q[Z_R]), (v[X_R], v[Z_R]), v[G_R], qdd[X_R : Z_R + 1], qdd[G_R])
    I_r, p_r = body.spatial_inertia_r(q), body.bias_r(q, v)
    if ph.case in ("I", "F"):
        F_r = I_r @ a_r + p_r
        F_o = np.zeros(3)
    else:
        a_o = a_hat((q[X_O], q[Z_O]), (v[X_O], v[Z_O]), v[G_O], qdd[X_O : Z_O + 1], qdd[G_O])
        F_o = body.spatial_inertia_o(q) @ a_o + body.bias_o(q, v)
        F_r = I_r @ a_r + p_r + F_o
    f_r = np.array([F_r[0] - sp.cross2((q[X_R], q[Z_R]), (F_r[1], F_r[2])), F_r[1], F_r[2]])
    if ph.case in ("I", "F"):
        return f_r
    f_o = np.array([F_o[0] - sp.cross2((q[X_O], q[Z_O]), (F_o[1], F_o[2])), F_o[1], F_o[2]])
    out = [f_r, f_o]
    ncont = (ph.nu - 6) // 2
    if ncont:
        locs = [body.object_contact_local, body.object_far_corner_local][:ncont]
        G = np.zeros((3, 2 * ncont))
        for j, loc in enumerate(locs):
            for k, unit in enumerate(((1.0, 0.0), (0.0, 1.0))):
                w = cs.grasp_map_wrench(body, q, [(loc, unit)])
                G[:, 2 * j + k] = [float(e) for e in w]
        fc, *_ = np.linalg.lstsq(G, f_o, rcond=None)
        out.append(fc)
    return np.concatenate(out)


# --------------------------------------------------------------------------- FT-CDDP problem
def to_solver_problem(ocp: TaskOCP, durations: list[float] | None = None, jit: bool | str = False):
    """The same OCP as :class:`expert.solver.Problem` for FT-CDDP (``jit``: evaluate compiled code,
    ``"auto"`` where the disk cache holds it; see :class:`expert.solver.CasadiActionModel`)."""
    phases = []
    for i, ph in enumerate(ocp.phases):
        model = CasadiActionModel(
            x=ph.x,
            u=ph.u,
            dt=ph.dt,
            x_next=ph.x_next,
            running_cost=ph.running_cost,
            terminal_cost=ph.terminal_cost,
            eq=ph.eq,
            ineq=ph.ineq,
            terminal_eq=ph.terminal_eq,
            name=ph.name,
            jit=jit,
        )
        model.prepare(ph.n_knots)
        T = ph.duration if durations is None else durations[i]
        phases.append(
            SolverPhase(
                model,
                n_knots=ph.n_knots,
                duration=T,
                t_min=ph.t_min,
                t_max=ph.t_max,
                u_lb=ph.u_lb,
                u_ub=ph.u_ub,
            )
        )
    # ``ocp.resets[i]`` is the map *entering* phase i (resets[0] is None); the solver's ``resets[i]``
    # maps the end of phase i to the start of phase i+1: shift by one.
    if ocp.resets[0] is not None:
        raise ValueError("TaskOCP.resets[0] must be None: nothing precedes the first phase")
    resets = [None if r is None else ResetMap(x=r[0], x_plus=r[1], name=r[2]) for r in ocp.resets[1:]]
    return Problem(ocp.x0, phases=phases, resets=resets)


# --------------------------------------------------------------------------- IPOPT transcription
def solve_ipopt(
    ocp: TaskOCP,
    init=None,
    tol: float = 1e-8,
    max_iter: int = 1000,
    print_level: int = 0,
    expand: bool = True,
) -> IpoptResult:
    """The task OCP through the project's one IPOPT transcription (:class:`expert.solver.IpoptTranscription`:
    multiple shooting with exactly the discrete dynamics, costs, constraints, bounds and free durations
    FT-CDDP sees), IPOPT's adaptive barrier, from ``init`` (default :func:`initial_guess`).

    ``expand``: casadi's ``expand`` option (the MX graph as one SX expression: 2-3x faster evaluation;
    ``False`` evaluates the MX graph, the slower reference of the benchmarks before 2026-12-21)."""
    Xs0, Us0, Ts0 = init if init is not None else initial_guess(ocp)
    phases = [
        PhaseFunctions(ph.x, ph.u, ph.dt, ph.x_next, ph.running_cost, ph.eq, ph.ineq, ph.terminal_cost,
                       ph.terminal_eq, ph.n_knots, np.asarray(ph.u_lb, float), np.asarray(ph.u_ub, float),
                       ph.t_min, ph.t_max)
        for ph in ocp.phases
    ]  # fmt: skip
    resets = [None if r is None else (r[0], r[1]) for r in ocp.resets[1:]]  # ocp.resets[i] enters phase i
    tr = IpoptTranscription(phases, ocp.x0, resets, tol=tol, constr_viol_tol=1e-9, max_iter=max_iter,
                            print_level=print_level, expand=expand, options={"ipopt.mu_strategy": "adaptive"})
    r = tr.solve(Xs0, Us0, Ts0)
    return dataclasses.replace(r, durations=[float(t) for t in r.durations])


__all__ = [
    "ROBOT_LIMITS",
    "Weights",
    "ConstraintBlock",
    "ConstraintKind",
    "PhaseOCP",
    "STAGES",
    "TaskOCP",
    "build_ocp",
    "initial_guess",
    "to_solver_problem",
    "solve_ipopt",
    "IpoptResult",
    "math",
]
