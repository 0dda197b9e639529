"""The passage through a port: the states from a stand-off in the room to a goal straight in the
tube (ingress; egress is the same states reversed), each motion between them certified by the
planner's relaxed validity check.

Why not sampled: in the tube the robot has 5 mm of play each side, its yaw and legs a few
thousandths of a radian, a region of no volume to a sampler. The passage's shape follows from
the support rule (port_support.py) and the balance models: outside a port the front leg cannot
be straight to the base (the polygon forbids phi2 in about (-117, -62) deg at phi1 = 0), so it
enters along the port axis with the base yawed, and the robot straightens only once the tube
holds that leg. In the port's frame (s along the axis, l across), with the front leg joint on the
axis:
  1. stand-off: front joint at STANDOFF, base yawed by the heading, the rear leg at phi1, phi2 =
     -90 deg - heading (the front leg along the axis);
  2. entry: the same, driven along the axis until the front joint is at JOINT_DEPTH (its outer
     wheel 0.28 m deep: held);
  3. the base turned into line about the front joint (phi2 -> -90 deg) in TURN_STEP steps (the
     straight interpolation between steps keeps the joint within 0.2 mm of it);
  4. held: in line; then the rear leg folded in place (phi1 -> 90 deg);
  5. driven straight in to the goal.
The heading and phi1 are the first of CANDIDATES whose every motion is valid: a small search
over what the room and the balance model allow. The goal must be straight (within STRAIGHT) on a port's axis
with the front leg towards the tube's end, the base centre inside the tube.
"""
from __future__ import annotations

import math

import numpy as np

from mirrax_control.controller import wrap_angle
from mirrax_control.planning.validity import ValidityChecker
from mirrax_control.world.ports import port_coordinates

# (heading, phi1) of the stand-off and the turn, in the order tried (deg): the support line takes
# the first; the polygon's balanced set around the U shape reaches phi2 >= -35 deg at phi1 <= 20
# only (with the planning margin), so it takes the third, the others are for tighter rooms
CANDIDATES = tuple((math.radians(h), math.radians(p)) for h, p in
                   ((-35.0, 0.0), (-45.0, 0.0), (-55.0, 10.0), (-60.0, 20.0), (35.0, 0.0), (45.0, 0.0)))
STANDOFF = -0.6        # m: front joint's depth at the stand-off (the leg's wheels outside)
JOINT_DEPTH = -0.12    # m: front joint's depth while the base turns (outer wheel 0.28 m in)
TURN_STEP = math.radians(5.0)
STRAIGHT = 0.05        # rad: a goal's yaw to the port axis and its legs from the straight line


def port_of(check: ValidityChecker, q: np.ndarray) -> int | None:
    """The port whose tube q (5,) lies straight in, front leg inwards; None if none."""
    ports = check.ports.ports
    if not len(ports):
        return None
    s, lat = port_coordinates(ports, q[None, :2])
    half = math.pi / 2.0
    straight = abs(q[3] - half) <= STRAIGHT and abs(q[4] + half) <= STRAIGHT
    for k, port in enumerate(ports):
        if (straight and 0.0 < s[k, 0] < port[4] and abs(lat[k, 0]) < port[3] / 2.0
                and abs(wrap_angle(float(q[2] - port[2]))) <= STRAIGHT):
            return k
    return None


def on_axis(port: np.ndarray, joint_x: float, joint_s: float, heading: float, phi1: float,
            phi2: float) -> np.ndarray:
    """q with the base's point at joint_x along x_b (the front leg joint; 0: the base centre) on
    the port's axis at depth joint_s, the base yawed by `heading` against the axis."""
    s, lat = joint_s - joint_x * math.cos(heading), -joint_x * math.sin(heading)
    x0, y0, psi = port[:3]
    c, sn = math.cos(psi), math.sin(psi)
    return np.array([x0 + c * s - sn * lat, y0 + sn * s + c * lat, wrap_angle(psi + heading), phi1, phi2])


def states(check: ValidityChecker, k: int, goal: np.ndarray, heading: float, phi1: float) -> np.ndarray:
    """The passage's states (n, 5) into port k for one heading and rear leg, the goal last."""
    port, jx, half = check.ports.ports[k], float(check.model.joint_x[1]), math.pi / 2.0
    steps = max(1, math.ceil(abs(heading) / TURN_STEP))
    turn = [on_axis(port, jx, JOINT_DEPTH, h, phi1, -half - h) for h in np.linspace(heading, 0.0, steps + 1)]
    held = turn[-1]
    return np.array([on_axis(port, jx, STANDOFF, heading, phi1, -half - heading), *turn,
                     [*held[:3], half, -half], goal])


def way_out(check: ValidityChecker, q: np.ndarray) -> np.ndarray | None:
    """From q (5,) part-way along a passage (an egress replanned there, not straight in a tube):
    q, then the passage's states from the outermost one a valid motion from q reaches, back to
    its stand-off; None if none does."""
    half = math.pi / 2.0
    for k, port in enumerate(check.ports.ports):
        inside = on_axis(port, 0.0, port[4] / 2.0, 0.0, half, -half)  # base centre half-way in
        for heading, phi1 in CANDIDATES:
            path = states(check, k, inside, heading, phi1)[:-1]
            for j in range(len(path)):
                if check.motion_valid(q, path[j]):
                    if check.path_valid(path[:j + 1]):
                        return np.vstack([q, path[j::-1]])
                    break
    return None


def passage(check: ValidityChecker, goal: np.ndarray) -> np.ndarray | None:
    """The valid passage (n, 5) from a stand-off to `goal`, None if goal is not straight in a
    port or no heading gives one."""
    k = port_of(check, goal)
    if k is None:
        return None
    for heading, phi1 in CANDIDATES:
        path = states(check, k, goal, heading, phi1)
        if check.valid(path[0]) and check.path_valid(path):
            return path
    return None
