"""Access ports (world/ports.py, constraints/port_support.py): the port's walls by hand, the
relaxation R(q) against a scalar re-derivation of its rule and by hand, its gradient against
finite differences across the entrance and along the tube, the relaxed balance rows of both
models against finite differences of h_b - R, the switch, and a short closed-loop exit in which
the tube's support ends before the legs can unfold: the robot must stop, held."""
from __future__ import annotations

import math

import numpy as np
import pytest
from core_helpers import MODEL, PARAMS, central_diff

from mirrax_control import kinematics as kin
from mirrax_control.config import ConfigError
from mirrax_control.constraints import balance_value, build_families
from mirrax_control.constraints.port_support import PortSupport, port_occupancy
from mirrax_control.sim import Scenario, Setpoint, parse_scenario, simulate, summarize
from mirrax_control.world.ports import parse_ports, port_walls

R_W = 0.0615                      # wheel radius: the default hold depth s0
ELL = 0.123                       # the default ramp, a wheel diameter
R_MAX = PARAMS.port_relaxation
OUTER = 0.216 + 0.4005            # base centre to an outer wheel in the straight line (m)
INNER = 0.216 + 0.1215            # ... to an inner wheel
PORT = np.array([0.4, -0.3, 0.7, 0.15, 1.5, 1.0])  # at an angle, default width and depth


def on_axis(port: np.ndarray, s: float, lat: float = 0.0, heading: float = 0.0,
            phi1: float = 90.0, phi2: float = -90.0) -> np.ndarray:
    """q with the base centre at depth s, lateral lat in the port, yaw = port yaw + heading."""
    c, sn = math.cos(port[2]), math.sin(port[2])
    return np.array([port[0] + c * s - sn * lat, port[1] + sn * s + c * lat, port[2] + heading,
                     math.radians(phi1), math.radians(phi2)])


def reference_hold(q: np.ndarray, port: np.ndarray) -> float:
    """U(q) from the rule in words: each wheel's depth s and offset l in the port, S = 3u^2 - 2u^3
    of (s - s0)/ell, of (D - s - s0)/ell and of (w/2 + ell - |l|)/ell; U = 1 - prod(1 - H)."""
    def smooth(u: float) -> float:
        u = min(max(u, 0.0), 1.0)
        return u * u * (3 - 2 * u)

    x, y, theta, phi1, phi2 = q
    free = 1.0
    for joint_x, dist, phi in ((-0.216, 0.4005, phi1), (-0.216, 0.1215, phi1),
                               (0.216, 0.1215, phi2), (0.216, 0.4005, phi2)):
        bx, by = joint_x - dist * math.sin(phi), dist * math.cos(phi)   # d(phi) = (-sin, cos)
        wx = x + math.cos(theta) * bx - math.sin(theta) * by
        wy = y + math.sin(theta) * bx + math.cos(theta) * by
        dx, dy = wx - port[0], wy - port[1]
        s = dx * math.cos(port[2]) + dy * math.sin(port[2])
        lat = -dx * math.sin(port[2]) + dy * math.cos(port[2])
        held = (smooth((s - R_W) / ELL) * smooth((port[4] - s - R_W) / ELL)
                * smooth((port[3] / 2 + ELL - abs(lat)) / ELL))
        free *= 1.0 - held
    return 1.0 - free


def support(enabled: bool = True, ports: np.ndarray = PORT[None]) -> PortSupport:
    return PortSupport(PARAMS.replace(enable_port_support=enabled), ports)


def test_port_walls_by_hand() -> None:
    # A port at (1, 2) pointing along +y (yaw 90 deg), 0.2 wide, 1.0 deep, the wall 0.5 each side.
    walls = port_walls(np.array([[1.0, 2.0, math.pi / 2, 0.2, 1.0, 0.5]]))
    expected = [[0.9, 2.0, 0.9, 3.0, 0.0], [1.1, 2.0, 1.1, 3.0, 0.0],   # tube sides (l = +-0.1)
                [0.9, 2.0, 0.5, 2.0, 0.0], [1.1, 2.0, 1.5, 2.0, 0.0]]   # facility wall halves
    np.testing.assert_allclose(walls, expected, atol=1e-12)


def test_parse_ports_defaults_degrees_and_errors() -> None:
    ports = parse_ports([{"x": 1, "y": 2, "yaw": 90}], angle_scale=math.pi / 180)
    np.testing.assert_allclose(ports, [[1, 2, math.pi / 2, 0.15, 1.5, 1.0]])
    with pytest.raises(ConfigError, match=r"ports\[0\].width"):
        parse_ports([{"x": 0, "y": 0, "yaw": 0, "width": -0.1}])
    with pytest.raises(ConfigError, match=r"ports\[1\]"):
        parse_ports([{"x": 0, "y": 0, "yaw": 0}, {"x": 0, "y": 0}])
    with pytest.raises(ConfigError, match="wall_half_length"):
        parse_ports([{"x": 0, "y": 0, "yaw": 0, "width": 0.3, "wall_half_length": 0.1}])


def test_scenario_ports_bring_their_walls() -> None:
    s = parse_scenario({"start": [0, 0, 0, 0, 0], "setpoints": [{"q": [0, 0, 0, 0, 0]}],
                        "duration": 1.0, "angles": "degrees",
                        "walls": [{"x1": 5, "y1": 5, "x2": 6, "y2": 5}],
                        "ports": [{"x": 0, "y": 1, "yaw": 90, "width": 0.2}]})
    assert s.ports.shape == (1, 6) and s.ports[0, 2] == pytest.approx(math.pi / 2)
    assert len(s.all_walls) == 1 + 4 and np.array_equal(s.all_walls[0], s.walls[0])


def test_relaxation_by_hand() -> None:
    # Straight line, the outer front wheel half a ramp past the hold depth and every other wheel
    # outside: H = S(1/2) = 1/2, so R = R_max / 2.
    q = on_axis(PORT, R_W + ELL / 2 - OUTER, phi1=90, phi2=-90)
    assert support().relaxation(kin.evaluate(MODEL, q))[0] == pytest.approx(R_MAX / 2, abs=1e-12)
    # Deep inside: fully held; far out in the room: not at all; and the switch.
    deep = kin.evaluate(MODEL, on_axis(PORT, 0.75))
    assert support().relaxation(deep)[0] == pytest.approx(R_MAX, abs=1e-12)
    assert support(enabled=False).relaxation(deep)[0] == 0.0
    assert support().relaxation(kin.evaluate(MODEL, on_axis(PORT, -1.5, phi1=0, phi2=0)))[0] == 0.0
    # Two wheels half held: U = 1 - (1/2)^2.
    two = PORT.copy()
    two[4] = 2 * R_W + ELL + OUTER - INNER  # a tube where both front wheels are half held
    q = on_axis(two, R_W + ELL / 2 - INNER)
    assert support(ports=two[None]).held(kin.evaluate(MODEL, q))[0] == pytest.approx(0.75, abs=1e-9)


@pytest.mark.parametrize("lat, heading, phi", [(0.0, 0.0, (90.0, -90.0)), (0.003, 0.004, (88.0, -91.0)),
                                               (0.0, -0.6, (0.0, -55.0)), (0.1, 0.3, (20.0, -80.0))])
def test_relaxation_and_gradient_across_the_entrance_and_along_the_tube(lat, heading, phi) -> None:
    sup = support()
    worst = 0.0
    for s in np.linspace(-1.2, 2.4, 73):  # from the room, through the mouth, to past the far end
        q = on_axis(PORT, s, lat, heading, *phi)
        value, grad = sup.relaxation(kin.evaluate(MODEL, q))
        assert value == pytest.approx(R_MAX * reference_hold(q, PORT), abs=1e-12)
        fd = central_diff(lambda x: np.array([sup.relaxation(kin.evaluate(MODEL, x))[0]]), q)[0]
        np.testing.assert_allclose(grad, fd, atol=1e-7)
        worst = max(worst, float(np.abs(grad).max()))
    assert worst > 0.1  # the sweep crossed the ramps (the gradient is not trivially zero)


@pytest.mark.parametrize("balance_model", ["support_line", "support_polygon"])
def test_relaxed_balance_rows_carry_the_gradient(balance_model: str) -> None:
    params = PARAMS.replace(balance_model=balance_model)
    sup = PortSupport(params, PORT[None])
    family = next(f for f in build_families(MODEL, params, sup) if f.name == "balance")
    plain = next(f for f in build_families(MODEL, params) if f.name == "balance")
    base_columns = 0.0
    for s in (-0.55, -0.45, -0.40, 0.2):  # outer front wheel ramping in, and fully in
        q = on_axis(PORT, s, 0.002, 0.01, 20.0, -80.0)
        rows = family.rows(kin.evaluate(MODEL, q), np.zeros((0, 3)))
        unrelaxed = plain.rows(kin.evaluate(MODEL, q), np.zeros((0, 3)))
        r, dr = sup.relaxation(kin.evaluate(MODEL, q))
        np.testing.assert_allclose(rows.h, unrelaxed.h - r, atol=1e-12)
        np.testing.assert_allclose(rows.upper[0], -params.eta_balance * (unrelaxed.h[0] - r), atol=1e-12)
        np.testing.assert_allclose(rows.g[:, :5], unrelaxed.g[:, :5] - dr[None], atol=1e-12)
        np.testing.assert_array_equal(rows.g[:, 5:], unrelaxed.g[:, 5:])  # 1/2 k on t: not relaxed
        # The binding row is h_b - R itself: its coefficients on q_dot are d(h_b - R)/dq by
        # differences (constraints/balance_period.py: the period's term is on t).
        fd = central_diff(lambda x: np.array(
            [balance_value(MODEL, params, kin.evaluate(MODEL, x)) - sup.relaxation(kin.evaluate(MODEL, x))[0]]), q)[0]
        np.testing.assert_allclose(rows.g[int(np.argmax(rows.h)), :5], fd, atol=1e-6)
        base_columns = max(base_columns, float(np.abs(rows.g[:, :3]).max()))
    assert base_columns > 0.01  # the rows gained x, y, theta columns where the wheel ramps in


def test_switch_off_leaves_the_rows_unrelaxed() -> None:
    params = PARAMS.replace(enable_port_support=False)
    q = on_axis(PORT, 0.75)
    relaxed = next(f for f in build_families(MODEL, params, PortSupport(params, PORT[None]))
               if f.name == "balance").rows(kin.evaluate(MODEL, q), np.zeros((0, 3)))
    assert relaxed.h[0] == pytest.approx(PARAMS.balance_margin)  # straight line: h_b = d_b > 0


def test_occupancy() -> None:
    inside = port_occupancy(MODEL, kin.evaluate(MODEL, on_axis(PORT, 0.75)), PORT[None])
    assert inside.partly and inside.wholly and inside.depth == pytest.approx(0.75 + OUTER)
    # The rear circle's edge 1 cm past the mouth: partly in, not wholly; no wheel in yet.
    tip = 0.4005 + 0.216 + 0.07
    edge = port_occupancy(MODEL, kin.evaluate(MODEL, on_axis(PORT, 0.01 - tip)), PORT[None])
    assert edge.partly and not edge.wholly and edge.depth < 0.0
    out = port_occupancy(MODEL, kin.evaluate(MODEL, on_axis(PORT, -0.01 - tip)), PORT[None])
    assert not out.partly


def test_leaving_the_support_unbalanced_is_refused() -> None:
    # Polygon model, half-folded (phi1 = 0, phi2 = -90: h_b = +0.009 outside a port), the front
    # leg in the tube, asked to back straight out without unfolding: the leg cannot unfold inside
    # the tube, so the relaxed row must stop the robot while the tube still holds it.
    params = PARAMS.replace(balance_model="support_polygon", backend="daqp")
    joint_s = -0.13  # the inner front wheel just outside, the outer one 0.27 m in: held
    start = on_axis(PORT, joint_s - 0.216, phi1=0.0, phi2=-90.0)
    goal = on_axis(PORT, -1.0, phi1=0.0, phi2=-90.0)
    scenario = Scenario(start=start, setpoints=(Setpoint(goal),), obstacles=np.zeros((0, 3)),
                        duration=12.0, ports=PORT[None])
    assert balance_value(MODEL, params, kin.evaluate(MODEL, start)) > 0.005
    result = simulate(scenario, MODEL, params)
    summary = summarize(result)
    assert summary["solver_failures"] == 0 and not summary["reached"]
    assert summary["max_h_balance"] <= 1e-9                     # h_b - R <= 0 at every sample
    assert np.all(result.h_relaxed <= 1e-9)
    moved = np.hypot(*(result.q[-1, :2] - start[:2]))
    assert moved > 0.1                                          # it did back out, until held
    final = support().held(kin.evaluate(MODEL, result.q[-1]))[0]
    assert 0.0 < final < 1.0 and summary["final_port_depth"] > R_W   # stopped on the ramp
    assert summary["min_clearance"] >= 0.0


def test_scripted_sequence_poses() -> None:
    # sim/port_tasks.py's claims, from the geometry here: at the stand-off and the hand-over the
    # front leg lies along the axis, its joint on it; the stand-off is balanced under both models
    # without any support; straight inside, the robot is 5 mm from each side wall.
    from mirrax_control.sim.port_tasks import JOINT_DEPTH, STANDOFF, waypoints
    from mirrax_control.world.clearance import clearance

    w = waypoints(MODEL, PORT)
    for key, depth in (("standoff", STANDOFF), ("turned", JOINT_DEPTH)):
        x, y, theta, _, phi2 = w[key]
        joint = np.array([x, y]) + 0.216 * np.array([math.cos(theta), math.sin(theta)])
        rel = joint - PORT[:2]
        axis = np.array([math.cos(PORT[2]), math.sin(PORT[2])])
        assert rel @ axis == pytest.approx(depth) and abs(rel @ [-axis[1], axis[0]]) < 1e-12
        leg_angle = theta + phi2 + math.pi / 2  # d(phi) = (-sin phi, cos phi) is at angle phi + 90 deg
        assert math.remainder(leg_angle - PORT[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    state = kin.evaluate(MODEL, w["standoff"])
    for model in ("support_line", "support_polygon"):
        assert balance_value(MODEL, PARAMS.replace(balance_model=model), state) < 0.0
    assert support().relaxation(state)[0] == 0.0
    assert clearance(MODEL, w["inside"], np.zeros((0, 3)), port_walls(PORT[None])) == pytest.approx(0.005)
