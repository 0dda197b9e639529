"""mirrax-mutation: the mutation score of the safety-critical modules, with mutmut 3.

A benchmark run by hand, not in CI: minutes per module on a free core. The source tree (this
package's, or --tree DIR, e.g. `git archive <commit> | tar -x -C DIR` to measure an older
commit with its own tests) is copied to a scratch directory, mutmut's configuration is written
there, `mutmut run` runs under nice, and each module's counts and score are printed:

    score = (killed + timeout + caught by type check + segfault) / (mutants - skipped)

A mutant no selected test runs ('no tests') counts as surviving, a timeout as killed. mutmut's
timeout is wall-clock, so under nice on a busy machine a slow survivor can time out: the counts
show them apart; re-run the timeouts alone with a larger --timeout-multiplier to tell. Each mutant runs only the
selected tests that call the mutated function (mutmut's own selection), -x, so killing is fast;
the 838 mutants of constraints/ + controller.py still take about 1.5 h at a load average of 18
on 2 cores. --mutants re-runs only the named ones (e.g. the survivors of an earlier run).

    mirrax-mutation [--modules constraints controller ...] [--jobs 1] [--survivors] [--keep DIR]
                    [--mutants NAME ...] [--timeout-multiplier 5]
"""
from __future__ import annotations

import argparse
import fnmatch
import re
import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

# Module -> (files to mutate, relative to the tree; the tests that exercise them, ROS-free: the
# ROS tests need their own network namespace and seconds per run). A test file missing from the
# tree (an older commit) is left out of the selection.
CORE_TESTS = ("test/test_constraints.py", "test/test_controller.py", "test/test_balance.py",
              "test/test_culling.py")
MODULES: dict[str, tuple[str, tuple[str, ...]]] = {
    "constraints": ("mirrax_control/constraints/*", CORE_TESTS),
    "controller": ("mirrax_control/controller.py", CORE_TESTS),
    # the backends through the controller's QPs and the contact QPs (test_constraints, _balance
    # and _culling reach the solvers only through the controller: a survivor cost 33 s with them)
    "solvers": ("mirrax_control/solvers.py",
                ("test/test_solvers.py", "test/test_controller.py", "test/test_contact.py")),
    # the servo chain through dynamixel_sdk and the emulator on a pty (test_chain.py runs nodes
    # over DDS: not here)
    "units": ("mirrax_control/dynamixel/units.py",
              ("test/test_dxl_units.py", "test/test_dxl_emulator_sdk.py", "test/test_dxl_legs.py")),
    "chain": ("mirrax_control/dynamixel/chain.py",
              ("test/test_dxl_legs.py", "test/test_dxl_faults.py", "test/test_dxl_shutdown.py",
               "test/test_dxl_emulator_sdk.py")),
    # the nodes' safety paths, in their ROS-free modules: the modes (the input-age and safe-command
    # decisions), input freshness, the cycle schedule and its watchdog, the message checks
    # (the mock's command check), the driver's command check, clamp and stale-command hold
    "modes": ("mirrax_control/modes.py", ("test/test_modes.py", "test/test_node_bookkeeping.py")),
    "inputs": ("mirrax_control/nodes/inputs.py", ("test/test_node_bookkeeping.py",)),
    "schedule": ("mirrax_control/nodes/schedule.py", ("test/test_node_bookkeeping.py",)),
    "conversions": ("mirrax_control/nodes/conversions.py", ("test/test_conversions.py",)),
    "driver_commands": ("mirrax_control/nodes/driver_commands.py", ("test/test_driver_commands.py",)),
}
DEFAULT = ("constraints", "controller")
# a mutant times out at 5 x its tests' time in wall-clock (mutmut's default 15): a hung mutant
# costs 5 x; under nice on a loaded machine slow survivors time out too (--timeout-multiplier)
TIMEOUT_MULTIPLIER = 5.0
COPY = ("mirrax_control", "test", "config", "setup.py")
# a test process the mutant crashed (e.g. None passed to DAQP's C code: SIGSEGV) failed the tests
KILLED = {"killed", "timeout", "caught by type check", "segfault"}
_RESULT = re.compile(r"^\s*(?P<name>\S+__mutmut_\d+): (?P<status>.+?)\s*$")


def source_tree() -> Path:
    """The tree this package is imported from (a source checkout or an editable install)."""
    return Path(__file__).resolve().parents[2]


def configuration(modules: list[str], tree: Path | None = None,
                  timeout_multiplier: float = TIMEOUT_MULTIPLIER) -> str:
    """mutmut's [tool.mutmut] section for these modules (their tests that exist in `tree`)."""
    files = [MODULES[m][0] for m in modules]
    tests = sorted({t for m in modules for t in MODULES[m][1] if tree is None or (tree / t).exists()})
    if not tests:  # an empty selection would make mutmut run every test, ROS ones included
        raise ValueError(f"none of the tests of {', '.join(modules)} is in {tree}")
    return "\n".join(["[tool.mutmut]", 'source_paths = ["mirrax_control"]',
                      f"only_mutate = {_toml_list(files)}", 'also_copy = ["config"]',
                      f"pytest_add_cli_args_test_selection = {_toml_list(tests)}",
                      f"timeout_multiplier = {timeout_multiplier}", ""])


def _toml_list(items: list[str]) -> str:
    return "[" + ", ".join(f'"{item}"' for item in items) + "]"


def module_of(mutant: str, modules: list[str]) -> str:
    """The module a mutant name (mirrax_control.constraints.collision.x_rows__mutmut_3) is in."""
    dotted = {m: MODULES[m][0].removesuffix("/*").removesuffix(".py").replace("/", ".")
              for m in modules}
    return next((m for m, prefix in dotted.items() if mutant.startswith(prefix + ".")), "other")


def parse_results(text: str) -> dict[str, str]:
    """Mutant name -> status from `mutmut results --all true` (lines '    NAME: STATUS'; a method's
    name has the class between two U+01C1, e.g. ...controller.xǁStepStatusǁh_max__mutmut_1)."""
    return {m["name"]: m["status"] for m in map(_RESULT.match, text.splitlines()) if m}


def summarize(results: dict[str, str], modules: list[str]) -> list[str]:
    counts: dict[str, Counter[str]] = {m: Counter() for m in modules}
    for name, status in results.items():
        counts.setdefault(module_of(name, modules), Counter())[status] += 1
    lines = [(f"{'module':12s} {'mutants':>7s} {'killed':>6s} {'timeout':>7s} {'survived':>8s} "
              f"{'no tests':>8s} {'skipped':>7s} {'score':>6s}")]
    total: Counter[str] = Counter()
    for module, c in [*counts.items(), ("all", None)]:
        c = total if c is None else c
        if module != "all":
            total.update(c)
        n = sum(c.values())
        counted = n - c["skipped"]
        score = sum(c[s] for s in KILLED) / counted if counted else float("nan")
        lines.append(f"{module:12s} {n:7d} {c['killed']:6d} {c['timeout']:7d} {c['survived']:8d} "
                     f"{c['no tests']:8d} {c['skipped']:7d} {score:6.1%}")
    return lines


def run(tree: Path, modules: list[str], jobs: int, workdir: Path,
        mutants: list[str] | None = None, timeout_multiplier: float = TIMEOUT_MULTIPLIER) -> dict[str, str]:
    for name in COPY:
        source = tree / name
        if source.is_dir():
            shutil.copytree(source, workdir / name, ignore=shutil.ignore_patterns("__pycache__"),
                            dirs_exist_ok=True)  # --keep again: mutmut reuses its stats
        elif source.exists():
            shutil.copy2(source, workdir / name)
    (workdir / "pyproject.toml").write_text(configuration(modules, tree, timeout_multiplier))
    mutmut = [sys.executable, "-m", "mutmut"]
    result = subprocess.run(["nice", "-n", "10", *mutmut, "run", "--max-children", str(jobs), *(mutants or [])],
                            cwd=workdir, check=False, stdout=subprocess.PIPE, text=True, errors="replace")
    if result.returncode:  # e.g. "Failed to run clean test": a selected test failed without a mutant
        print("\n".join(result.stdout.splitlines()[-20:]), file=sys.stderr)
    out = subprocess.run([*mutmut, "results", "--all", "true"], cwd=workdir, check=True,
                         capture_output=True, text=True).stdout
    return parse_results(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="mirrax-mutation", description=__doc__.splitlines()[0])
    p.add_argument("--modules", nargs="+", choices=sorted(MODULES), default=list(DEFAULT))
    p.add_argument("--tree", type=Path, default=source_tree(),
                   help="source tree with mirrax_control/, test/, config/ (default: this one)")
    p.add_argument("--jobs", type=int, default=1, help="mutants tested at once")
    p.add_argument("--survivors", action="store_true", help="print every surviving mutant's diff")
    p.add_argument("--timeout-multiplier", type=float, default=TIMEOUT_MULTIPLIER,
                   help="wall-clock timeout of a mutant in units of its tests' time")
    p.add_argument("--keep", type=Path, help="work here and keep it (mutmut browse/show later)")
    p.add_argument("--mutants", nargs="+", metavar="NAME",
                   help="run only these mutants (shell patterns: 'mirrax_control.solvers.*')")
    args = p.parse_args(argv)
    if not (args.tree / "mirrax_control").is_dir():
        p.error(f"--tree: no mirrax_control/ in {args.tree}")
    try:
        configuration(args.modules, args.tree)
    except ValueError as exc:
        p.error(f"--modules: {exc}")
    with tempfile.TemporaryDirectory(prefix="mirrax-mutation-") as scratch:
        workdir = args.keep or Path(scratch)
        workdir.mkdir(parents=True, exist_ok=True)
        results = run(args.tree.resolve(), args.modules, args.jobs, workdir, args.mutants,
                      args.timeout_multiplier)
        if args.mutants:
            results = {name: status for name, status in results.items()
                       if any(fnmatch.fnmatchcase(name, pattern) for pattern in args.mutants)}
        if not results:
            print("mutmut produced no results (is mutmut >= 3 installed? pip install -e '.[mutation]')",
                  file=sys.stderr)
            return 1
        print("\n".join(summarize(results, args.modules)))
        survivors = sorted(n for n, s in results.items() if s not in KILLED | {"skipped"})
        print(f"\nnot killed ({len(survivors)}):")
        for name in survivors:
            print(f"  {name}: {results[name]}")
            if args.survivors:
                diff = subprocess.run([sys.executable, "-m", "mutmut", "show", name], cwd=workdir,
                                      check=False, capture_output=True, text=True).stdout
                print("    " + diff.strip().replace("\n", "\n    "))
    return 0


if __name__ == "__main__":
    sys.exit(main())
