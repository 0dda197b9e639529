"""Summary statistics of timings, in milliseconds."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def summary(seconds: Sequence[float]) -> dict[str, float]:
    """median, p99 and max (ms) of a list of durations in seconds, and their count."""
    ms = np.asarray(seconds, dtype=float) * 1e3
    if len(ms) == 0:
        return {"median_ms": float("nan"), "p99_ms": float("nan"), "max_ms": float("nan"), "n": 0}
    return {"median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)),
            "max_ms": float(ms.max()), "n": len(ms)}


def ratio(numerator: dict[str, float], denominator: dict[str, float], key: str = "median_ms") -> float:
    """numerator[key] / denominator[key]."""
    return numerator[key] / denominator[key]
