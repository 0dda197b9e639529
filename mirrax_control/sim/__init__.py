"""ROS-free scenario simulator: scenario files, the integration loop, summaries, plots, checks."""
from mirrax_control.sim.scenario import (
    Scenario,
    Setpoint,
    load_scenario,
    load_setup,
    parse_scenario,
    start_warnings,
)
from mirrax_control.sim.simulator import SimOptions, SimResult, simulate
from mirrax_control.sim.summary import summarize

__all__ = ["Scenario", "Setpoint", "SimOptions", "SimResult", "load_scenario", "load_setup",
           "parse_scenario", "simulate", "start_warnings", "summarize"]
