"""mirrax-demo end to end: the packaged narrow-gap mission over real DDS (about 40 s), and its
failure exits. Domain ids 36-37. --timeout counts control time (the mission's timer periods
that ran), so a busy machine slows the run, it does not fail it."""
import re

import numpy as np
import yaml

from mirrax_control import demo
from mirrax_control.record import replay
from mirrax_control.record.bag import TOPICS

FINAL_XY = 0.01  # m: odometry and true pose after 40 s of wheel odometry without slip


def final_xy(printed: str) -> list[float]:
    found = re.search(r"final q = \[([-\d.]+) m, ([-\d.]+) m", printed)
    assert found, printed
    return [float(found[1]), float(found[2])]


def test_demo_reaches_the_final_setpoint_and_writes_the_plot_and_bag(tmp_path, capsys):
    plot, bag = tmp_path / "demo.png", tmp_path / "bag"
    assert demo.default_scenario().is_file(), "config/scenarios/narrow_gap.yaml is missing"
    code = demo.main(["--plot", str(plot), "--bag", str(bag), "--timeout", "85", "--domain-id", "36"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert plot.stat().st_size > 10_000
    assert "ROS_DOMAIN_ID=36" in out
    assert len(re.findall(r"^t = .* mode ", out, re.MULTILINE)) >= 10  # a line a second
    found = re.search(r"final set-point reached at t = ([\d.]+) s; min clearance ([-\d.]+) m, "
                      r"max h_b = ([-\d.]+) m", out)
    assert found, out
    assert float(found[2]) >= 0.0 and float(found[3]) <= 0.0
    # the bag has every topic of the run (no plan without a planner) with its type, and
    # mirrax-replay finds the robot where the demo's summary left it: the odometry in the bag
    # against the mock's true pose (no slip, no noise: they differ by integration only). The
    # reach verdicts may differ: the robot stops at the edge of the 0.05 m tolerance.
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    listed = {t["topic_metadata"]["name"]: t["topic_metadata"]["type"]
              for t in info["topics_with_message_count"] if t["message_count"] > 0}
    assert listed == {k: v for k, v in TOPICS.items() if k != "/setpoint_node/plan"}
    assert replay.main([str(bag)]) == 0
    again = capsys.readouterr().out
    assert again.startswith("narrow_gap: ") and re.search(r"replayed \d{3,} samples", again)
    assert np.allclose(final_xy(again), final_xy(out), atol=FINAL_XY), (again, out)


def test_demo_bad_scenario_and_timeout(tmp_path, capsys):
    assert demo.main(["--scenario", str(tmp_path / "missing.yaml")]) == 2
    assert "cannot read scenario" in capsys.readouterr().err
    short = tmp_path / "far.yaml"
    short.write_text("start: [0, 0, 0, 0, 0]\nsetpoints: [{q: [5, 0, 0, 0, 0]}]\nduration: 60\n")
    assert demo.main(["--scenario", str(short), "--plot", str(tmp_path / "p.png"), "--timeout", "4",
                      "--domain-id", "37"]) == 1
    assert "not reached within 4 s" in capsys.readouterr().err
    assert (tmp_path / "p.png").is_file()
