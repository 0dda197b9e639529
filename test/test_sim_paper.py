"""The paper's experiments (Sec. V-B) through the mirrax-sim command line, in-process."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from mirrax_control.sim.cli import main as sim_main

SCENARIOS = Path(__file__).resolve().parents[1] / "config" / "scenarios"


def sim(tmp_path: Path, scenario: str, *args: str) -> dict:
    out = tmp_path / "summary.json"
    assert sim_main([str(SCENARIOS / scenario), "--quiet", "--json", str(out), *args]) == 0
    return json.loads(out.read_text())


def test_balance_holds_the_legs_short_of_85_degrees(tmp_path: Path) -> None:
    s = sim(tmp_path, "balance.yaml")
    assert s["max_h_balance"] <= 1e-4
    assert not s["reached"]
    assert all(abs(math.degrees(phi)) < 85.0 - 5.0 for phi in s["final_q"][3:])
    assert s["final_position_error"] <= 0.05  # the base gets there, the legs do not
    assert s["solver_failures"] == 0


def test_without_balance_the_legs_reach_90_degrees_and_the_robot_would_fall(tmp_path: Path) -> None:
    s = sim(tmp_path, "balance.yaml", "--no-balance")
    assert s["reached"] and not s["balance_enabled"]
    assert math.degrees(s["final_q"][3]) == pytest.approx(90.0, abs=1.0)
    assert math.degrees(s["final_q"][4]) == pytest.approx(-90.0, abs=1.0)
    assert s["max_h_balance"] > 0.0


def test_narrow_gap_is_traversed_safely_with_the_support_line(tmp_path: Path) -> None:
    s = sim(tmp_path, "narrow_gap.yaml")
    assert s["reached"]
    assert s["min_clearance"] >= 0.0
    assert s["max_h_balance"] <= 1e-4
    assert s["max_velocity_ratio"] <= 1.0 + 1e-6
    assert s["solver_failures"] == 0


def test_narrow_gap_with_the_support_polygon_is_reported_honestly(tmp_path: Path) -> None:
    s = sim(tmp_path, "narrow_gap.yaml", "--balance-model", "support_polygon")
    assert s["balance_model"] == "support_polygon"
    at_goal = s["final_position_error"] <= 0.05 and s["final_joint_error"] <= 0.05
    assert s["reached"] == at_goal
    assert s["max_h_balance"] <= 1e-4 and s["min_clearance"] >= 0.0
