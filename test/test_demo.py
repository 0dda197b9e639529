"""mirrax-demo end to end: the packaged narrow-gap mission over real DDS (about 40 s), and its
failure exits. Domain ids 36-37."""
import re

from mirrax_control import demo


def test_demo_reaches_the_final_setpoint_and_writes_the_plot(tmp_path, capsys):
    plot = tmp_path / "demo.png"
    assert demo.default_scenario().is_file(), "config/scenarios/narrow_gap.yaml is missing"
    code = demo.main(["--plot", str(plot), "--timeout", "85", "--domain-id", "36"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert plot.stat().st_size > 10_000
    assert "ROS_DOMAIN_ID=36" in out
    assert len(re.findall(r"^t = .* mode ", out, re.MULTILINE)) >= 10  # a line a second
    found = re.search(r"final set-point reached at t = ([\d.]+) s; min clearance ([-\d.]+) m, "
                      r"max h_b = ([-\d.]+) m", out)
    assert found, out
    assert float(found[2]) >= 0.0 and float(found[3]) <= 0.0


def test_demo_bad_scenario_and_timeout(tmp_path, capsys):
    assert demo.main(["--scenario", str(tmp_path / "missing.yaml")]) == 2
    assert "cannot read scenario" in capsys.readouterr().err
    short = tmp_path / "far.yaml"
    short.write_text("start: [0, 0, 0, 0, 0]\nsetpoints: [{q: [5, 0, 0, 0, 0]}]\nduration: 60\n")
    assert demo.main(["--scenario", str(short), "--plot", str(tmp_path / "p.png"), "--timeout", "4",
                      "--domain-id", "37"]) == 1
    assert "not reached within 4 s" in capsys.readouterr().err
    assert (tmp_path / "p.png").is_file()
