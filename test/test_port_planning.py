"""The planner through a port (planning/port_zones.py, port_passage.py): the relaxed balance check
by hand, the bound of R along motions against dense sampling, a motion whose ends are held but
whose middle is not, the port clearance, the passage's order (the rear leg folds only once the
tube holds the robot), an ingress planned from the goal alone and reached, and the refusal
without the relaxation."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mirrax_control.constraints.port_support import wheel_world
from mirrax_control.kinematics import evaluate, rotation
from mirrax_control.model import load_model
from mirrax_control.params import load_params
from mirrax_control.planning import load_settings, port_passage
from mirrax_control.planning.navigator import Navigator
from mirrax_control.planning.planner import Plan, Planner, PlanStatus
from mirrax_control.planning.validity import CircleWorld, world_of
from mirrax_control.sim import port_tasks
from mirrax_control.sim.planned import load_planning, simulate_planned
from mirrax_control.sim.summary import summarize
from mirrax_control.solvers import quiet_solver
from mirrax_control.world.ports import port_coordinates, port_walls

MODEL, PARAMS, SETTINGS = load_model(), load_params(), load_settings()
D_B, R_MAX = 0.035, 0.06   # the paper's d_b and config's port_relaxation (m)
HELD = PARAMS.port_support_depth + PARAMS.port_support_ramp  # a wheel this deep is fully held
PORT = np.array([0.4, -0.3, 0.7, 0.15, 1.5, 1.0])  # at an angle, 150 mm
HALF = math.pi / 2


def on_axis(port: np.ndarray, s: float, lat: float = 0.0, phi1: float = HALF,
            phi2: float = -HALF) -> np.ndarray:
    c, sn = math.cos(port[2]), math.sin(port[2])
    return np.array([port[0] + c * s - sn * lat, port[1] + sn * s + c * lat, port[2], phi1, phi2])


def planner(model: str = "support_line", support: bool = True, ports=PORT) -> Planner:
    params = dataclasses.replace(PARAMS, balance_model=model, enable_port_support=support)
    return Planner(MODEL, params, SETTINGS, np.reshape(ports, (-1, 6)))


def port_world(ports=PORT):
    return world_of(np.zeros((0, 3)), port_walls(np.reshape(ports, (-1, 6))))


@pytest.mark.parametrize("model", ["support_line", "support_polygon"])
def test_relaxed_balance_by_hand(model: str) -> None:
    # Straight line: the CoM on the wheels' line, h_b = d_b under both models. A ramp-deep wheel
    # is fully held (U = 1): h_b - R = d_b - R_max = -0.025; a metre out in the room R = 0.
    check = planner(model).checker(port_world())
    inside, outside = on_axis(PORT, 0.75), on_axis(PORT, -1.5)
    assert check.balance_value(inside) == pytest.approx(D_B - R_MAX, abs=1e-9)
    assert check.balance_value(outside) == pytest.approx(D_B, abs=1e-9)
    assert check.valid(inside) and not check.valid(outside)
    assert "unbalanced" in check.reason(outside) and check.reason(inside) == ""
    off = planner(model, support=False).checker(port_world())
    assert off.balance_value(inside) == pytest.approx(D_B, abs=1e-9) and not off.valid(inside)


def test_relaxation_bound_holds_along_motions_near_the_port() -> None:
    # |dR/ds| along a motion, sampled densely, never exceeds the bound of port_zones.py; and the
    # bound is not vacuous: somewhere R moves at more than a tenth of it.
    check = planner().checker(port_world())
    rng = np.random.default_rng(3)
    ratios = []
    for _ in range(40):
        a = on_axis(PORT, rng.uniform(-0.8, 0.9), rng.uniform(-0.1, 0.1), rng.uniform(0, math.pi),
                    rng.uniform(-math.pi, 0))
        b = a + rng.uniform(-1, 1, 5) * [0.3, 0.05, 0.3, 0.5, 0.5]
        d = check.delta(a, b)
        s = np.linspace(0.0, 1.0, 201)
        r = np.array([check.ports.relaxation(evaluate(MODEL, a + t * d)) for t in s])
        slope = float(np.max(np.abs(np.diff(r)) / np.diff(s)))
        bound = check.ports.relaxation_lipschitz(evaluate(MODEL, a), check.bound(a, b))
        assert slope <= bound + 1e-9
        ratios.append(slope / bound if bound else 0.0)
    assert max(ratios) > 0.05  # R does change on these motions (the bound counts every pair)


def test_relaxation_bound_by_hand_at_the_steepest_point() -> None:
    # Straight line driven 10 mm along the axis, the front outer wheel at the middle of its ramp
    # (s = s0 + ell / 2), every other wheel more than 10 mm from a support zone: dR/ds is
    # R_max S'(1/2) / ell * 0.01 = R_max 1.5 / ell * 0.01, and the bound is sqrt(5) times that.
    ell, s0, outer = PARAMS.port_support_ramp, PARAMS.port_support_depth, 0.216 + 0.4005
    check = planner().checker(port_world())
    a, b = on_axis(PORT, s0 + ell / 2 - outer - 0.005), on_axis(PORT, s0 + ell / 2 - outer + 0.005)
    s = np.linspace(0.0, 1.0, 101)
    r = np.array([check.ports.relaxation(evaluate(MODEL, a + t * (b - a))) for t in s])
    slope = float(np.max(np.diff(r) / np.diff(s)))
    assert slope == pytest.approx(R_MAX * 1.5 / ell * 0.01, rel=2e-3)
    bound = check.ports.relaxation_lipschitz(evaluate(MODEL, a), check.bound(a, b))
    assert bound == pytest.approx(math.sqrt(5.0) * R_MAX * 1.5 / ell * 0.01, rel=1e-9)


def test_a_motion_between_two_held_states_through_the_room_is_invalid() -> None:
    # Two parallel ports 1 m apart, no walls in the world: the robot straight in one slides
    # sideways, legs fixed, into the other. Both ends are held (h_b - R = -0.025), the middle is
    # a metre from any tube (R = 0, h_b = d_b > 0): only R's base-motion term can show it.
    other = PORT + [-math.sin(PORT[2]), math.cos(PORT[2]), 0, 0, 0, 0]
    check = planner(ports=[PORT, other]).checker(CircleWorld(np.zeros((0, 3))))
    a, b = on_axis(PORT, 0.75), on_axis(other, 0.75)
    assert check.valid(a) and check.valid(b)
    assert check.balance_value(0.5 * (a + b)) == pytest.approx(D_B, abs=1e-9)
    assert not check.motion_valid(a, b)


def test_port_clearance_applies_at_the_tube_only() -> None:
    # Centred in a 150 mm tube the robot circles (r 0.07) have 5 mm each side: valid with the
    # port clearance (2 mm). The same 5 mm from the facility wall far from the mouth (l = 0.6)
    # is not at a tube: the full clearance (20 mm) is needed there.
    check = planner().checker(port_world())
    inside = on_axis(PORT, 0.75)
    assert check.gaps(inside[None])[0] == pytest.approx(0.005, abs=1e-9)
    assert check.valid(inside)
    # U shape with +y_b along the port axis, 0.6 m beside the mouth: the legs point at the
    # wall, their outer circles end 0.4005 + 0.07 from the base link; joints at l = 0.6 -+ 0.216
    def beside(gap: float) -> np.ndarray:
        return np.array([*(PORT[:2] + rotation(PORT[2]) @ [-0.4705 - gap, 0.6]), PORT[2] - HALF, 0, 0])

    assert check.gaps(beside(0.005)[None])[0] == pytest.approx(0.005, abs=1e-9)
    assert not check.valid(beside(0.005)) and check.valid(beside(0.021))
    # The port clearance is geometry: it holds with the relaxation off too. The front leg along
    # the axis in the tube, the rear leg unfolded (phi1 = 0): balanced by the support line alone.
    held = on_axis(PORT, -0.12 - 0.216, 0.0, 0.0, -HALF)
    off = planner(support=False).checker(port_world())
    assert off.balance_value(held) < 0.0 and off.gaps(held[None])[0] < SETTINGS.clearance
    assert off.valid(held)


@pytest.mark.parametrize("model", ["support_line", "support_polygon"])
def test_ingress_plan_folds_the_rear_leg_only_once_held(model: str) -> None:
    plan_ = planner(model).plan(port_tasks.waypoints(MODEL, PORT)["room"], on_axis(PORT, 0.75),
                                port_world())
    assert plan_.status is PlanStatus.PLANNED, plan_.message
    w = plan_.waypoints
    check = planner(model).checker(port_world())
    assert all(check.balance_value(q) <= 0.0 for q in w)
    depth = np.array([port_coordinates(PORT, wheel_world(evaluate(MODEL, q))[0])[0].max() for q in w])
    folding = w[:, 3] > math.radians(30.0)
    assert folding.any() and np.all(depth[folding] >= HELD)    # the tube holds it first
    first = int(np.argmax(depth > 0.0))                        # the front leg enters ...
    assert abs(math.remainder(w[first, 2] + w[first, 4] + HALF - PORT[2], 2 * math.pi)) < 1e-6
    assert w[first, 3] < math.radians(30.0)                    # ... along the axis, rear unfolded
    assert plan_.precise[first] and plan_.precise[-2] and not plan_.precise[0]


def stalled_in_the_turn() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ingress passage's states to the goal straight in PORT, its goal, and a robot a few mm
    off its state during the turn (a stall there)."""
    goal = on_axis(PORT, 0.75)
    check = planner().checker(port_world())
    check.anchors = [goal, goal]
    states = port_passage.passage(check, goal)
    return states, goal, states[4] + [0.002, -0.001, 0.003, 0.004, -0.003]


def test_a_replan_from_the_passage_joins_it() -> None:
    # the new plan joins the passage at a later state and goes on along it (the rear leg folded
    # in place, at the held pose), every waypoint precise
    states, goal, here = stalled_in_the_turn()
    plan_ = planner().plan(here, goal, port_world())
    assert plan_.status is PlanStatus.PLANNED and plan_.precise.all()
    assert any(np.allclose(w, states[-2]) for w in plan_.waypoints)
    assert not any(np.allclose(w, s) for w in plan_.waypoints for s in states[:5])  # not back


def test_an_egress_replanned_part_way_out_leaves_by_the_passage() -> None:
    # the same state during an egress (goal in the room): out along the passage to its stand-off,
    # those waypoints precise, never back in to the folded pose
    states, _, here = stalled_in_the_turn()
    plan_ = planner().plan(here, port_tasks.waypoints(MODEL, PORT)["room"], port_world())
    assert plan_.status is PlanStatus.PLANNED, plan_.message
    out = [i for i, w in enumerate(plan_.waypoints) if np.allclose(w, states[0])]
    assert out and plan_.precise[:out[0] + 1].all()
    assert not any(np.allclose(w, s) for w in plan_.waypoints for s in states[5:])


def test_egress_plan_is_the_passage_reversed() -> None:
    w = port_tasks.waypoints(MODEL, PORT)
    plan_ = planner().plan(on_axis(PORT, 0.75), w["room"], port_world())
    assert plan_.status is PlanStatus.PLANNED, plan_.message
    assert plan_.precise[0] and not plan_.precise[-2]
    unfolded = int(np.argmax(plan_.waypoints[:, 3] < math.radians(30.0)))
    assert unfolded > 0 and plan_.waypoints[:unfolded, 4] == pytest.approx(-HALF)  # in line till then


def test_without_the_relaxation_the_goal_in_the_port_is_refused() -> None:
    plan_ = planner(support=False).plan(port_tasks.waypoints(MODEL, PORT)["room"],
                                        on_axis(PORT, 0.75), port_world())
    assert plan_.status is PlanStatus.INVALID_GOAL and "unbalanced" in plan_.message


def test_navigator_hands_a_precise_waypoint_over_within_port_handover() -> None:
    nav = Navigator(SETTINGS)
    nav.set_goal(np.zeros(5), 0.0)
    request = nav.request(np.zeros(5))
    waypoints = np.array([[1.0, 0, 0, 0, 0], [2.0, 0, 0, 0, 0], [3.0, 0, 0, 0, 0]])
    nav.accept(request, Plan(PlanStatus.PLANNED, waypoints, 0.0, precise=np.array([True, False, False])), 0.0)
    near = SETTINGS.port_handover * 3  # within handover_xy (0.1), not within port_handover (0.01)
    assert near < SETTINGS.handover_xy
    assert nav.setpoint(np.array([1.0 - near, 0, 0, 0, 0]), 0.1)[0] == 1.0
    assert nav.setpoint(np.array([1.0 - SETTINGS.port_handover / 2, 0, 0, 0, 0]), 0.2)[0] == 2.0
    assert nav.setpoint(np.array([2.0 - near, 0, 0, 0, 0]), 0.3)[0] == 3.0  # a loose one


@pytest.mark.parametrize("support", [True, False])
def test_planned_ingress_is_reached_and_refused_without_support(support: bool) -> None:
    # the 200 mm port (the faster mouth), from the U shape 1 m out, the final goal alone
    port = np.array([0.0, 0.0, 0.0, 0.20, 1.5, 1.0])
    scenario = port_tasks.goal_only(port_tasks.ingress(MODEL, port))
    if not support:  # refused at once: a few seconds show that the robot stays
        scenario = dataclasses.replace(scenario, duration=3.0)
    params = dataclasses.replace(PARAMS, enable_port_support=support)
    with quiet_solver():
        s = summarize(simulate_planned(scenario, MODEL, params, load_planning(scenario)))
    assert s["solver_failures"] == 0 and s["min_clearance"] >= 0.0 and s["max_h_balance"] <= 0.0
    if support:
        assert s["reached"] and s["wholly_in_port"] and s["planned"]
        assert s["max_h_balance_outside_ports"] <= 0.0
    else:
        assert not s["reached"] and not s["wholly_in_port"]
        assert s["planner_state"].startswith("invalid_goal") and "unbalanced" in s["planner_state"]
