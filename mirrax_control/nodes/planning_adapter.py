"""setpoint_node's planner (parameter `planner: ompl`): the Navigator of planning/ on the control
thread, the OMPL search in a worker process, and the plan on `~/plan` and `~/plan_legs`.

The search never runs on the control thread, nor under its interpreter lock: a one-process
pool (planning/worker.py, spawned at start at a lower CPU priority, so that OMPL and the model
are loaded before the first goal) takes the problem and the obstacles, and each control cycle
only looks whether the answer is there. Until
the first plan of a goal arrives the navigator gives no set-point, and the node sends the safe
command (the robot holds still). When the obstacles change, the rest of the path is checked in
the worker too, and an invalid path is replanned.

Topics (latched, for RViz and late joiners):
  ~/plan       nav_msgs/Path, world frame: the current position, then every waypoint's pose
  ~/plan_legs  std_msgs/Float64MultiArray: [phi1, phi2] of each waypoint (layout: waypoints x 2)
"""
from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from mirrax_control.model import RobotModel
from mirrax_control.modes import Mode
from mirrax_control.nodes.conversions import quaternion_from_yaw, yaw_from_quaternion
from mirrax_control.params import ControllerParams
from mirrax_control.planning import worker
from mirrax_control.planning.navigator import Navigator, NavLog, NavState, PlanRequest
from mirrax_control.planning.planner import Plan, PlanStatus
from mirrax_control.planning.pursuit import Pursuit
from mirrax_control.planning.settings import PlanningSettings
from mirrax_control.world.index import SegmentIndex

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
class PlanningAdapter:
    def __init__(self, node: Node, model: RobotModel, params: ControllerParams,
                 settings: PlanningSettings, frame: str, ports: np.ndarray | None = None) -> None:
        self._node, self._frame = node, frame
        self.navigator = Navigator(settings, Pursuit(model, params, settings))
        self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=worker.start, initargs=(model, params, settings, ports))
        self._job: Future | None = self._pool.submit(worker.ready)  # loads the worker now
        self._job_kind, self._request = "ready", None
        self._world: tuple[Any, Any] = (None, None)  # the obstacles the path was last checked on
        self._check_wanted = False
        self.plan_pub = node.create_publisher(Path, "~/plan", LATCHED)
        self.legs_pub = node.create_publisher(Float64MultiArray, "~/plan_legs", LATCHED)

    def set_goal(self, goal: np.ndarray, now: float) -> None:
        self.navigator.set_goal(goal, now)

    def setpoint(self, q: np.ndarray, now: float, circles: np.ndarray, walls: SegmentIndex
                 ) -> np.ndarray | None:
        """The set-point for this cycle (None: hold still); never waits for the worker."""
        nav = self.navigator
        if circles is not self._world[0] or walls is not self._world[1]:  # rebuilt on a change
            self._world, self._check_wanted = (circles, walls), nav.state is NavState.TRACKING
        obstacles = (circles, walls.walls)
        if self._job is not None and self._job.done():
            self._finish(q, now)
        if self._job is None:
            request = nav.request(q)
            if request is not None:
                self._submit("plan", request, worker.plan, request.start, request.goal, *obstacles)
            elif self._check_wanted and nav.state is NavState.TRACKING:
                self._check_wanted = False
                self._submit("check", None, worker.path_valid, nav.remaining(q), *obstacles)
        return nav.setpoint(q, now)

    def _submit(self, kind: str, request: PlanRequest | None, fn: Any, *args: Any) -> None:
        self._job, self._job_kind, self._request = self._pool.submit(fn, *args), kind, request

    def _finish(self, q: np.ndarray, now: float) -> None:
        job, kind, request = self._job, self._job_kind, self._request
        self._job = self._request = None
        try:
            answer = job.result()
        except Exception as exc:  # noqa: BLE001 (a worker that died must not stop the node)
            answer = Plan(PlanStatus.NO_PLAN, np.zeros((0, 5)), 0.0, f"planner failed: {exc!r}")
        if kind == "plan" and request is not None:
            self.navigator.accept(request, answer, now)
            text = (f"planner: {answer.status.value} in {answer.plan_time:.3f} s, {len(answer.waypoints)} "
                    f"waypoints" + (f": {answer.message}" if answer.message else ""))
            if answer.ok:  # rclpy wants one severity per call site
                self._node.get_logger().info(text)
            else:
                self._node.get_logger().warning(text)
            self._publish(q)
        elif kind == "check" and answer is False:
            self.navigator.replan(now, "obstacles changed: the rest of the path is blocked")

    def _publish(self, q: np.ndarray) -> None:
        nav = self.navigator
        stamp = self._node.get_clock().now().to_msg()
        path = Path()
        path.header.frame_id, path.header.stamp = self._frame, stamp
        points = np.vstack([q, nav.waypoints]) if nav.state is NavState.TRACKING else np.zeros((0, 5))
        for point in points:
            pose = PoseStamped()
            pose.header = path.header
            pose.pose.position.x, pose.pose.position.y = float(point[0]), float(point[1])
            pose.pose.orientation = quaternion_from_yaw(float(point[2]))
            path.poses.append(pose)
        self.plan_pub.publish(path)
        legs = Float64MultiArray()
        legs.layout.dim = [MultiArrayDimension(label="waypoints", size=len(points), stride=2 * len(points)),
                           MultiArrayDimension(label="legs", size=2, stride=2)]
        legs.data = [float(v) for v in points[:, 3:5].ravel()]
        self.legs_pub.publish(legs)

    def hold(self) -> tuple[Mode, str]:
        """The mode and detail while the navigator gives no set-point."""
        nav = self.navigator
        if nav.state is NavState.REFUSED:
            return Mode.GOAL_REFUSED, nav.message
        return Mode.PLANNING, "computing the first plan of the goal: holding still"

    def values(self) -> dict[str, Any]:
        """For /diagnostics."""
        nav = self.navigator
        last = nav.log.plans[-1][1] if nav.log.plans else None
        return {"planner": nav.status, "planner_state": nav.state.value,
                "waypoint": nav.index + 1 if len(nav.waypoints) else 0, "waypoints": len(nav.waypoints),
                "replans": nav.log.replans, "plan_time": last.plan_time if last is not None else float("nan")}

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


class PlanRecorder:
    """The plans a setpoint_node publishes, as the simulator logs them (mirrax-demo's plot)."""

    def __init__(self, node: Node, clock: Callable[[], float | None]) -> None:
        self._clock, self._legs, self._plans = clock, None, []
        node.create_subscription(Float64MultiArray, "/setpoint_node/plan_legs", self._on_legs, LATCHED)
        node.create_subscription(Path, "/setpoint_node/plan", self._on_plan, LATCHED)

    def _on_legs(self, msg: Float64MultiArray) -> None:
        self._legs = np.reshape(np.array(msg.data), (-1, 2))

    def _on_plan(self, msg: Path) -> None:
        t = self._clock()
        if t is None or len(msg.poses) < 2:
            return
        poses = [(p.pose.position.x, p.pose.position.y, yaw_from_quaternion(p.pose.orientation))
                 for p in msg.poses[1:]]
        legs = self._legs[1:] if self._legs is not None and len(self._legs) == len(msg.poses) \
            else np.full((len(poses), 2), np.nan)
        self._plans.append((t, Plan(PlanStatus.PLANNED, np.column_stack([poses, legs]), 0.0)))

    def log(self, status: dict[str, str]) -> NavLog:
        """The plans so far; replans and the last plan's time from setpoint_node's /diagnostics."""
        log = NavLog(plans=list(self._plans), replans=int(status.get("replans", 0)))
        if log.plans:
            t, last = log.plans[-1]
            log.plans[-1] = (t, Plan(last.status, last.waypoints, float(status.get("plan_time", "nan"))))
        return log
