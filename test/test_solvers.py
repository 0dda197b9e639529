"""The QP backends (solvers.py) on QPs small enough to solve by hand.

min 0.5 v'Pv + q'v s.t. lower <= G v <= upper, v in R^5. With P = p I, the optimum of an active
bound v_i = b is v_i = b, and stationarity P v + q + G'y = 0 gives its multiplier y (DAQP's and
OSQP's sign: > 0 at an upper bound, < 0 at a lower one); an inactive row has y = 0.
"""
from __future__ import annotations

import os

import numpy as np
import pytest

from mirrax_control import solvers
from mirrax_control.solvers import (
    DaqpBackend,
    OsqpBackend,
    make_backend,
    quiet_solver,
    solve_daqp,
)

INF = np.inf
E = np.eye(5)
Q = -np.array([2.0, 1.0, 0.0, 0.0, 0.0])  # P = I: unconstrained optimum (2, 1, 0, 0, 0)
# v0 <= 1 (active: x0 = 1, y = 2 - 1 = 1); v1 >= 1.5 (active: x1 = 1.5, y = 1 - 1.5 = -0.5);
# v0 + v2 <= 5 (inactive at (1, 1.5, 0, 0, 0): y = 0)
G = np.array([E[0], E[1], E[0] + E[2]])
LOWER = np.array([-INF, 1.5, -INF])
UPPER = np.array([1.0, INF, 5.0])
X = np.array([1.0, 1.5, 0.0, 0.0, 0.0])
Y = np.array([1.0, -0.5, 0.0])
TOL = 1e-9  # both solve these exactly (DAQP: its active set; OSQP: polished)
# OSQP's own default: no wall-clock bound (OSQP_TIME_LIMIT, 5 ms, would send a step of a test
# process that loses its core to the fallback)
UNTIMED = {"time_limit": 1e10}


def backends() -> list:
    return [DaqpBackend(), OsqpBackend(settings=UNTIMED)]


@pytest.mark.parametrize("backend", backends(), ids=["daqp", "osqp"])
def test_hand_worked_qps_are_solved_exactly(backend) -> None:
    name = "daqp" if isinstance(backend, DaqpBackend) else "osqp"
    with quiet_solver():
        a = backend.solve(E, Q, G, LOWER, UPPER)
        # P = I, q = -(1, 2, 0, 0, 0), v0 + v1 <= 1: v = (1, 2) - y (1, 1), 3 - 2y = 1, y = 1
        b = backend.solve(E, -np.array([1.0, 2.0, 0, 0, 0]), (E[0] + E[1])[None], np.array([-INF]),
                          np.array([1.0]))
        # P = 4 I: unconstrained (0.5, 0.25); v0 <= 1 inactive, v1 >= 1.5 active
        c = backend.solve(4 * E, Q, G, LOWER, UPPER)
    np.testing.assert_allclose(a.x, X, atol=TOL)
    np.testing.assert_allclose(b.x, [0.0, 1.0, 0, 0, 0], atol=TOL)
    np.testing.assert_allclose(c.x, [0.5, 1.5, 0, 0, 0], atol=TOL)
    for s in (a, b, c):
        assert (s.solved, s.backend, s.fallback, s.at_limit) == (True, name, False, False)
        assert s.iterations >= 1 and s.solve_time >= 0.0
        assert s.status == ("daqp exitflag 1" if name == "daqp" else "solved")


def test_daqp_returns_the_multipliers_with_their_sign() -> None:
    x, exitflag, iterations, solve_time, lam = solve_daqp(E, Q, G, LOWER, UPPER)
    assert exitflag == 1 and iterations >= 2  # two rows become active, one at a time
    assert solve_time > 0.0  # DAQP's own time (the benches report it)
    np.testing.assert_allclose(x, X, atol=TOL)
    np.testing.assert_allclose(lam, Y, atol=TOL)


def test_osqp_capacity_is_the_power_of_two_from_16_that_holds_the_rows() -> None:
    assert [OsqpBackend.capacity_for(m) for m in (0, 1, 16, 17, 32, 33, 100)] == [16, 16, 16, 32, 32, 64, 128]


def test_osqp_frees_the_rows_the_last_problem_used_beyond_these() -> None:
    """A 20-row problem, then a 17-row one in the same 32-row OSQP: rows 17..19 of the first
    (v0 <= 1, v1 <= 0, v2 >= 3) must not constrain the second (all 17 rows loose)."""
    loose = np.tile(E[0], (17, 1))
    tight = np.array([E[0], E[1], E[2]])
    backend = OsqpBackend(settings=UNTIMED)
    with quiet_solver():
        first = backend.solve(E, Q, np.vstack([loose, tight]), np.r_[np.full(17, -INF), -INF, -INF, 3.0],
                              np.r_[np.full(17, 100.0), 1.0, 0.0, INF])
        assert backend.capacity == 32
        second = backend.solve(E, Q, loose, np.full(17, -INF), np.full(17, 100.0))
    np.testing.assert_allclose(first.x, [1.0, 0.0, 3.0, 0, 0], atol=TOL)
    np.testing.assert_allclose(second.x, [2.0, 1.0, 0, 0, 0], atol=TOL)  # unconstrained
    assert backend.capacity == 32 and all(s.backend == "osqp" and not s.fallback for s in (first, second))


def test_osqp_sees_a_p_changed_in_place() -> None:
    """The controller may pass the same writable P array with new values (damping)."""
    p = np.eye(5)
    backend = OsqpBackend(settings=UNTIMED)
    with quiet_solver():
        a = backend.solve(p, Q, G, LOWER, UPPER)
        p *= 4.0  # P = 4 I: (0.5, 1.5, 0, 0, 0), as in the hand-worked case above
        b = backend.solve(p, Q, G, LOWER, UPPER)
        frozen = np.eye(5)
        frozen.flags.writeable = False  # a read-only P is kept by reference
        c = backend.solve(frozen, Q, G, LOWER, UPPER)
    np.testing.assert_allclose(a.x, X, atol=TOL)
    np.testing.assert_allclose(b.x, [0.5, 1.5, 0, 0, 0], atol=TOL)
    np.testing.assert_allclose(c.x, X, atol=TOL)
    assert all(s.backend == "osqp" and not s.fallback for s in (a, b, c))  # OSQP's own answers


def test_osqp_at_its_iteration_limit_falls_back_to_daqp() -> None:
    with quiet_solver():
        saved = OsqpBackend(settings={**UNTIMED, "max_iter": 1}).solve(E, Q, G, LOWER, UPPER)
        alone = OsqpBackend(fallback=False, settings={**UNTIMED, "max_iter": 1}).solve(E, Q, G, LOWER, UPPER)
    assert (saved.solved, saved.backend, saved.fallback, saved.at_limit) == (True, "daqp", True, True)
    assert saved.status == "daqp exitflag 1" and saved.iterations >= 1 + 2 and saved.solve_time > 0.0
    np.testing.assert_allclose(saved.x, X, atol=TOL)
    assert (alone.solved, alone.backend, alone.fallback, alone.at_limit) == (False, "osqp", False, True)


def test_osqp_is_warm_started_from_daqps_answer_after_a_fallback() -> None:
    """After the fallback OSQP starts at DAQP's optimum (x and y): one iteration then solves."""
    backend = OsqpBackend(settings={**UNTIMED, "max_iter": 1, "polishing": False, "check_termination": 1})
    with quiet_solver():
        first = backend.solve(E, Q, G, LOWER, UPPER)
        second = backend.solve(E, Q, G, LOWER, UPPER)
    assert first.backend == "daqp" and first.fallback
    assert (second.solved, second.backend, second.fallback) == (True, "osqp", False)
    np.testing.assert_allclose(second.x, X, atol=1e-6)


def test_daqp_at_its_iteration_limit_falls_back_to_a_cold_osqp(monkeypatch) -> None:
    monkeypatch.setattr(solvers, "DAQP_ITER_LIMIT", 1)  # two active rows need two iterations
    monkeypatch.setitem(solvers.RETRY_SETTINGS, "time_limit", UNTIMED["time_limit"])
    with quiet_solver():
        saved = DaqpBackend().solve(E, Q, G, LOWER, UPPER)
        alone = DaqpBackend(fallback=False).solve(E, Q, G, LOWER, UPPER)
    assert (saved.solved, saved.backend, saved.fallback, saved.at_limit) == (True, "osqp", True, True)
    assert saved.status == "solved"
    # diagnostics of both solvers: DAQP's one iteration and OSQP's (at least one), their times
    assert saved.iterations >= 1 + 1 and saved.solve_time > 0.0
    np.testing.assert_allclose(saved.x, X, atol=TOL)
    assert (alone.solved, alone.backend, alone.fallback, alone.at_limit) == (False, "daqp", False, True)
    assert alone.status == f"daqp exitflag {solvers.DAQP_AT_LIMIT}"


def test_make_backend_names_the_parameter_and_the_value() -> None:
    assert isinstance(make_backend("daqp"), DaqpBackend) and isinstance(make_backend("osqp"), OsqpBackend)
    with pytest.raises(ValueError, match=r"controller.backend: expected one of daqp, osqp, got 'qp'"):
        make_backend("qp")


def test_quiet_solver_silences_file_descriptor_1_and_restores_it(capfd) -> None:
    with pytest.raises(RuntimeError), quiet_solver():
        os.write(1, b"hidden\n")
        raise RuntimeError
    os.write(1, b"shown\n")
    assert capfd.readouterr().out == "shown\n"
