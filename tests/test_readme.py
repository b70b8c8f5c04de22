"""Every code block of README.md and of the guide pages it links does what it shows.

The README is the front door; its longer sections live on the site's guide pages
(``docs/guide-*.md``), tested here as the README is (:data:`PAGES`).

* Each ```python block runs as printed, alone, in a fresh interpreter (nothing from an
  earlier block is available), in a scratch folder: a block that fails is a failing
  test.  The Monte Carlo block starts a Dask cluster and is marked slow.
* Each ``ahv-analysis ...`` line of a ```bash block parses against the real command
  line (:func:`ahv_analysis.cli.build_parser` with every subcommand), so a README
  command names only subcommands and flags that exist; a ``python <script>`` line names
  a script of the repository.
"""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from ahv_analysis.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
#: The pages whose code blocks are tested: the README, every guide page and the pages
#: of the site that show Python a user runs.
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("guide-*.md")),
         ROOT / "docs" / "flying-a-run.md", ROOT / "docs" / "getting-started.md"]
_BLOCK = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)


def _page_blocks(language):
    """``(page name, block)`` of every block in ``language``, page by page."""
    return [(page.stem, body) for page in PAGES
            for lang, body in _BLOCK.findall(page.read_text()) if lang == language]


def _blocks(language):
    return [body for _, body in _page_blocks(language)]


def _block_id(body):
    code = [ln for ln in body.splitlines() if ln.strip() and not ln.startswith(("import",
                                                                              "from"))]
    return re.sub(r"\W+", "_", code[0])[:40] if code else "imports"


PYTHON = _blocks("python")
_SLOW = ("run_montecarlo",)


def _python_params():
    for k, (page, body) in enumerate(_page_blocks("python")):
        marks = [pytest.mark.slow] if any(s in body for s in _SLOW) else []
        yield pytest.param(body, id=f"{page}-{k}-{_block_id(body)}", marks=marks)


def _shell_commands():
    lines = []
    for body in _blocks("bash"):
        for raw in body.splitlines():
            line = re.sub(r"\s+#.*$", "", raw).strip()
            for part in line.split("&&"):
                part = part.strip()
                if part:
                    lines.append(part)
    return lines


def _shell_commands_of(text):
    lines = []
    for lang, body in _BLOCK.findall(text):
        if lang != "bash":
            continue
        for raw in body.splitlines():
            line = re.sub(r"\s+#.*$", "", raw).strip()
            lines.extend(part.strip() for part in line.split("&&") if part.strip())
    return lines


SHELL = _shell_commands()


def test_readme_has_the_blocks_it_is_tested_on():
    # Regression guard: the README and its guides show at least the quick start, the
    # model, the closed loop, the block replacement, the fast path and the Monte Carlo
    # examples; the README itself a tour with one line per command.
    assert len(PYTHON) >= 6
    assert sum(line.startswith("ahv-analysis ") for line in SHELL) >= 15
    from ahv_analysis.cli import COMMANDS

    tour = [ln for ln in _shell_commands_of(README) if ln.startswith("ahv-analysis ")]
    for command in COMMANDS:
        assert any(ln.split()[1] == command for ln in tour), command


def test_readme_is_a_front_door():
    # Issue 26: at most about 300 lines; every guide page it names exists.
    assert len(README.splitlines()) <= 300
    for name in set(re.findall(r"docs/([\w-]+\.md)", README)):
        assert (ROOT / "docs" / name).is_file(), name


@pytest.mark.parametrize("code", list(_python_params()))
def test_python_block_runs_as_printed(code, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH"))
                                        if p)
    script = tmp_path / "block.py"
    script.write_text(code)
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"README block failed:\n{code}\n--- stderr ---\n" \
                                 f"{proc.stderr[-4000:]}"


@pytest.mark.parametrize("line", [ln for ln in SHELL if ln.startswith("ahv-analysis ")])
def test_cli_line_parses(line):
    parser = build_parser()
    argv = shlex.split(line)[1:]
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:           # argparse's refusal, or --help / --version
        assert exc.code == 0, f"README command does not parse: {line}"
        return
    assert args.command == argv[0]


@pytest.mark.parametrize("line", [ln for ln in SHELL if ln.startswith("python ")
                                  and not ln.startswith(("python -m", "python3 -m"))])
def test_python_script_line_names_a_file(line):
    script = shlex.split(line)[1]
    assert (ROOT / script).is_file(), f"README names a missing script: {line}"


def test_a_wrong_flag_is_caught():
    # The check above can fail: an invented flag is refused by the real parser.
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["trim", "--velocity", "6000", "--no-such-flag"])
    assert exc.value.code == 2


def test_files_the_readme_commands_read_exist_or_are_written_before():
    # An --envelope FILE is a file of the repository (the shipped envelope); a
    # --recheck FILE is written by an earlier README line's --out FILE.
    written = set()
    envelopes = []
    for line in SHELL:
        if not line.startswith("ahv-analysis "):
            continue
        argv = shlex.split(line)
        pairs = dict(zip(argv, argv[1:]))
        if "--envelope" in pairs:
            envelopes.append(pairs["--envelope"])
            assert (ROOT / pairs["--envelope"]).is_file(), line
        if "--recheck" in pairs:
            assert pairs["--recheck"] in written, f"nothing writes it before: {line}"
        if "--out" in pairs:
            written.add(pairs["--out"])
    assert envelopes, "the README shows certify --envelope"
