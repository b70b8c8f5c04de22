"""The package's public API, its start-up cost and the command line's fast paths."""

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import ahv_analysis
from ahv_analysis.cli import COMMANDS, main

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("control", "scipy", "sympy", "numba", "matplotlib", "pandas", "distributed",
         "numpy")


def _modules_loaded(code):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys, json\n"
                          "print(json.dumps(sorted(sys.modules)))"],
                         env=env, capture_output=True, text=True, check=True).stdout
    return set(json.loads(out.splitlines()[-1]))


def test_all_lists_exactly_the_exports():
    assert set(ahv_analysis.__all__) == set(ahv_analysis._EXPORTS) | {"__version__"}
    assert len(ahv_analysis.__all__) == len(set(ahv_analysis.__all__))


@pytest.mark.parametrize("name", sorted(ahv_analysis._EXPORTS))
def test_each_export_is_the_object_of_its_home_module(name):
    module_name, attribute = ahv_analysis._EXPORTS[name]
    home = importlib.import_module(module_name)
    assert getattr(ahv_analysis, name) is getattr(home, attribute)
    assert name in dir(ahv_analysis)


def test_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'find_trimm'"):
        ahv_analysis.find_trimm  # noqa: B018


def test_import_and_help_load_no_heavy_module():
    # The lazy exports (PEP 562) and the lazy CLI: nothing numerical is imported by
    # ``import ahv_analysis`` or by building the top-level parser.
    for code in ("import ahv_analysis",
                 "from ahv_analysis.cli import build_parser\nbuild_parser('')"):
        loaded = _modules_loaded(code)
        assert not {m for m in loaded if m.split(".")[0] in HEAVY}, code


def test_version_matches_pyproject(capsys):
    import tomllib

    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert ahv_analysis.__version__ == version
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"ahv-analysis {version}"


def test_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for name in COMMANDS:
        assert name in text


def test_a_subcommand_still_gets_its_own_flags(capsys):
    with pytest.raises(SystemExit):
        main(["trim", "--help"])
    assert "--velocity" in capsys.readouterr().out


def test_license_matches_pyproject():
    import tomllib

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    # an SPDX expression (PEP 639), which setuptools reads from version 77 on
    assert meta["project"]["license"] == "BSD-3-Clause"
    assert "setuptools>=77" in meta["build-system"]["requires"]
    assert (ROOT / "LICENSE").read_text().startswith("BSD 3-Clause License")
    assert (ROOT / "ahv_analysis" / "py.typed").is_file()
