"""Static balance with the exact support polygon: the convex hull of the four wheel contacts.

One row per hull edge (a -> b, counter-clockwise, interior on the left):
  h_e = d_b - s_e,  s_e = cross(b - a, c - a) / |b - a|,
the margin minus the CoM c's distance inside that edge, and J_e v <= -eta_b h_e as Eq. (20).
The hull is rebuilt at every q (monotone chain), so a wheel that falls inside the triangle of the
other three drops out; when all wheels are collinear the hull is one segment with both
orientations, and h = d_b + |distance| > 0: unbalanced. Each row is made to hold at the next
sample, over the period's leg motion, on x = (v, t) (balance_period.py). Inside a port every row is
relaxed to h_e - R(q) (port_support.py), and its coefficients gain -dR/dq.
"""
from __future__ import annotations

import numpy as np

from mirrax_control.constraints import Rows, minus_inf
from mirrax_control.constraints.balance_period import PolygonCurvature, over_period
from mirrax_control.constraints.port_support import PortSupport
from mirrax_control.kinematics import KinematicState
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams

_COLLINEAR = 1e-12  # cross products below this (m^2) count as collinear


def _cross(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return x[..., 0] * y[..., 1] - x[..., 1] * y[..., 0]


def hull(points: np.ndarray) -> list[int]:
    """Indices of the convex hull's vertices, counter-clockwise (Andrew's monotone chain)."""
    order = sorted(range(len(points)), key=lambda i: (points[i, 0], points[i, 1]))

    def half(indices: list[int]) -> list[int]:
        chain: list[int] = []
        for i in indices:
            while len(chain) >= 2 and _cross(points[chain[-1]] - points[chain[-2]],
                                             points[i] - points[chain[-2]]) <= _COLLINEAR:
                chain.pop()
            chain.append(i)
        return chain[:-1]

    return half(order) + half(order[::-1])


def edge_margins(state: KinematicState, margin: float) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """h_e of every hull edge (k,), their gradients with respect to phi (k, 2), and labels."""
    h, grad, labels, _ = _edges(state, margin)
    return h, grad, labels


def _edges(state: KinematicState, margin: float
           ) -> tuple[np.ndarray, np.ndarray, list[str], tuple[np.ndarray, np.ndarray]]:
    """edge_margins and the edges' wheel indices (a, b)."""
    p, jp, c, jc = state.wheels, state.wheels_jac, state.com, state.com_jac
    vertices = hull(p)
    a_idx = np.array(vertices)
    b_idx = np.roll(a_idx, -1)
    t, w = p[b_idx] - p[a_idx], c - p[a_idx]            # (k, 2)
    dt, dw = jp[b_idx] - jp[a_idx], jc[None] - jp[a_idx]  # (k, 2, 2): d/dphi
    length = np.linalg.norm(t, axis=1)
    cross = _cross(t, w)
    dist = cross / length
    dcross = dt[:, 0] * w[:, 1, None] + t[:, 0, None] * dw[:, 1] \
        - dt[:, 1] * w[:, 0, None] - t[:, 1, None] * dw[:, 0]
    dlength = np.einsum("ki,kij->kj", t, dt) / length[:, None]
    ddist = dcross / length[:, None] - (cross / length**2)[:, None] * dlength
    labels = [f"balance:edge:W{i + 1}-W{j + 1}" for i, j in zip(a_idx, b_idx)]
    return margin - dist, -ddist, labels, (a_idx, b_idx)


class SupportPolygon:
    name = "balance"

    def __init__(self, model: RobotModel, params: ControllerParams,
                 support: PortSupport | None = None) -> None:
        self._margin, self._eta = params.balance_margin, params.eta_balance
        self._support = support
        self._curvature = PolygonCurvature(model, params)

    def rows(self, state: KinematicState, obstacles: np.ndarray) -> Rows:
        h, grad, labels, (a, b) = _edges(state, self._margin)
        g = np.zeros((len(h), 5))
        g[:, 3:5] = grad
        if self._support is not None:
            h, g = self._support.apply(state, h, g)
        return Rows(over_period(g, self._curvature(state, a, b)), minus_inf(len(h)), -self._eta * h,
                    h, labels)
