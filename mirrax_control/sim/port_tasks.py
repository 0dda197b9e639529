"""Egress and ingress through an access port: scripted set-point sequences, a seeded suite of port
poses, and a command that runs them and prints the table.

    python -m mirrax_control.sim.port_tasks --poses 20 --seed 0 [--kind ingress] [--no-port-support]
                                            [--planner]

The sequences are set-points in the port's frame (s along its axis, into the tube; l across),
handed over by tolerance. They are scripted, not planned. Ingress from the U shape outside:
1. stand off with the front leg along the port axis, its joint 0.6 m from the mouth: the base
   yawed by -YAW (35 deg), phi1 = 0, phi2 = -90 + YAW (balanced under both models: the polygon
   model forbids phi2 in about (-117, -62) deg at phi1 = 0 outside a port, so the front leg cannot be
   straight to the base there);
2. drive along the axis until the front joint is JOINT_DEPTH (0.12 m) outside the mouth: the outer
   front wheel is then 0.28 m in, held by the tube (port_support.py);
3. turn the base into line with the axis about the front joint (phi2 -> -90 deg), held;
4. fold the rear leg and drive in, straight, to the goal.
Egress is the reverse, from the straight line inside the tube to the U shape 1 m out.
With --planner the same starts and final goals are given alone, and the planner finds the way
(planning/port_passage.py, the search in the room): sim/planned.py.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys

import numpy as np

from mirrax_control.model import RobotModel, load_model
from mirrax_control.params import BALANCE_MODELS
from mirrax_control.planning.port_passage import JOINT_DEPTH, STANDOFF, on_axis
from mirrax_control.sim.planned import load_planning, simulate_planned
from mirrax_control.sim.scenario import Scenario, Setpoint, load_setup
from mirrax_control.sim.simulator import simulate
from mirrax_control.sim.summary import summarize
from mirrax_control.solvers import quiet_solver

YAW = math.radians(35.0)   # base yaw against the port axis while only the front leg is in
INSIDE = 0.75              # m, base centre's depth when straight in the tube
OUT = -1.0                 # m, base centre's depth of the unfolded pose in the room
TOLERANCE = 0.01           # m, hand-over of the intermediate set-points
DURATION = 120.0           # s
WIDTHS = (0.15, 0.20)      # m
AT_BOUND = 1e-6            # m: h_b of a robot pressed against its bound (QP tolerance), not above it


def _pose(port: np.ndarray, s: float, lat: float, heading: float, phi1: float, phi2: float) -> np.ndarray:
    """q of the base centre at (s, l) in the port frame, yaw = port yaw + heading."""
    x0, y0, psi = port[:3]
    c, sn = math.cos(psi), math.sin(psi)
    return np.array([x0 + c * s - sn * lat, y0 + sn * s + c * lat, psi + heading, phi1, phi2])


def _by_joint(model: RobotModel, port: np.ndarray, joint_s: float, heading: float, phi1: float,
              phi2: float) -> np.ndarray:
    """q with the front leg joint on the axis at depth joint_s and the base at `heading` (the
    planner's passage states, port_passage.py, at the same JOINT_DEPTH and STANDOFF)."""
    return on_axis(port, float(model.joint_x[1]), joint_s, heading, phi1, phi2)


def waypoints(model: RobotModel, port: np.ndarray) -> dict[str, np.ndarray]:
    """The poses of the sequences (see the module docstring)."""
    half = math.pi / 2
    rear_clear = JOINT_DEPTH - float(model.joint_x[0])  # centre depth, rear joint 0.12 m out
    return {
        "inside": _pose(port, INSIDE, 0.0, 0.0, half, -half),
        "rear_out": _pose(port, rear_clear, 0.0, 0.0, half, -half),
        "held": _by_joint(model, port, JOINT_DEPTH, 0.0, 0.0, -half),
        "turned": _by_joint(model, port, JOINT_DEPTH, -YAW, 0.0, -half + YAW),
        "standoff": _by_joint(model, port, STANDOFF, -YAW, 0.0, -half + YAW),
        "room": _pose(port, OUT, 0.0, 0.0, 0.0, 0.0),
    }


def egress(model: RobotModel, port: np.ndarray, name: str = "egress") -> Scenario:
    w = waypoints(model, port)
    steps = ("rear_out", "held", "turned", "standoff")
    return Scenario(start=w["inside"], obstacles=np.zeros((0, 3)), duration=DURATION, name=name,
                    setpoints=(*(Setpoint(w[k], TOLERANCE) for k in steps), Setpoint(w["room"])),
                    ports=port[None])


def ingress(model: RobotModel, port: np.ndarray, name: str = "ingress") -> Scenario:
    w = waypoints(model, port)
    return Scenario(start=w["room"], obstacles=np.zeros((0, 3)), duration=DURATION, name=name,
                    setpoints=(*(Setpoint(w[k], TOLERANCE) for k in ("standoff", "turned", "held")),
                               Setpoint(w["inside"])),
                    ports=port[None])


LOOP = ((-1.8, 0.6, 0.0), (-2.4, 0.0, 0.0), (-1.8, -0.6, 0.0))  # (s, l, heading) in the room


def mission(model: RobotModel, port: np.ndarray, name: str = "port_mission") -> Scenario:
    """Out of the port, a loop in the room in the U shape, and back in (mirrax-demo --mission port)."""
    out, back = egress(model, port), ingress(model, port)
    loop = tuple(Setpoint(_pose(port, s, lat, heading, 0.0, 0.0), 0.1) for s, lat, heading in LOOP)
    room = Setpoint(out.setpoints[-1].q, TOLERANCE)
    return Scenario(start=out.start, obstacles=np.zeros((0, 3)), duration=2.5 * DURATION, name=name,
                    setpoints=(*out.setpoints[:-1], room, *loop, room, *back.setpoints),
                    ports=port[None])


def port_poses(count: int, seed: int) -> list[np.ndarray]:
    """Seeded port rows [x, y, yaw, width, depth, wall_half_length]: entrance within 3 m of the
    origin, any yaw, the widths in turn."""
    rng = np.random.default_rng(seed)
    return [np.array([*rng.uniform(-3.0, 3.0, 2), rng.uniform(-math.pi, math.pi),
                      WIDTHS[i % len(WIDTHS)], 1.5, 1.0]) for i in range(count)]


def goal_only(scenario: Scenario) -> Scenario:
    """The scenario with its final set-point alone, for the planner (sim/planned.py)."""
    return dataclasses.replace(scenario, setpoints=scenario.setpoints[-1:], planner={})


def run_suite(count: int, seed: int, models: tuple[str, ...], support: bool = True,
              kinds: tuple[str, ...] = ("egress", "ingress"), planner: bool = False) -> list[dict]:
    model = load_model()
    rows = []
    for i, port in enumerate(port_poses(count, seed)):
        for make in (m for m in (egress, ingress) if m.__name__ in kinds):
            scenario = make(model, port, f"{make.__name__}-{i}")
            scenario = goal_only(scenario) if planner else scenario
            for balance in models:
                _, params = load_setup(scenario, {"balance_model": balance,
                                                  "enable_port_support": support})
                with quiet_solver():
                    result = (simulate_planned(scenario, model, params, load_planning(scenario)) if planner
                              else simulate(scenario, model, params))
                    s = summarize(result)
                rows.append({"case": scenario.name, "width": float(port[3]), "model": balance, **s})
                print(_row(rows[-1]), flush=True)
    return rows


def _row(r: dict) -> str:
    outside = r["max_h_balance_outside_ports"]
    return (f"{r['case']:<11} w={r['width']:.2f} {r['model']:<15} reached={r['reached']!s:<5} "
            f"t={r['time_to_reach'] or float('nan'):6.1f} s  max_h(relaxed)={r['max_h_balance']:+.4f}  "
            f"max_h_outside={float('nan') if outside is None else outside:+.4f}  "
            f"min_clear={r['min_clearance']:+.4f}  failed={r['solver_failures']}  "
            f"final_depth={r['final_port_depth'] or float('nan'):+.3f}  wholly_in={r['wholly_in_port']}"
            + (f"  planner={r['planner_state']} plan_time={r['plan_time']:.2f} s replans={r['replans']}"
               if r.get("plan_time") is not None else ""))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="port_tasks", description=__doc__.splitlines()[0])
    p.add_argument("--poses", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--balance-model", choices=BALANCE_MODELS, help="only this model (default both)")
    p.add_argument("--kind", choices=("egress", "ingress"), help="only this sequence (default both)")
    p.add_argument("--no-port-support", action="store_true", help="switch the relaxation off")
    p.add_argument("--planner", action="store_true", help="the final goal alone, reached through a plan")
    args = p.parse_args(argv)
    models = (args.balance_model,) if args.balance_model else BALANCE_MODELS
    kinds = (args.kind,) if args.kind else ("egress", "ingress")
    rows = run_suite(args.poses, args.seed, models, not args.no_port_support, kinds, args.planner)
    if args.no_port_support:  # the expected outcome: refused, never inside unbalanced
        refused = [r for r in rows if not r["reached"] and not r["wholly_in_port"]
                   and r["max_h_balance"] <= AT_BOUND and r["solver_failures"] == 0]
        print(f"without port support: {len(refused)}/{len(rows)} runs refused (not reached, never "
              f"wholly in the port, h_b <= {AT_BOUND:g} at every sample, 0 failed steps); worst h_b "
              f"{max(r['max_h_balance'] for r in rows):+.2e} m"
              + (f"; the planner refused {sum(str(r['planner_state']).startswith('invalid_goal') for r in rows)}"
                 f"/{len(rows)} goals" if args.planner else ""))
        return 0 if len(refused) == len(rows) else 1
    ok = [r for r in rows if r["reached"] and r["solver_failures"] == 0 and r["max_h_balance"] <= 0.0
          and (r["max_h_balance_outside_ports"] or 0.0) <= 0.0 and r["min_clearance"] >= 0.0]
    worst = {k: max(r[k] for r in rows) for k in ("max_h_balance", "solver_failures")}
    print(f"{len(ok)}/{len(rows)} runs reached with every check held; worst max_h_balance "
          f"{worst['max_h_balance']:+.4f} m, min clearance {min(r['min_clearance'] for r in rows):+.4f} m, "
          f"failed steps {sum(r['solver_failures'] for r in rows)}")
    return 0 if len(ok) == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
