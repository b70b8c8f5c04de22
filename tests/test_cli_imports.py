"""``ahv-analysis COMMAND --help`` loads none of the heavy libraries (issue 22, item 2).

Each subcommand's help is printed in a fresh interpreter, which then reports the
top-level modules it holds; none of :data:`HEAVY` may be among them (they are imported
by the subcommand's ``run``).  A refused input (a missing file) is said before those
imports too.  Not a timing test: the speed is measured by ``benchmarks/bench_cli.py``.
"""

import json
import subprocess
import sys

import pytest

from ahv_analysis.cli import COMMANDS

HEAVY = ("control", "scipy", "sympy", "matplotlib", "numba", "dask", "distributed",
         "pandas", "pyarrow", "cvxpy")

PROBE = """
import contextlib, io, json, sys
from ahv_analysis.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        main([sys.argv[1], "--help"])
    except SystemExit as exc:
        code = exc.code
print(json.dumps({"code": code, "help": out.getvalue(),
                  "modules": sorted({m.split(".")[0] for m in sys.modules})}))
"""


def _help_modules(command):
    done = subprocess.run([sys.executable, "-c", PROBE, command], capture_output=True,
                          text=True, timeout=120, check=True)
    return json.loads(done.stdout)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_subcommand_help_imports_nothing_heavy(command):
    report = _help_modules(command)
    assert report["code"] == 0
    assert f"usage: ahv-analysis {command}" in report["help"]
    loaded = sorted(set(report["modules"]) & set(HEAVY))
    assert loaded == [], f"ahv-analysis {command} --help imports {loaded}"


REFUSE = """
import contextlib, io, json, sys
from ahv_analysis.cli import main
err = io.StringIO()
with contextlib.redirect_stderr(err):
    code = main(sys.argv[1:])
print(json.dumps({"code": code, "err": err.getvalue(),
                  "modules": sorted({m.split(".")[0] for m in sys.modules})}))
"""


@pytest.mark.parametrize("argv", [
    ["trim", "--params", "missing.toml"],
    ["linearize", "--params", "missing.toml"],
    ["envelope", "--params", "missing.toml", "--out", "env"],
    ["reproduce", "--scenario", "missing.toml", "--out", "run"],
    ["compare", "--scenario", "missing.toml", "--out", "cmp"],
    ["montecarlo", "--scenario", "missing.toml", "--out", "mc"],
    ["sensitivity", "--scenario", "missing.toml", "--out", "sens"],
], ids=lambda argv: argv[0])
def test_a_missing_file_is_refused_before_the_heavy_imports(tmp_path, argv):
    done = subprocess.run([sys.executable, "-c", REFUSE, *argv], capture_output=True,
                          text=True, timeout=120, check=True, cwd=tmp_path)
    report = json.loads(done.stdout)
    assert report["code"] == 2                       # REFUSED (commands/status.py)
    assert "missing.toml" in report["err"] and "does not exist" in report["err"]
    loaded = sorted(set(report["modules"]) & set(HEAVY))
    assert loaded == [], f"ahv-analysis {argv[0]} refusing imports {loaded}"
    if "--out" in argv:                               # no output folder made
        assert not (tmp_path / argv[argv.index("--out") + 1]).exists()


def test_probe_sees_a_heavy_import():
    # the probe can fail: the run of a subcommand does import python-control
    done = subprocess.run([sys.executable, "-c",
                           "import sys, ahv_analysis.controllers.closedloop; "
                           "print('control' in sys.modules)"],
                          capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout.strip() == "True"
