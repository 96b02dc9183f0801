"""The shared vocabulary (dyngrasp_env.vocabulary) and the typed constraint kinds of the OCP: the names
every layer uses mean what the env, the planner and the reports mean by them."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import dyngrasp_env  # noqa: F401 - registers the ids
from dyngrasp_env.vocabulary import FAILURES, Failure, Phase, PlanStatus, wrap_angle
from expert.model.dynamics import G_O, G_R, NQ, NX, OBJECT, PALM, X_O, X_R, Z_O, Z_R
from expert.ocp import ConstraintKind, build_ocp, initial_guess
from expert.plan import constraint_report, constraint_violations
from expert.policy import PLAN_PHASES


def test_phases_are_the_env_phases_in_order_and_named_by_the_task():
    env = gym.make("dyngrasp/GraspLow-v0")
    _, info = env.reset(seed=0)
    assert info["phase"] is Phase.APPROACH and list(Phase) == [0, 1, 2, 3]
    assert [env.unwrapped.phase_names[p] for p in Phase] == ["approach", "collide", "roll", "grasp"]
    assert Phase(np.int64(2)) is Phase.ROLL  # phases read back from a dataset's integer array
    assert np.asarray([Phase.ROLL, Phase.HOLD]).dtype.kind == "i"
    env.close()


def test_failure_labels_are_the_codes_of_info_failure():
    assert FAILURES == ("none", "hard_landing", "fell_on_table", "fell_off_palm", "palm_hit_table", "timeout",
                        "object_lost")
    assert all(FAILURES[f] == f.label for f in Failure) and Failure.NONE == 0


def test_plan_status_equals_prints_and_serialises_as_its_value():
    s = PlanStatus.NOT_CONVERGED
    assert s == "not_converged" and str(s) == f"{s}" == "not_converged"
    assert json.dumps({"status": s}) == '{"status": "not_converged"}'


@pytest.mark.parametrize("a", [0.0, math.pi, -math.pi, 3.5, -7.0, 100.0])
def test_wrap_angle_lands_in_the_half_open_interval_and_keeps_the_angle(a):
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-12)
    arr = wrap_angle(np.array([a, a]))  # arrays wrap entry by entry, bit for bit as the scalar
    assert arr.tolist() == [w, w]


def test_state_names_index_the_model_state():
    assert (X_R, Z_R, G_R, X_O, Z_O, G_O) == tuple(range(NQ)) and NX == 2 * NQ
    q = np.arange(NQ)
    assert q[PALM].tolist() == [X_R, Z_R, G_R] and q[OBJECT].tolist() == [X_O, Z_O, G_O]


def test_ocp_phases_plan_the_task_phases():
    pinned = build_ocp("catch-low")
    assert [ph.stage for ph in pinned.phases] == list(PLAN_PHASES) == [Phase.APPROACH, Phase.ROLL, Phase.HOLD]
    flight = build_ocp("catch-low", contact_model="flight")
    assert [(ph.name, ph.stage) for ph in flight.phases] == [
        ("approach", Phase.APPROACH), ("coast", Phase.APPROACH), ("collide", Phase.COLLIDE),
        ("flight", Phase.ROLL), ("catch", Phase.HOLD)]


def test_constraint_blocks_carry_their_kind_and_the_report_classifies_by_it():
    ocp = build_ocp("catch-low")
    roll = ocp.phases[1]
    kinds = {c.name: c.kind for c in roll.constraints}
    assert kinds["friction_cone_eq8_C1"] is ConstraintKind.INEQUALITY
    assert kinds["motion_linkage_eq5"] is kinds["force_linkage_eq7"] is ConstraintKind.EQUALITY
    assert kinds["landing_attitude"] is ConstraintKind.TERMINAL
    assert sum(c.size for c in roll.constraints if c.kind is ConstraintKind.INEQUALITY) == roll.ineq.numel()
    Xs, Us, Ts = initial_guess(ocp)
    report = constraint_violations(ocp, Xs, Us, Ts)
    assert [(v.label, v.value) for v in report] == constraint_report(ocp, Xs, Us, Ts)
    by_label = {v.label: v for v in report}
    assert by_label["roll end: landing_attitude"].kind is ConstraintKind.TERMINAL
    assert by_label["catch: control bounds"].kind is ConstraintKind.BOUNDS
    assert by_label["approach: dynamics"].kind is ConstraintKind.DYNAMICS
    assert all(v.value >= 0.0 for v in report)
