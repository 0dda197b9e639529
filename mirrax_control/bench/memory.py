"""Memory growth over many control steps: resident set size and Python allocations.

RSS (current, /proc/self/statm; peak, getrusage maxrss) is read before and after `steps` calls,
after a warm-up, and at CHECKPOINTS evenly spaced steps between (the allocator's arenas settle
over the first ten thousand steps or so: a leak keeps growing to the end); tracemalloc, which slows every allocation, watches only a window of TRACED
steps at the end, after its own warm-up, and reports the net growth of live Python memory (after
gc.collect()) over it.
"""
from __future__ import annotations

import gc
import os
import resource
import sys
import tracemalloc
from collections.abc import Callable

import numpy as np

WARMUP = 1000
TRACED = 1000
CHECKPOINTS = 10


def rss_kib() -> float:
    """Current resident set size (KiB); the peak where /proc is missing."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1024
    except OSError:
        return max_rss_kib()


def max_rss_kib() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024 if sys.platform == "darwin" else float(peak)  # bytes on macOS


def _live_kib() -> float:
    gc.collect()
    return tracemalloc.get_traced_memory()[0] / 1024


def growth(step: Callable[[int], float], steps: int) -> tuple[dict[str, float], np.ndarray]:
    """Call step(0), step(1), ... (each returns its duration in s) `steps` times after a warm-up;
    memory before and after (KiB) and the measured steps' durations."""
    for i in range(min(WARMUP, steps)):
        step(i)
    durations = np.full(steps, np.nan)  # allocated and its pages touched before the first reading
    gc.collect()
    rss, peak = rss_kib(), max_rss_kib()
    checkpoints = []
    for i in range(steps):
        durations[i] = step(i)
        if (i + 1) % max(1, steps // CHECKPOINTS) == 0:
            checkpoints.append(rss_kib())
    gc.collect()
    out = {"steps": steps, "rss_before_kib": rss, "rss_after_kib": rss_kib(),
           "maxrss_before_kib": peak, "maxrss_after_kib": max_rss_kib(),
           "rss_checkpoints_kib": checkpoints,
           "rss_growth_second_half_kib": checkpoints[-1] - checkpoints[len(checkpoints) // 2 - 1]
           if len(checkpoints) >= 2 else 0.0}
    traced = min(TRACED, steps)
    tracemalloc.start()
    for i in range(traced // 4):
        step(i)
    before = _live_kib()
    for i in range(traced):
        step(i)
    after = _live_kib()
    tracemalloc.stop()
    out.update(rss_growth_kib=out["rss_after_kib"] - rss,
               maxrss_growth_kib=out["maxrss_after_kib"] - peak,
               traced_steps=traced, traced_growth_kib=after - before)
    return out, durations
