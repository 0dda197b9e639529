"""Obstacle culling (constraints/collision.py) never changes the command.

Fields: a few obstacles near the robot (their rows bind often, the goal pulls towards them) and
obstacles right at and just beyond each circle's culling radius, the distance where
eta_o (dist^2 - d^2) = 2 dist s_i with s_i = CircleCollision.circle_speed_bound.

Culling is a property of the QP, so daqp (exact active set) must agree on every field. OSQP
agrees wherever it converges, but on some of the unculled problems (100+ rows) it stops at
max_iter ('solved inaccurate', about 1e-6 off, or a failure): those fields are counted, not
compared.
"""
import numpy as np
import pytest

from mirrax_control.bench import fields
from mirrax_control.constraints.collision import CircleCollision
from mirrax_control.controller import Controller
from mirrax_control.model import load_model
from mirrax_control.params import load_params

FIELDS = 150
FACTORS = (1.0 - 1e-9, 1.0 + 1e-9, 1.0 + 1e-6, 1.0 + 1e-3, 1.01, 1.1)  # x the culling radius


def culling_radius(speed: np.ndarray, eta: float, d: np.ndarray) -> np.ndarray:
    """The root of eta (r^2 - d^2) = 2 r s."""
    a = speed / eta
    return a + np.sqrt(a * a + d * d)


def random_fields(model, params, count, seed=7):
    rng = np.random.default_rng(seed)
    collision = CircleCollision(model, params)
    for _ in range(count):
        state = fields.random_state(model, params, rng)
        near = fields.obstacle_field(model, params, state, 4, rng)
        speed = collision.circle_speed_bound(state)
        circle = rng.integers(len(speed), size=len(FACTORS))
        radius = rng.uniform(*fields.RADIUS, len(FACTORS))
        d = model.circle_radius[circle] + radius + params.collision_margin
        reach = culling_radius(speed[circle], params.eta_collision, d) * np.array(FACTORS)
        angle = rng.uniform(-np.pi, np.pi, len(FACTORS))
        edge = np.stack([state.circles[circle, 0] + reach * np.cos(angle),
                         state.circles[circle, 1] + reach * np.sin(angle), radius], axis=-1)
        obstacles = np.concatenate([near, edge])
        keep = fields.clearance(model, params, state, obstacles) > 0.0  # start collision-free
        goal = state.q.copy()
        goal[:2] = near[0, :2] + rng.normal(0.0, 0.2, 2)  # towards a near obstacle
        goal[3:5] = np.clip(goal[3:5] + rng.uniform(-1.0, 1.0, 2), model.joint_lower, model.joint_upper)
        yield state.q, goal, obstacles[keep]


def compare(model, params, count):
    """max |u_cull - u_all| over the fields, the least culled-row count, the fields with an
    active collision row, and the fields where only the unculled solve did not converge."""
    culled = Controller(model, params.replace(cull_obstacles=True))
    full = Controller(model, params.replace(cull_obstacles=False))
    worst, least_culled, active, unsolved = 0.0, np.inf, 0, 0
    for q, goal, obstacles in random_fields(model, params, count):
        a, b = culled.step(q, goal, obstacles), full.step(q, goal, obstacles)
        assert a.status.ok and "inaccurate" not in a.status.solver_status, a.status
        least_culled = min(least_culled, len(b.status.labels) - len(a.status.labels))
        if not b.status.ok or "inaccurate" in b.status.solver_status:
            unsolved += 1
            continue
        worst = max(worst, float(np.max(np.abs(a.u - b.u))))
        active += any(label.startswith("collision") for label in b.status.active)
    return worst, least_culled, active, unsolved


@pytest.mark.parametrize("backend, allowed_unsolved", [("daqp", 0), ("osqp", FIELDS // 10)])
def test_culling_never_changes_the_command(backend, allowed_unsolved):
    model, params = load_model(), load_params().replace(backend=backend)
    worst, least_culled, active, unsolved = compare(model, params, FIELDS)
    assert least_culled > 0          # every field had rows to cull
    assert active > FIELDS // 10     # and obstacles that mattered
    assert unsolved <= allowed_unsolved
    assert worst <= 1e-7


def test_comparison_detects_a_too_small_speed_bound(monkeypatch):
    """The comparison above can fail: culling with a bound 20 times too small changes u."""
    bound = CircleCollision.circle_speed_bound
    monkeypatch.setattr(CircleCollision, "circle_speed_bound", lambda self, state: bound(self, state) / 20)
    worst, _, _, _ = compare(load_model(), load_params().replace(backend="daqp"), 30)
    assert worst > 1e-4


@pytest.mark.parametrize("factor, kept", [(1.0 - 1e-9, True), (1.0 + 1e-9, False)])
def test_culling_radius_matches_collision_rows(factor, kept):
    """culling_radius above is the boundary CircleCollision uses (one circle, one obstacle)."""
    model, params = load_model(), load_params()
    state = fields.random_state(model, params, np.random.default_rng(3))
    collision = CircleCollision(model, params)
    speed = collision.circle_speed_bound(state)
    d = model.circle_radius + 0.1 + params.collision_margin
    reach = culling_radius(speed, params.eta_collision, d) * factor
    far = np.argmax(np.linalg.norm(state.circles - state.q[:2], axis=1))  # a leg tip
    direction = (state.circles[far] - state.q[:2]) / np.linalg.norm(state.circles[far] - state.q[:2])
    obstacle = np.array([[*(state.circles[far] + reach[far] * direction), 0.1]])
    labels = collision.rows(state, obstacle).labels
    assert (f"collision:c{far}-o0" in labels) == kept
