"""The robot pressed against obstacles (issue 10): every step solved, nothing violated, the robot
still makes its way to the obstacles; OSQP's own answers equal the default's (DAQP) to 1e-6."""
import numpy as np
import pytest

from mirrax_control.bench import contact
from mirrax_control.controller import Controller
from mirrax_control.model import load_model
from mirrax_control.params import load_params
from mirrax_control.sim import tasks
from mirrax_control.sim.scenario import Scenario, Setpoint
from mirrax_control.solvers import OsqpBackend, quiet_solver

R_WALL = 0.1
# Overlapping circles across the path: centres 0.12 m apart, radius 0.1 (chords overlap 0.08 m).
WALL = np.array([[0.7, y, R_WALL] for y in np.arange(-1.5, 1.5001, 0.12)])
GOAL = np.array([2.0, 0.1, 0.2, 0.4, -0.4])
DURATION = 20.0  # s: the robot reaches the wall after about 4 s, then presses against it


def wall_scenario() -> Scenario:
    return Scenario(start=np.zeros(5), setpoints=(Setpoint(q=GOAL),), obstacles=WALL,
                    duration=DURATION, name="wall")


def run(controller: Controller) -> contact.Tally:
    tally = contact.Tally()
    with quiet_solver():
        contact.closed_loop(controller, wall_scenario(), tally)
    return tally


@pytest.fixture(scope="module")
def setup():
    return load_model(), load_params()


def test_the_wall_overlaps():
    gaps = np.diff(WALL[:, 1]) - 2 * R_WALL
    assert np.all(gaps < 0)


@pytest.mark.parametrize("balance_model", ["support_line", "support_polygon"])
def test_default_pressed_against_a_wall_never_fails_nor_violates(setup, balance_model):
    model, params = setup
    tally = run(Controller(model, params.replace(balance_model=balance_model)))
    assert tally.steps == round(DURATION / params.dt)
    assert tally.failed == 0 and tally.violations == 0
    assert tally.worst["clearance"] >= -contact.TOLERANCE
    # progress: it drove up to the wall and stayed there most of the run ("always the safe
    # command" would leave it at the start, 0.3 m away)
    assert tally.worst["clearance"] < contact.CONTACT
    assert tally.contact_steps > tally.steps // 2


def test_osqp_alone_fails_against_the_wall_and_its_fallback_saves_every_step(setup):
    """OSQP by itself stalls at its limits there (safe commands); the osqp backend's DAQP
    fallback solves those steps, and the robot neither stops nor violates anything."""
    model, params = setup
    alone = run(Controller(model, params.replace(backend="osqp"), OsqpBackend(fallback=False)))
    assert alone.failed > 0 and alone.at_limit > 0
    backed = run(Controller(model, params.replace(backend="osqp")))
    assert backed.failed == 0 and backed.violations == 0 and backed.fallbacks > 0
    assert backed.contact_steps > backed.steps // 2


# OSQP bounded by its iteration limit only (SETTINGS' max_iter), not by wall-clock time: its warm
# start sequence, and so which steps it answers itself, is then the same on a busy machine as on
# an idle one.
NO_TIME_LIMIT = {"time_limit": 1e10}
# The bound. Both answers are exact optima of their final active set: DAQP's to its primal
# tolerance 1e-9 (solvers.DAQP_PRIMAL_TOL) on rows of norm ~1, through P's smallest eigenvalue 0.5
# (balance_period.aux_cost) 2e-9 in x, times |A| ~ 1 / wheel radius (20) in u: 4e-8; OSQP's own
# answers polished (solvers.OsqpBackend: an unpolished "solved" one is only within eps_abs 1e-7 in
# its residuals, 7e-5 in u with multipliers up to 300, and goes to DAQP).
AGREE = 1e-6


@pytest.mark.parametrize("balance_model", ["support_line", "support_polygon"])
def test_osqp_commands_equal_the_default_to_1e6_in_contact(setup, balance_model):
    """Along the default's closed loop through each contact kind, the osqp backend (warm-started,
    no time limit) on the same inputs every fifth step: its command is DAQP's to 1e-6, on the steps
    OSQP answers itself as on those its fallback does."""
    model, params = setup
    params = params.replace(balance_model=balance_model)
    own = 0
    worst = 0.0
    with quiet_solver():
        for kind in tasks.KINDS:
            scenario = tasks.generate(kind, 1, duration=30.0)
            default = Controller(model, params)
            osqp = Controller(model, params.replace(backend="osqp"), OsqpBackend(settings=NO_TIME_LIMIT))
            q, goal = scenario.start.copy(), scenario.setpoints[0].q
            for k in range(round(scenario.duration / params.dt)):
                a = default.step(q, goal, scenario.obstacles)
                assert a.status.ok and a.status.backend == "daqp"
                if k % 5 == 0:
                    b = osqp.step(q, goal, scenario.obstacles)
                    assert b.status.ok
                    own += b.status.backend == "osqp"
                    worst = max(worst, float(np.max(np.abs(a.u - b.u))))
                q = q + params.dt * a.q_dot
    assert own >= 100  # of the 480 steps compared, OSQP answers itself (this code: 334 and 194)
    assert worst <= AGREE, f"the osqp backend's commands {worst:.3g} off DAQP's"


@pytest.mark.parametrize("goal", [
    [2.0, 0.0, 0.0, 0.0, 0.0],      # the wheel rate limits bind: the answer is at the bounds
    [0.02, -0.01, 0.05, 0.1, -0.1],  # near: no bound binds, the answer is the cost's minimum
])
def test_a_daqp_failure_falls_back_to_osqp(setup, monkeypatch, goal):
    """Should DAQP stop at its iteration limit, a cold OSQP answers (bounded like the osqp
    backend) and the step says so."""
    from mirrax_control import solvers

    model, params = setup
    q, goal = np.zeros(5), np.array(goal)
    exact = Controller(model, params).step(q, goal)
    real = solvers.solve_daqp
    monkeypatch.setattr(solvers, "solve_daqp", lambda *a: (real(*a)[0], solvers.DAQP_AT_LIMIT, 1000, 0.0, None))
    # the retry bounded by its iterations only: its 20 ms wall-clock bound ran out under load
    # (18 iterations in 29 ms; it needs 125-200)
    monkeypatch.setitem(solvers.RETRY_SETTINGS, "time_limit", NO_TIME_LIMIT["time_limit"])
    with quiet_solver():
        result = Controller(model, params).step(q, goal)
    status = result.status
    assert status.ok and status.backend == "osqp" and status.fallback and status.at_limit
    np.testing.assert_allclose(result.u, exact.u, atol=1e-5)
