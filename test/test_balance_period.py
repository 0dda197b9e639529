"""Balance over one control period (constraints/balance_period.py): with the legs turning at
constant rates for dt, h_b at the next sample is at most (1 - eta_b dt) of its value now, so a
robot that slides along h_b = 0 never crosses it at a sample. References: h_b built by hand
from the parameter file (core_helpers), not the code under test."""
from __future__ import annotations

import numpy as np
import pytest
from core_helpers import MODEL, PARAMS, com, hull_margins, q_of, random_q, wheel_centres

from mirrax_control import kinematics as kin
from mirrax_control.constraints import build_families
from mirrax_control.controller import Controller

MODELS = ("support_line", "support_polygon")
NO_OBSTACLES = np.zeros((0, 3))
# The symmetric fold where h_b = 0 under both models (test_balance.py: cos(phi) = d_b / 0.04437).
FOLD = np.degrees(np.arccos(0.035 / ((2 * 0.3 * 0.23 + 2 * 1.15 * (0.1215 + 0.4005)) / 8.07 - 0.1215)))


def hand_h(model_name: str, q: np.ndarray) -> float:
    """h_b by hand: the support wheel's h (README rule), or the largest hull-facet margin."""
    phi = q[3:5]
    if model_name == "support_line":  # the wheel nearest x_b, on the CoM's side (ties: smaller h)
        y, c_y = wheel_centres(phi)[:, 1], com(phi)[1]
        side = 1.0 if c_y >= 0.0 else -1.0
        return min(PARAMS.balance_margin - side * (c_y - yi) for yi in y if abs(yi) - np.abs(y).min() <= 1e-9)
    return float(hull_margins(wheel_centres(phi), com(phi), PARAMS.balance_margin).max())


@pytest.mark.parametrize("model_name", MODELS)
def test_every_leg_rate_the_rows_allow_keeps_balance_at_the_next_sample(model_name: str) -> None:
    # Balanced states near the boundary, random leg rates within u_lim cut back onto the balance
    # rows (the largest fraction of them that satisfies every row): the exact h_b after dt at
    # those rates must be <= (1 - eta_b dt) h_b now. The linear rows of Eq. (20) alone let it
    # exceed that by up to ~4e-5 m per step (the curvature of h_b over 0.04 rad of leg motion).
    params = PARAMS.replace(balance_model=model_name)
    (balance,) = [f for f in build_families(MODEL, params) if f.name == "balance"]
    rng = np.random.default_rng(71)
    shrink = 1.0 - params.eta_balance * params.dt
    checked = cut = 0
    worst = -np.inf
    while checked < 300:
        q = random_q(rng)
        h = hand_h(model_name, q)
        if not -0.01 <= h <= 0.0:
            continue
        rows = balance.rows(kin.evaluate(MODEL, q), NO_OBSTACLES)
        v = np.r_[0.0, 0.0, 0.0, rng.uniform(-1.0, 1.0, 2) * params.u_lim[4:]]
        gv = rows.g @ np.r_[v, np.abs(v[3:5])]  # on x = (v, t), t = |phi_dot|: scaled with v
        scale = min([1.0, *(ub / a for a, ub in zip(gv, rows.upper) if a > ub)])
        cut += scale < 1.0
        worst = max(worst, hand_h(model_name, q + params.dt * scale * v) - shrink * h)
        checked += 1
    assert cut > 75  # the rows did bind in many of these
    assert worst <= 1e-12, f"h_b after one period exceeds (1 - eta_b dt) h_b by {worst:.3g} m"


def test_sliding_along_the_polygon_boundary_never_crosses_it() -> None:
    # The legs at the symmetric fold limit (h_b = 0), a set-point further round both legs: the
    # robot slides along h_b = 0 (the polygon's inner edge W3-W2) for 15 s. Every sample must
    # keep h_b <= 0 (Eq. 19); with the rows of Eq. (20) alone it settled at +5.0e-5 m.
    params = PARAMS.replace(balance_model="support_polygon")
    controller = Controller(MODEL, params)
    q, goal = q_of(FOLD, -FOLD), q_of(120.0, -40.0)
    worst = -np.inf
    for _ in range(300):
        r = controller.step(q, goal)
        assert r.status.ok, r.status.reason
        q = q + params.dt * r.q_dot
        worst = max(worst, hand_h("support_polygon", q))
    assert worst <= 1e-12, f"h_b reached {worst:.3g} m"
    assert np.degrees(q[3]) > FOLD + 5.0 and np.degrees(q[4]) > -FOLD + 5.0  # it did slide


@pytest.mark.parametrize("model_name", MODELS)
def test_held_balance_rows_are_the_rows_at_the_average_rate_of_the_hold(model_name: str) -> None:
    # constraints/held.py over ROS: the legs stop after dt, so over the longest hold the average
    # leg rate is dt / (dt + hold) phi_dot and the base's (dt v_b + hold (A_b^+ A_w v)_b) / (dt +
    # hold). Each held balance row at x = (v, |phi_dot|) must be the balance row at that average
    # rate, x_avg = (w, |w_phi|): J_b w + 1/2 k |w_phi| (the period's term with the average rate).
    params = PARAMS.replace(balance_model=model_name)
    hold = 0.2
    c = params.dt / (params.dt + hold)
    rng = np.random.default_rng(72)
    controller = Controller(MODEL, params, hold=hold)
    checked = 0
    for _ in range(40):
        q = random_q(rng)
        state, qp = controller.assemble(q, q)
        labels = list(qp.labels)
        own = [k for k, name in enumerate(labels) if name.startswith("balance")]
        held = [k for k, name in enumerate(labels) if name.startswith("held:balance")]
        assert len(own) == len(held) > 0 and [labels[k] for k in held] == ["held:" + labels[k] for k in own]
        wheels = state.a[:4]
        for v in rng.uniform(-1.0, 1.0, (5, 5)):
            w = c * v
            w[:3] += (1.0 - c) * np.linalg.lstsq(wheels[:, :3], wheels @ v, rcond=None)[0]
            at_average = qp.g[own] @ np.r_[w, np.abs(w[3:5])]
            np.testing.assert_allclose(qp.g[held] @ np.r_[v, np.abs(v[3:5])], at_average, atol=1e-12)
            np.testing.assert_array_equal(qp.upper[held], qp.upper[own])
            checked += 1
    assert checked == 200


def test_the_auxiliary_rows_are_at_their_bound_but_never_reported_active() -> None:
    # t_j = |phi_j_dot| at every optimum (balance_period.aux_cost): a leg-speed row of each leg
    # is at its bound, but /diagnostics' `active` names the paper's constraints only.
    params = PARAMS.replace(balance_model="support_polygon")
    r = Controller(MODEL, params).step(q_of(FOLD, -FOLD), q_of(120.0, -40.0))
    assert r.status.ok and abs(r.q_dot[3]) > 0.01 and abs(r.q_dot[4]) > 0.01
    at_bound = [name for name, slack in zip(r.status.labels, r.status.slack) if slack <= r.status.tolerance]
    assert {"leg_speed:phi1+", "leg_speed:phi1-"} & set(at_bound) and {"leg_speed:phi2+", "leg_speed:phi2-"} & set(at_bound)
    assert any(name.startswith("balance") for name in r.status.active)
    assert not any(name.startswith("leg_speed") for name in r.status.active)
