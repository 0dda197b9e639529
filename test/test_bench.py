"""mirrax-bench on tiny sizes: the JSON it writes, daqp against OSQP, the fields it times and the
ROS loop's statistics. No timing assertions."""
import json
import mmap
from types import SimpleNamespace

import numpy as np
import pytest

from mirrax_control.bench import cli, contact, fields, ros_loop, timing
from mirrax_control.constraints import balance_value
from mirrax_control.controller import Controller
from mirrax_control.kinematics import evaluate
from mirrax_control.model import load_model
from mirrax_control.params import load_params
from mirrax_control.sim import tasks
from mirrax_control.solvers import Solution, quiet_solver

TIMINGS = ("step_osqp", "raw_osqp_solve", "raw_osqp_solve_only", "naive", "step_daqp")
STATS = {"median_ms", "p99_ms", "max_ms"}


def test_bench_json(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(cli, "COUNTS", (0, 10, 50, 1000))
    monkeypatch.setattr(cli, "QUICK", {"samples": 4, "memory_steps": 30, "duration": 1.0})
    monkeypatch.setattr(contact, "QUICK", {"runs": 1, "osqp_runs": 1, "duration": 1.0})
    out = tmp_path / "b.json"
    assert cli.main(["--quick", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    for name in TIMINGS:
        # the naive reference stops at cli.NAIVE_MAX_OBSTACLES, on its first problems only
        counts = {"0", "10", "50"} if name == "naive" else {"0", "10", "50", "1000"}
        assert set(report["results"][name]) == counts
        for stats in report["results"][name].values():
            assert STATS <= set(stats) and stats["n"] == 4
    assert STATS <= set(report["results"]["step_osqp_closed_loop"]["50"])
    assert {"naive_over_step_50", "step_over_solve_50", "step_1000_over_step_10"} <= set(report["ratios"])
    assert {"nproc", "cpu", "python"} <= set(report["machine"])
    assert {"rss_before_kib", "rss_after_kib", "maxrss_before_kib", "maxrss_after_kib",
            "traced_growth_kib"} <= set(report["memory"])
    assert report["memory"]["steps"] == 30
    for n, diff in report["daqp_max_abs_diff"].items():
        assert diff <= 1e-5, n
        assert report["fields"][n]["ok_mismatch"] == 0
    assert set(report["contact"]["variants"]) == set(contact.VARIANTS)  # the full bench runs it too
    assert "step_osqp" in capsys.readouterr().out


CONTACT_KEYS = {"median_ms", "p99_ms", "max_ms", "cpu_p99_ms", "cpu_max_ms", "steps", "at_limit_share",
                "fallbacks", "failed_steps", "violations", "max_abs_du_vs_daqp", "contact_share",
                "preempted", "faulting", "slowest", "max_calm_ms", "cpu_max_calm_ms"}


def test_contact_json_every_backend_side_by_side(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(contact, "QUICK", {"runs": 3, "osqp_runs": 2, "duration": 2.0})
    out = tmp_path / "c.json"
    assert cli.main(["--contact", "--quick", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert "results" not in report  # the contact runs alone
    variants = report["contact"]["variants"]
    assert list(variants) == list(contact.VARIANTS)
    for name, v in variants.items():
        assert CONTACT_KEYS <= set(v)
        assert v["steps"] == (3 if name == "daqp" else 2) * 2 * 40  # runs x balance models x steps
        assert v["median_ms"] <= v["p99_ms"] <= v["max_ms"]
    assert variants["daqp"]["failed_steps"] == 0 and variants["daqp"]["violations"] == 0
    assert report["contact"]["settings"]["runs"] == 3 and report["contact"]["settings"]["osqp_runs"] == 2
    text = capsys.readouterr().out
    assert "osqp_alone" in text and "machine:" in text


def test_contact_tells_preempted_and_faulting_steps_from_the_rest():
    """Every step counts in the statistics; the slowest is reported with its CPU time, switches,
    run-queue wait and faults, and the slowest step neither preempted nor faulting apart."""
    tally = contact.Tally(seconds=[1e-3, 30e-3, 2e-3, 5e-3, 4e-3], cpu=[1e-3, 1e-3, 2e-3, 1e-3, 4e-3],
                          switches=[0, 1, 0, 0, 0], waits=[0.0, 29e-3, 0.0, 0.0, 0.0], faults=[0, 0, 3, 0, 0])
    report = tally.report()
    assert report["max_ms"] == pytest.approx(30.0) and report["cpu_max_ms"] == pytest.approx(4.0)
    assert report["preempted"] == 1 and report["faulting"] == 1
    assert report["slowest"] == pytest.approx({"wall_ms": 30.0, "cpu_ms": 1.0, "switches": 1, "wait_ms": 29.0,
                                               "faults": 0, "cpu_slowest_faults": 0})
    assert report["max_calm_ms"] == pytest.approx(5.0) and report["cpu_max_calm_ms"] == pytest.approx(4.0)
    # the counters are the thread's own: touching 8 MiB of fresh memory faults its pages in
    counters = contact.ThreadCounters()
    fresh = mmap.mmap(-1, 8 << 20)
    _, _, before = counters()
    for offset in range(0, 8 << 20, mmap.PAGESIZE):
        fresh[offset] = 1
    _, _, after = counters()
    fresh.close()
    counters.close()
    assert after - before >= 4  # one a page (2048), or one a 2 MiB page at the least


def test_contact_counts_violations_and_failures():
    """The checks can fail: without collision rows the robot drives into the wall; a backend
    that never solves gives failed steps."""
    scenario = tasks.generate("wall", 0, duration=20.0)
    model, params = load_model(), load_params()
    tally = contact.Tally()
    with quiet_solver():
        contact.closed_loop(Controller(model, params.replace(enable_collision=False)), scenario, tally)
    assert tally.violations > 0 and tally.worst["clearance"] < -0.01

    class Never:
        def solve(self, p, q, g, lower, upper):
            return Solution(np.zeros(5), False, "never", 0, 0.0, "never", False, True)

    tally = contact.Tally()
    contact.closed_loop(Controller(model, params, Never()), scenario, tally)
    assert tally.failed == tally.steps == tally.at_limit == 400 and tally.violations == 0


def test_fields_are_balanced_collision_free_and_seeded():
    model, params = load_model(), load_params()
    a = fields.problems(model, params, (0, 50), 5, seed=3)
    b = fields.problems(model, params, (0, 50), 5, seed=3)
    for p, q in zip(a[50], b[50]):
        np.testing.assert_array_equal(p.obstacles, q.obstacles)
    for p, q in zip(a[0], a[50]):  # the same states for every obstacle count
        np.testing.assert_array_equal(p.q, q.q)
        state = evaluate(model, p.q)
        assert balance_value(model, params, state) <= 0.0
        assert np.all(p.q[3:5] >= model.joint_lower) and np.all(p.q[3:5] <= model.joint_upper)
        gaps = fields.clearance(model, params, state, q.obstacles)
        assert len(q.obstacles) == 50 and gaps.min() >= fields.CLEARANCE
        assert np.sum(gaps < fields.NEAR_RANGE) == fields.NEAR  # a few near, the rest far


def test_summary_statistics():
    stats = timing.summary([0.001] * 99 + [0.002])
    assert stats["median_ms"] == 1.0 and stats["max_ms"] == 2.0 and stats["n"] == 100


def test_ros_loop_statistics():
    """Commands every 50 ms with one missing, odom every 20 ms, two diagnostics 1 s apart."""
    commands = [0.05 * k for k in range(40) if k != 10]
    diagnostics = [(0.0, {"cycles": "0", "latency_p50_ms": "3", "latency_p99_ms": "9", "mode": "tracking",
                          "trigger": "input", "timer_cycles": "4"}),
                   (1.0, {"cycles": "19", "latency_p50_ms": "5", "latency_p99_ms": "7", "mode": "tracking",
                          "trigger": "input", "timer_cycles": "5"})]
    probe = SimpleNamespace(commands=commands, odom=[0.02 * k - 0.001 for k in range(100)],
                            diagnostics=diagnostics)
    report = ros_loop.summarize(probe, 20.0, 2.0)
    assert report["outside"]["missed_periods"] == 1
    assert report["outside"]["gaps_over_1.5_periods"] == 1
    assert report["inside"]["missed_periods"] == 1
    assert report["inside"]["latency_p50_ms"] == 5.0 and report["inside"]["latency_p99_ms"] == 7.0
    assert report["outside"]["latency"]["max_ms"] < 20.0
    assert report["inside"]["modes"] == {"tracking": 2}
    assert report["inside"]["trigger"] == "input"
    assert report["inside"]["timer_cycles"] == 1 and report["inside"]["cycles"] == 19
    assert "trigger input" in ros_loop.format_report({"obstacles": 50, "domain_id": 0, "logs": "",
                                                       "rates": {"20": report}})


def test_world_bench_json(tmp_path, monkeypatch, capsys):
    """--world on tiny sizes: every variant timed, rows of one segment far fewer than of the
    circles along it, the map's runs fewer than its cells, the loop clear of the map."""
    monkeypatch.setattr(cli, "QUICK", {**cli.QUICK, "wall_samples": 3, "world_steps": 6})
    out = tmp_path / "w.json"
    assert cli.main(["--world", "--quick", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    wall = report["wall"]
    for backend in ("osqp", "daqp"):
        assert wall[f"segment_{backend}"]["rows_max"] * 10 < wall[f"circles_0.05_{backend}"]["rows_median"]
        assert STATS <= set(report["loop"][f"step_{backend}"])
    assert report["map"]["runs"] * 3 < report["map"]["cells_occupied"]
    assert report["map"]["min_clearance_to_map"] > 0.0 and report["loop"]["scan_conversion"]["n"] == 12
    assert "segment_osqp" in capsys.readouterr().out


def test_jitter_repeats_one_identical_step():
    """bench/jitter.py: the same QP every call (one DAQP iteration count), every call counted."""
    from mirrax_control.bench import jitter

    report = jitter.repeat_step(30)
    assert report["steps"] == 30 and len(report["iterations"]) == 1 and report["iterations"][0] > 0
    assert report["wall"]["n"] == report["cpu"]["n"] == 30
    assert 0 <= report["preempted"] <= 30 and 0 <= report["faulting"] <= 30
    assert len(report["slowest"]) == len(report["slowest_cpu"]) == 3
    assert report["slowest"][0]["wall_ms"] == pytest.approx(report["wall"]["max_ms"])
    assert "identical contact steps" in jitter.format_report(report)


def test_jitter_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "j.json"
    assert cli.main(["--jitter", "20", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["steps"] == 20 and {"nproc", "cpu"} <= set(report["machine"])
    assert "identical contact steps" in capsys.readouterr().out
