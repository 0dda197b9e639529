"""A spatial index of wall segments: a uniform grid of square bins, each listing the walls whose
box (the segment's bounding box grown by its half thickness w) overlaps it.

near(points, radii) returns every wall within radii of some point (and some a little further: the
bins are coarse), so a caller that then tests the exact distance sees all that matters and few
that do not. Built once per change of the walls, queried every control step. A wall whose box
touches more than LONG_BINS bins is not binned but returned by every query: binning it would
take time and memory in its length (2 GB and 19 s for a marker wall 6000 km long, and bin
numbers past int64 for one 1e20 m long, which then went missing from every query).
"""
from __future__ import annotations

import numpy as np

BIN = 0.5  # bin side (m): a robot and its culling reach span a few bins
LONG_BINS = 4096  # a wall box over this many bins (e.g. 32 x 128 m at BIN) is checked every query
_SHIFT = np.int64(1 << 32)
_EMPTY = np.zeros((0, 5))
_EMPTY.setflags(write=False)


def _keys(bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    return bx.astype(np.int64) * _SHIFT + by.astype(np.int64)


def _ranges(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """The integers start_k .. start_k + length_k - 1 of every k, concatenated."""
    return np.arange(int(lengths.sum())) + np.repeat(starts - (np.cumsum(lengths) - lengths), lengths)


def _box_keys(lo: np.ndarray, hi: np.ndarray, bin_size: float) -> tuple[np.ndarray, np.ndarray]:
    """The keys of the bins each box [lo_k, hi_k] (n, 2) touches, and the box k of each key."""
    b0, b1 = np.floor(lo / bin_size).astype(np.int64), np.floor(hi / bin_size).astype(np.int64)
    nx, ny = b1[:, 0] - b0[:, 0] + 1, b1[:, 1] - b0[:, 1] + 1
    counts = nx * ny
    owner = np.repeat(np.arange(len(lo)), counts)
    k = _ranges(np.zeros_like(counts), counts)  # the bin's number within its box
    return _keys(b0[owner, 0] + k % nx[owner], b0[owner, 1] + k // nx[owner]), owner


class SegmentIndex:
    def __init__(self, walls: np.ndarray, bin_size: float = BIN) -> None:
        self.walls = np.array(walls, dtype=float).reshape(-1, 5)
        self.walls.setflags(write=False)
        self._bin = bin_size
        w = self.walls[:, 4]
        lo = np.minimum(self.walls[:, 0:2], self.walls[:, 2:4]) - w[:, None]
        hi = np.maximum(self.walls[:, 0:2], self.walls[:, 2:4]) + w[:, None]
        with np.errstate(over="ignore", invalid="ignore"):  # in floats: no int64 overflow
            span = np.floor(hi / bin_size) - np.floor(lo / bin_size) + 1.0
            binned = np.prod(span, axis=1) <= LONG_BINS
        self._long = self.walls[~binned]
        keys, wall = _box_keys(lo[binned], hi[binned], bin_size)
        wall = np.flatnonzero(binned)[wall]
        order = np.argsort(keys, kind="stable")
        keys, self._ids = keys[order], wall[order]
        self._bins, self._starts = np.unique(keys, return_index=True)
        self._ends = np.append(self._starts[1:], len(keys))

    def __len__(self) -> int:
        return len(self.walls)

    def near(self, points: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """The walls (k, 5) in the bins that the box around each disc (points (n, 2), radii
        (n,)) touches; every wall when a radius is infinite."""
        if not len(self.walls) or not len(points):
            return _EMPTY
        if not np.isfinite(radii).all():
            return self.walls
        found = _EMPTY
        if len(self._bins):
            keys = np.unique(_box_keys(points - radii[:, None], points + radii[:, None], self._bin)[0])
            at = np.minimum(np.searchsorted(self._bins, keys), len(self._bins) - 1)
            hit = at[self._bins[at] == keys]
            starts = self._starts[hit]
            found = self.walls[np.unique(self._ids[_ranges(starts, self._ends[hit] - starts)])]
        return np.vstack([found, self._long]) if len(self._long) else found
