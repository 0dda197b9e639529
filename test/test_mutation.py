"""mirrax-mutation's bookkeeping (no mutmut run here: that is the benchmark): its configuration
for mutmut, the parsing of `mutmut results`, the per-module counts and the score."""
import tomllib

import pytest

from mirrax_control.bench.mutation import (
    configuration,
    module_of,
    parse_results,
    summarize,
)

RESULTS = """\
    mirrax_control.controller.xǁStepStatusǁh_max__mutmut_1: no tests
    mirrax_control.controller.x_wrap_angle__mutmut_1: killed
    mirrax_control.controller.x_wrap_angle__mutmut_2: survived
    mirrax_control.constraints.collision.xǁCircleCollisionǁrows__mutmut_3: killed
    mirrax_control.constraints.balance_line.x__candidates__mutmut_7: timeout
    mirrax_control.constraints.balance_line.x__candidates__mutmut_8: skipped
some other line
"""


def test_configuration_is_valid_toml_for_the_chosen_modules():
    config = tomllib.loads(configuration(["constraints", "controller"]))["tool"]["mutmut"]
    assert config["only_mutate"] == ["mirrax_control/constraints/*", "mirrax_control/controller.py"]
    assert "test/test_controller.py" in config["pytest_add_cli_args_test_selection"]
    assert not any("setpoint_node" in t for t in config["pytest_add_cli_args_test_selection"])


def test_results_are_counted_per_module_with_the_score():
    results = parse_results(RESULTS)
    assert len(results) == 6 and results["mirrax_control.controller.x_wrap_angle__mutmut_2"] == "survived"
    assert module_of("mirrax_control.constraints.collision.x_f__mutmut_1", ["controller", "constraints"]) \
        == "constraints"
    header, constraints, controller, total = summarize(results, ["constraints", "controller"])
    assert header.split() == ["module", "mutants", "killed", "timeout", "survived", "no", "tests",
                              "skipped", "score"]
    # constraints: 3 mutants, 1 skipped, 1 killed + 1 timeout of the other 2 -> 100%
    assert constraints.split() == ["constraints", "3", "1", "1", "0", "0", "1", "100.0%"]
    # controller: 1 killed of 3 (a 'no tests' mutant is not killed) -> 33.3%
    assert controller.split() == ["controller", "3", "1", "0", "1", "1", "0", "33.3%"]
    assert total.split()[-1] == "60.0%"  # 3 of the 5 counted
    assert float(total.split()[-1].rstrip("%")) == pytest.approx(100 * 3 / 5)


def test_a_test_file_missing_from_the_tree_is_left_out_and_none_left_is_refused(tmp_path):
    (tmp_path / "test").mkdir()
    (tmp_path / "test" / "test_modes.py").write_text("")
    config = tomllib.loads(configuration(["modes"], tmp_path))["tool"]["mutmut"]
    assert config["pytest_add_cli_args_test_selection"] == ["test/test_modes.py"]
    with pytest.raises(ValueError, match="driver_commands"):  # mutmut would run every test
        configuration(["driver_commands"], tmp_path)
