"""visualization_msgs/MarkerArray on `obstacles` into the world's MarkerStore: ADD of a CYLINDER
or SPHERE in the world frame is a circle, of a LINE_STRIP (consecutive points) or LINE_LIST
(pairs of points) a set of walls of thickness scale.x (each with the marker's lifetime,
0 = forever); DELETE and DELETEALL remove; other markers are rejected and reported."""
from __future__ import annotations

import math
from collections.abc import Callable

from visualization_msgs.msg import Marker, MarkerArray

from mirrax_control.nodes.conversions import marker_circle, marker_walls
from mirrax_control.world.markers import MarkerStore

Report = Callable[[str, str, str], None]  # (throttle key, message, level 'warn' | 'error')
CIRCLES = (Marker.CYLINDER, Marker.SPHERE)
WALLS = (Marker.LINE_STRIP, Marker.LINE_LIST)


def apply_markers(store: MarkerStore, msg: MarkerArray, frame: str, now: float,
                  report: Report) -> None:
    for i, m in enumerate(msg.markers):
        key = (m.ns, m.id)
        if m.action == Marker.DELETEALL:
            store.delete_all()
        elif m.action == Marker.DELETE:
            store.delete(key)
        elif m.header.frame_id != frame:
            report("obstacles:frame", f"obstacles: marker {key} rejected: frame "
                   f"'{m.header.frame_id}', expected '{frame}'", "warn")
        elif m.type not in CIRCLES + WALLS:
            report("obstacles:type", f"obstacles: marker {key} rejected: type {m.type} is not "
                   "CYLINDER (3), SPHERE (2), LINE_STRIP (4) or LINE_LIST (5)", "warn")
        else:
            life = m.lifetime.sec + 1e-9 * m.lifetime.nanosec
            expires = now + life if life > 0.0 else math.inf
            try:
                if m.type in CIRCLES:
                    store.add_circle(key, *marker_circle(m, f"markers[{i}]"), expires)
                else:
                    store.add_walls(key, marker_walls(m, f"markers[{i}]"), expires)
            except ValueError as exc:  # InvalidField, or the store's check (a wall beyond COORD_LIMIT)
                report("obstacles:invalid", f"obstacles: marker {key} dropped: {exc}", "error")
