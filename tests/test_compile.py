"""Compiling the fast path: said while it happens, stopped cleanly, and ``warm``.

The interrupted compiles run in a subprocess with an empty temporary cache folder
(``AHV_ANALYSIS_CACHE``), so the user's cache is neither read nor written; their
timeouts only guard against a hang, nothing is timed.
"""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ahv_analysis.cli import COMMANDS
from ahv_analysis.progress import progress_steps, silenced

ROOT = Path(__file__).resolve().parents[1]
GUARD_S = 600.0      # a hang guard only: the compile is stopped within seconds


def test_every_subcommand_has_its_section_in_the_command_reference():
    # docs/commands.md: a section "## `name`" per subcommand of cli.COMMANDS, each
    # including the parser's generated help (docs/conf.py writes _generated/cli-*.md).
    text = (ROOT / "docs" / "commands.md").read_text()
    headings = re.findall(r"^## `([a-z-]+)`", text, flags=re.MULTILINE)
    assert sorted(headings) == sorted(COMMANDS)
    for name in COMMANDS:
        section = text.split(f"## `{name}`", 1)[1].split("\n## ", 1)[0]
        assert f"_generated/cli-{name}.md" in section, name


def test_warm_parses_without_importing_the_fast_path():
    # `ahv-analysis warm --help` must stay fast: the parser imports neither numba,
    # sympy, python-control nor the fast path.
    code = ("import sys; from ahv_analysis.cli import build_parser; "
            "build_parser('warm').parse_args(['warm', '--structure', 'lqr']); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('numba', 'sympy', 'control', 'scipy', 'distributed') or "
            "m.startswith('ahv_analysis.simulation')))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=GUARD_S, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                          check=True)
    assert done.stdout.strip() == "[]"


def test_warm_refuses_an_unknown_structure(capsys):
    from ahv_analysis.cli import main

    assert main(["warm", "--structure", "nope"]) == 2
    err = capsys.readouterr().err
    assert "structure 'nope' is unknown" in err and "tangent" in err


def test_steps_line_when_redirected(tmp_path):
    # Redirected output ("final" mode): the task is said when it starts and once more
    # when it ends; nothing inside silenced().
    log = tmp_path / "log.txt"
    with open(log, "w") as stream:
        with progress_steps("compiling X once", ["a", "b"], mode="final",
                            file=stream) as line:
            assert log.read_text() == "compiling X once ...\n"
            line.step("a")
            line.step("b")
            line.summary = "compiled"
        with silenced(), progress_steps("quiet", 1, file=stream) as line:
            line.step("a")
    lines = log.read_text().splitlines()
    assert lines[0] == "compiling X once ..."
    assert re.fullmatch(r"compiling X once: compiled \(\d+\.\d s\)", lines[1])
    assert len(lines) == 2


@pytest.mark.parametrize("signum, status, said", [
    (signal.SIGINT, 130, "ahv-analysis warm: interrupted"),
    (signal.SIGTERM, 143, "ahv-analysis warm: terminated (SIGTERM)")])
def test_interrupted_compile_stops_cleanly(tmp_path, signum, status, said):
    psutil = pytest.importorskip("psutil")
    env = dict(os.environ, AHV_ANALYSIS_CACHE=str(tmp_path), PYTHONPATH=str(ROOT))
    env.pop("NUMBA_CACHE_DIR", None)
    env.pop("AHV_ANALYSIS_PROGRESS", None)
    proc = subprocess.Popen([sys.executable, "-m", "ahv_analysis.cli", "warm",
                             "--structure", "lqr"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    folder = tmp_path / "fast"
    # the generated source is written: numba is compiling now (in child processes)
    deadline = time.monotonic() + GUARD_S
    while not list(folder.glob("closed_loop_*.py")):
        assert proc.poll() is None, proc.communicate()
        if time.monotonic() > deadline:          # a guard against a hang, not a speed test
            proc.kill()
            raise RuntimeError(f"no generated module within the {GUARD_S} s guard")
        time.sleep(0.2)
    children = []
    while not children and time.monotonic() < deadline and proc.poll() is None:
        children = psutil.Process(proc.pid).children(recursive=True)
        time.sleep(0.2)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=GUARD_S)
    assert proc.returncode == status, err
    assert said in err and "Traceback" not in err, err
    assert re.search(r"compiling the closed loop closed_loop_\w+ once; cached in .*: "
                     r"stopped after", err), err
    # nothing half-written: no temporary file, no index naming an uncompiled module
    names = [p.name for p in folder.rglob("*")]
    assert not [n for n in names if ".tmp" in n], names
    assert not list(folder.glob("index_*.json")), names
    _, alive = psutil.wait_procs(children, timeout=30)
    assert not alive, alive


def test_warm_compiles_the_module_the_default_closed_loop_flies(capsys):
    # `warm --structure tangent` compiles (or loads) the very module fast_system()
    # flies: the shipped structure is the paper's closed loop, in the same cache.
    import json

    from ahv_analysis.cli import main
    from ahv_analysis.simulation.fast import fast_system

    assert main(["warm", "--structure", "tangent", "--json", "--no-progress"]) == 0
    printed = json.loads(capsys.readouterr().out)
    (record,) = printed["structures"]
    assert record["name"] == "tangent"
    assert record["module"] == fast_system().source.stem
    assert Path(printed["cache"]) == fast_system().source.parent
