"""Randomized verification: 200 seeded short scenarios, every constraint checked at every sample,
at the controller's 20 Hz and with 10 Euler substeps (what happens between samples)."""
from __future__ import annotations

import os

from mirrax_control.sim.simulator import SimOptions
from mirrax_control.sim.verify import TOLERANCE, format_report, run

N = 200
JOBS = min(2, os.cpu_count() or 1)


def test_no_constraint_that_held_at_the_start_is_violated_at_20_hz() -> None:
    options = SimOptions()
    report = run(N, seed=0, options=options, jobs=JOBS)
    print("\n" + format_report(report, options))  # pytest -s shows the fractions
    assert report.n == N
    assert not report.violations  # a solver failure commands u = 0: safe, and counted apart
    assert max(report.worst.values()) <= TOLERANCE


def test_between_samples_the_violation_stays_small() -> None:
    options = SimOptions(substeps=10)
    report = run(N, seed=0, options=options, jobs=JOBS)
    print("\n" + format_report(report, options))
    assert not report.violations
    assert max(report.between.values()) <= TOLERANCE
