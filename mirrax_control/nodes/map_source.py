"""nav_msgs/OccupancyGrid on `map` to world walls: the occupied runs of world/grid.py, in the
world frame with the map's origin pose honoured. InvalidField names what makes a map unusable."""
from __future__ import annotations

import numpy as np
from nav_msgs.msg import OccupancyGrid

from mirrax_control.nodes.conversions import InvalidField, pose2d
from mirrax_control.world.grid import check_grid, grid_walls
from mirrax_control.world.segments import check_walls


def map_walls(msg: OccupancyGrid, frame: str, threshold: int) -> np.ndarray:
    """The walls (m, 5) of cells at or above threshold."""
    if msg.header.frame_id != frame:
        raise InvalidField(f"header.frame_id is '{msg.header.frame_id}', expected '{frame}' (world_frame)")
    info = msg.info
    try:
        check_grid(info.width, info.height, info.resolution, len(msg.data))
    except ValueError as exc:
        raise InvalidField(str(exc)) from exc
    origin = pose2d(info.origin, "info.origin")
    data = np.frombuffer(msg.data, dtype=np.int8).reshape(info.height, info.width)
    try:  # a map far out (its origin) has walls beyond segments.COORD_LIMIT
        return check_walls(grid_walls(data, info.resolution, tuple(origin.tolist()), threshold), "map")
    except ValueError as exc:
        raise InvalidField(str(exc)) from exc
