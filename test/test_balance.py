"""Static balance (Sec. IV-A.5): hand-derived values of both models, the support polygon's hull,
and the closed-loop fold of Fig. 7-8, which must stop where h_b reaches 0."""
from __future__ import annotations

import numpy as np
import pytest
from core_helpers import MODEL, PARAMS, com, hull_margins, q_of, random_q, wheel_centres

from mirrax_control import kinematics as kin
from mirrax_control.constraints import balance_value
from mirrax_control.constraints.balance_line import support_line
from mirrax_control.constraints.balance_polygon import edge_margins, hull
from mirrax_control.controller import Controller, configuration_error
from mirrax_control.params import ControllerParams

MODELS = ("support_line", "support_polygon")
D_B = 0.035
# robot-model.md: total mass 8.07 kg, y moment at phi = 0 of 2 * 0.3 * 0.23 + 2 * 1.15 * 0.522,
# so y_com(0) = 0.16587 m, 0.04437 m past the inner wheels' line at y = 0.1215 m.
Y_COM0 = (2 * 0.3 * 0.23 + 2 * 1.15 * (0.1215 + 0.4005)) / 8.07
Y_INNER0 = 0.1215
# Symmetric fold phi1 = -phi2 = phi: every y scales with cos(phi), so h_b = 0 at
# cos(phi) = d_b / (y_com(0) - y_inner(0)), about 37.9 deg.
FOLD_LIMIT = np.arccos(D_B / (Y_COM0 - Y_INNER0))


def cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def h_b(q: np.ndarray, model_name: str, margin: float = D_B) -> float:
    params = PARAMS.replace(balance_model=model_name, balance_margin=margin)
    return balance_value(MODEL, params, kin.evaluate(MODEL, q))


@pytest.mark.parametrize("model_name", MODELS)
def test_default_is_balanced_and_straight_line_is_not(model_name: str) -> None:
    # At q = 0 both models give d_b - (y_com - y_inner): the inner edge W2-W3 is the nearest.
    assert h_b(np.zeros(5), model_name) == pytest.approx(D_B - (Y_COM0 - Y_INNER0), abs=1e-12)
    assert h_b(np.zeros(5), model_name) < 0
    # All wheels and the CoM on the x_b axis: distance 0, h_b = d_b > 0.
    assert h_b(q_of(90.0, -90.0), model_name) == pytest.approx(D_B, abs=1e-9)
    # Even with no margin, the straight line is not strictly balanced (a degenerate polygon).
    assert h_b(q_of(90.0, -90.0), model_name, margin=0.0) > -1e-12


@pytest.mark.parametrize("model_name", MODELS)
def test_symmetric_fold_limit_by_hand(model_name: str) -> None:
    for phi in np.radians([10.0, 25.0, 37.0, 39.0, 60.0]):
        expected = D_B - (Y_COM0 - Y_INNER0) * np.cos(phi)
        assert h_b(np.array([0, 0, 0, phi, -phi]), model_name) == pytest.approx(expected, abs=1e-12)
    assert h_b(np.array([0, 0, 0, FOLD_LIMIT, -FOLD_LIMIT]), model_name) == pytest.approx(0.0, abs=1e-12)


def test_fig4_example_uses_wheel_2() -> None:
    # phi1 = 120, phi2 = -140 deg (the paper's Q4 example): both legs towards -y_b, W2 nearest
    # the base link, the support polygon below it: h_b = d_b + (y_com - y_W2) < 0.
    q = q_of(120.0, -140.0)
    h, _, wheels = support_line(kin.evaluate(MODEL, q), D_B)
    assert wheels[0] == 1
    y_w2 = 0.1215 * np.cos(np.radians(120.0))
    y_com = com(q[3:5])[1]
    assert y_com < y_w2 < 0
    assert h[0] == pytest.approx(D_B + (y_com - y_w2), abs=1e-12)
    assert h[0] < 0


def test_support_line_rule_in_every_quadrant() -> None:
    # The line through the wheel nearest x_b; h_b = d_b - (distance of the CoM from it, positive
    # towards the support polygon, on the side of x_b where the CoM is).
    for phi1, phi2 in [(30, -60), (150, -110), (30, -130), (140, -50), (100, -170), (5, -95)]:
        q = q_of(phi1, phi2)
        p, c = wheel_centres(q[3:5]), com(q[3:5])
        nearest = int(np.argmin(np.abs(p[:, 1])))
        side = 1.0 if c[1] >= 0 else -1.0
        h, _, wheels = support_line(kin.evaluate(MODEL, q), D_B)
        assert wheels[0] == nearest, (phi1, phi2)
        assert h[0] == pytest.approx(D_B - side * (c[1] - p[nearest, 1]), abs=1e-12), (phi1, phi2)


def test_support_line_is_continuous_where_the_com_crosses_x_b() -> None:
    # One leg up, one down: the CoM crosses y_b = 0 where |cos phi1| = |cos phi2|.
    values = [h_b(q_of(60.0, phi2), "support_line") for phi2 in np.linspace(-115.0, -125.0, 2001)]
    assert np.max(np.abs(np.diff(values))) < 1e-4


def test_hull_of_constructed_points() -> None:
    square_with_inner = np.array([[0.0, 0.0], [1.0, 0.0], [0.3, 0.3], [0.0, 1.0]])
    assert sorted(hull(square_with_inner)) == [0, 1, 3]
    # Counter-clockwise: positive signed area.
    v = square_with_inner[hull(square_with_inner)]
    area = 0.5 * np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
    assert area == pytest.approx(0.5)
    # A point on an edge is not a vertex; a convex quadrilateral keeps all four.
    assert sorted(hull(np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 0.0], [1.0, 1.0]]))) == [0, 1, 3]
    assert sorted(hull(np.array([[0.0, 0.0], [2.0, 0.1], [2.5, 1.0], [-0.5, 1.2]]))) == [0, 1, 2, 3]


def test_robot_hull_drops_a_wheel_inside_the_other_three() -> None:
    # phi1 = 70 deg, phi2 = -175 deg: leg 2 hangs across the line of leg 1 beyond W2, so W2
    # (between joint 1 and W1) lies inside the triangle W1, W3, W4.
    q = q_of(70.0, -175.0)
    p = wheel_centres(q[3:5])
    tri = p[[0, 2, 3]]
    signs = [cross(tri[(k + 1) % 3] - tri[k], p[1] - tri[k]) for k in range(3)]
    assert all(s > 0 for s in signs) or all(s < 0 for s in signs)  # W2 strictly inside
    state = kin.evaluate(MODEL, q)
    assert sorted(hull(state.wheels)) == [0, 2, 3]
    h, _, labels = edge_margins(state, D_B)
    assert len(h) == 3 and not any("W2" in label for label in labels)
    np.testing.assert_allclose(np.sort(h), hull_margins(p, com(q[3:5]), D_B), atol=1e-12)


def test_polygon_is_continuous_when_the_hull_changes() -> None:
    # Sweep phi2 so that W2 enters the triangle of the other three: no jump in h_b.
    values, sizes = [], set()
    for phi2 in np.linspace(-110.0, -150.0, 2001):
        q = q_of(70.0, phi2)
        sizes.add(len(hull(kin.evaluate(MODEL, q).wheels)))
        values.append(h_b(q, "support_polygon"))
    assert sizes == {3, 4}
    assert np.max(np.abs(np.diff(values))) < 1e-4


def test_line_allows_what_the_polygon_forbids() -> None:
    # phi1 = 0, phi2 = -90 deg: CoM at (0.0829, 0.0829); W3 and W4 on x_b, so the line model
    # gives d_b - 0.0829 < 0, but the hull edge W2 -> W3 passes 0.026 m from the CoM: > 0.
    q = q_of(0.0, -90.0)
    c = com(q[3:5])
    assert c == pytest.approx([0.6693 / 8.07, 0.6693 / 8.07], abs=1e-9)
    assert h_b(q, "support_line") == pytest.approx(D_B - c[1], abs=1e-12)
    assert h_b(q, "support_line") < 0
    p = wheel_centres(q[3:5])
    edge = p[2] - p[1]
    inside = cross(edge, c - p[1]) / np.linalg.norm(edge)
    assert inside == pytest.approx(0.0264, abs=1e-4)
    assert h_b(q, "support_polygon") == pytest.approx(D_B - inside, abs=1e-12)
    assert h_b(q, "support_polygon") > 0


def fold(model_name: str, goal: np.ndarray, enable_balance: bool = True,
         steps: int = 400) -> tuple[np.ndarray, list[float]]:
    """Integrate q += dt q_dot from q = 0; h_b of the model at every sample."""
    params = PARAMS.replace(balance_model=model_name, enable_balance=enable_balance)
    ctrl = Controller(MODEL, params)
    q = np.zeros(5)
    hs = []
    for _ in range(steps):
        result = ctrl.step(q, goal)
        assert result.status.ok, result.status.reason
        q = q + params.dt * result.q_dot
        hs.append(balance_value(MODEL, params, kin.evaluate(MODEL, q)))
    return q, hs


@pytest.mark.parametrize("model_name", MODELS)
@pytest.mark.parametrize("x_goal", [0.0, 0.5])
def test_fold_stops_at_the_balance_limit(model_name: str, x_goal: float) -> None:
    goal = q_of(85.0, -85.0, x=x_goal)
    q, hs = fold(model_name, goal)
    assert max(hs) <= 1e-4
    assert hs[-1] == pytest.approx(0.0, abs=1e-4)
    # Held short of the set-point near the hand-derived 37.9 deg, both legs.
    assert abs(q[3]) == pytest.approx(FOLD_LIMIT, abs=np.radians(1.0))
    assert abs(q[4]) == pytest.approx(FOLD_LIMIT, abs=np.radians(1.0))
    assert q[0] == pytest.approx(x_goal, abs=1e-3)


@pytest.mark.parametrize("model_name", MODELS)
def test_fold_without_balance_reaches_the_set_point(model_name: str) -> None:
    q, hs = fold(model_name, q_of(85.0, -85.0, x=0.5), enable_balance=False)
    np.testing.assert_allclose(q, q_of(85.0, -85.0, x=0.5), atol=1e-3)
    assert hs[-1] > 0  # and it is then unbalanced


def random_balanced(rng: np.random.Generator, params: ControllerParams, below: float = 0.0) -> np.ndarray:
    while True:
        q = random_q(rng, margin=0.02)
        if balance_value(MODEL, params, kin.evaluate(MODEL, q)) <= below:
            return q


@pytest.mark.parametrize("model_name", MODELS)
def test_balanced_robot_at_its_set_point_stays_still(model_name: str) -> None:
    # Every h <= 0 and q~ = 0: the command must be zero (no row may drive a robot at rest),
    # also near a change of the support wheel (e.g. 86.8 / -52.6 deg, W1 near W2 on one leg).
    params = PARAMS.replace(balance_model=model_name)
    ctrl = Controller(MODEL, params)
    rng = np.random.default_rng(61)
    qs = [random_balanced(rng, params) for _ in range(300)]
    qs += [q_of(86.8, -52.6), q_of(44.21, -40.65), q_of(140.0, -135.4), q_of(108.5, -74.8)]
    for q in qs:
        if balance_value(MODEL, params, kin.evaluate(MODEL, q)) > 0:
            continue
        r = ctrl.step(q, q)
        assert r.status.ok, r.status.reason
        assert np.max(np.abs(r.q_dot)) < 1e-6, np.degrees(q[3:])


@pytest.mark.parametrize("model_name", MODELS)
def test_balance_holds_at_every_sample_from_random_starts(model_name: str) -> None:
    # Discrete time (20 Hz, Euler): from balanced starts towards random set-points, h_b never
    # rises above 0 at a sample, through support-wheel and hull changes.
    params = PARAMS.replace(balance_model=model_name)
    ctrl = Controller(MODEL, params)
    # Safe is not enough (u = 0 always is): no step may fail, and every case must get closer.
    rng = np.random.default_rng(62)
    failed, closer = 0, 0
    for _ in range(25):
        q = random_balanced(rng, params, below=-1e-3)
        goal = q + rng.normal(scale=[0.3, 0.3, 0.3, 1.5, 1.5])
        start = np.linalg.norm(configuration_error(q, goal))
        for _ in range(80):
            r = ctrl.step(q, goal)
            failed += not r.status.ok
            q = q + params.dt * r.q_dot
            assert balance_value(MODEL, params, kin.evaluate(MODEL, q)) <= 1e-4
        closer += np.linalg.norm(configuration_error(q, goal)) < start - 1e-3
    assert failed == 0
    assert closer == 25


def test_the_other_sides_candidate_row_binds() -> None:
    # Back leg up, front leg down: phi1 = 74 deg, phi2 = -109 deg, a = cos(phi1), b = -cos(phi2).
    # robot-model.md: y_com = k (cos phi1 + cos phi2), k = (0.3 * 0.23 + 1.15 * 0.522) / 8.07; the
    # inner wheels at y = 0.1215 cos(phi). W2 (|y| = 0.1215 a) is nearest, the CoM (k (a - b) < 0)
    # on W3's side: h_W2 = d_b + (y_com - y_W2) = d_b - k b - (0.1215 - k) a (Eq. 19, alpha = +1).
    # W3 is within one step of taking over (0.1215 (b - a) = 6 mm), across x_b: its row (side
    # flipped) is h_W3 = d_b - (y_com - y_W3) = d_b + k (b - a) - 0.1215 b, kept as
    # dh_W3/dt <= -eta_b min(h_W3, 0). Folding leg 1 towards 90 deg raises h_W3 (0.080 per rad)
    # faster than h_W2 (0.037 per rad): the W3 row, not the support wheel's, limits the fold.
    # Over the period (constraints/balance_period.py) the row gains 1/2 sum_j k_j |phi_j_dot|,
    # k_j = |d^2 h_W3 / d phi_j^2|max dt u_lim: k dt 0.8 for leg 1, (0.1215 - k) dt 0.8 for leg 2;
    # at the answer phi1_dot > 0 and phi2_dot < 0 (below), so the (+, -) piece is the one that binds.
    phi1, phi2 = np.radians(74.0), np.radians(-109.0)
    k, inner, eta_b = (0.3 * 0.23 + 1.15 * (0.1215 + 0.4005)) / 8.07, 0.1215, 1.0
    a, b = np.cos(phi1), -np.cos(phi2)
    h_w2 = D_B - k * b - (inner - k) * a
    h_w3 = D_B + k * (b - a) - inner * b
    assert h_w2 == pytest.approx(-0.00263, abs=1e-5) and h_w3 == pytest.approx(-0.00042, abs=1e-5)
    grad_w2 = np.array([(inner - k) * np.sin(phi1), -k * np.sin(phi2)])  # d/d(phi1, phi2)
    grad_w3 = np.array([k * np.sin(phi1), (k - inner) * np.sin(phi2)])
    # The goal: phi1 0.02 rad further, the rest in place; unconstrained, phi_dot = (eta 0.02, 0).
    q, goal = q_of(74.0, -109.0), q_of(74.0 + np.degrees(0.02), -109.0)
    free = np.array([PARAMS.eta * 0.02, 0.0])

    def project(g: np.ndarray, bound: float) -> np.ndarray:  # min |x - free|^2 s.t. g x <= bound
        return free - max(0.0, g @ free - bound) / (g @ g) * g

    reach = PARAMS.dt * 0.8
    piece = grad_w3 + 0.5 * np.array([k * reach, -(inner - k) * reach])
    expected = project(piece, -eta_b * h_w3)
    assert expected[0] > 0.0 > expected[1]
    assert grad_w2 @ expected < -eta_b * h_w2 - 1e-3  # the support wheel's row is slack there
    w2_only = project(grad_w2, -eta_b * h_w2)          # what dropping the W3 row would command
    assert w2_only[0] > expected[0] + 0.1
    params = PARAMS.replace(balance_model="support_line", eta_balance=eta_b, damping=0.0)
    r = Controller(MODEL, params).step(q, goal)
    assert r.status.ok, r.status.reason
    assert "balance:support_line:W3" in r.status.active
    np.testing.assert_allclose(r.q_dot[3:5], expected, atol=1e-6)
    np.testing.assert_allclose(r.q_dot[:3], 0.0, atol=1e-6)
