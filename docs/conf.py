"""Sphinx configuration of the ahv_analysis documentation.

Pages are MyST markdown (``docs/*.md``); the notebooks of ``notebooks/`` are copied
into ``docs/notebooks/`` at build time and executed by myst-nb, so the site shows their
figures and numbers.  They run with the shorter settings of :data:`NOTEBOOK_ENV` (the
environment variables the notebooks read; a variable already set wins), and their
outputs are cached (``nb_execution_mode = "cache"``, jupyter-cache in
``docs/_build/.jupyter_cache``): a rebuild executes only a notebook that changed.  An
error in a notebook fails the build.

Build (the README's command): ``python -m sphinx -W -b html docs docs/_build/html``.
"""

import os
import shutil
import sys
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from ahv_analysis import __version__  # noqa: E402

project = "ahv_analysis"
author = "the ahv_analysis authors"
copyright = "2026, the ahv_analysis authors"
release = version = __version__

extensions = [
    "myst_nb",                      # MyST markdown pages and notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",          # numpydoc-style docstrings
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]
# reStructuredText first: autosummary writes its stub pages with the first suffix.
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "_generated", "figures", "**.ipynb_checkpoints"]

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
nb_execution_mode = "cache"         # executed once, outputs cached (see above)
nb_execution_timeout = 600          # per cell [s]: a guard against a hang only
nb_execution_raise_on_error = True  # a failing notebook fails the build
nb_execution_excludepatterns = []

#: Settings of the notebooks on the site: short runs, so that a cold build stays within
#: a few minutes (the notebooks' own defaults are for a user's session).
NOTEBOOK_ENV = {
    "AHV_NOTEBOOK_DURATION": "20",        # 02 (closed loop) and 05 (comparison) [s]
    "AHV_NOTEBOOK_RUNS": "1",             # 05: perturbed runs per controller
    "AHV_NOTEBOOK_TIMING": "0",           # 05: no numba timing of the laws
    "AHV_NOTEBOOK_CERT_DURATION": "10",   # 03: the run held against the bounds [s]
    "AHV_NOTEBOOK_MC_RUNS": "8",          # 04: Monte Carlo runs ...
    "AHV_NOTEBOOK_MC_DURATION": "5",      # ... of 5 s each
}
for _key, _value in NOTEBOOK_ENV.items():
    os.environ.setdefault(_key, _value)
os.environ.setdefault("MPLBACKEND", "Agg")

autosummary_generate = True
# Members defined in each module only: re-exports (``ahv_analysis.certify``, the old
# ``ahv_analysis.simulation.scenario`` path) are documented once, at home.
autodoc_default_options = {"members": True, "show-inheritance": False,
                           "ignore-module-all": True}
autodoc_typehints = "description"
autodoc_member_order = "bysource"
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_preprocess_types = False

html_theme = "alabaster"
html_title = f"ahv_analysis {__version__}"
html_static_path = []


def _copy_notebooks(app):
    target = HERE / "notebooks"
    if target.exists():
        shutil.rmtree(target)
    target.mkdir()
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        shutil.copy2(nb, target / nb.name)


def _escape(text):
    return "".join("\\" + ch if ch in "\\`*_|<>[]" else ch for ch in str(text))


def _coefficient_tables(app):
    """``docs/_generated/coefficients.md``: every shipped set, from the files themselves."""
    from ahv_analysis.model.parameters import available_parameter_sets, load_parameters

    default = load_parameters()
    lines = []
    for name in available_parameter_sets():
        pset = load_parameters(name)
        rows = pset.to_table()
        if name != default.name:
            rows = [r for r in rows
                    if (r["value"], r["source"]) != (default.coefficients[r["name"]].value,
                                                     default.coefficients[r["name"]].source)]
            intro = (f"Entries of `{name}` that differ from `{default.name}` "
                     f"({len(rows)}; the others are inherited).")
        else:
            intro = f"Every entry of `{name}` ({len(rows)} coefficients)."
        meta = tomllib.loads((ROOT / "ahv_analysis" / "model" / "data" / f"{name}.toml")
                             .read_text())["meta"]
        lines += [f"### Coefficient set `{name}`", "", _escape(meta.get("description", "")),
                  "",
                  intro, "",
                  "| name | value | unit | provenance | source | group |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| `{r['name']}` | {r['value']:.6g} | {_escape(r['unit'])} | "
                  f"{r['provenance']} | {_escape(r['source'])} | {r['group']} |"
                  for r in rows]
        lines.append("")
    out = HERE / "_generated"
    out.mkdir(exist_ok=True)
    (out / "coefficients.md").write_text("\n".join(lines))


def _command_help(app):
    """``docs/_generated/cli-<command>.md``: each subcommand's ``--help``, from the parser."""
    import argparse
    import os

    from ahv_analysis.cli import COMMANDS, build_parser

    os.environ["COLUMNS"] = "88"        # argparse wraps its help to this width
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = HERE / "_generated"
    out.mkdir(exist_ok=True)
    (out / "cli-main.md").write_text(f"```text\n{parser.format_help()}```\n")
    for name in COMMANDS:
        text = sub.choices[name].format_help()
        (out / f"cli-{name}.md").write_text(f"```text\n{text}```\n")


_GROUPS = {"model": "Model", "analysis": "Trim and linearisation",
           "controllers": "Scenario and closed loop", "simulation": "Fast path and Monte Carlo",
           "certify": "Certified bounds", "comparison": "Controller comparison",
           "reporting": "Verdicts on the paper's claims"}


def _public_api(app):
    """``docs/_generated/public-api.md``: ``ahv_analysis.__all__`` by subpackage, each
    name linked to the object at its home module (resolved, so a module move needs no
    edit here)."""
    import importlib

    import ahv_analysis

    groups = {}
    for name, (module_name, attribute) in ahv_analysis._EXPORTS.items():
        obj = getattr(importlib.import_module(module_name), attribute)
        home = getattr(obj, "__module__", module_name)
        groups.setdefault(module_name.split(".")[1], []).append((name, f"{home}.{attribute}"))
    lines = []
    for key, title in _GROUPS.items():
        if key not in groups:
            continue
        lines += [f"### {title}", "", "```{eval-rst}", ".. autosummary::", ""]
        lines += [f"   ~{target}" if name == target.rsplit(".", 1)[1] else f"   {target}"
                  for name, target in groups.pop(key)]
        lines += ["```", ""]
    if groups:
        raise RuntimeError(f"public API group(s) without a title: {sorted(groups)}")
    out = HERE / "_generated"
    out.mkdir(exist_ok=True)
    (out / "public-api.md").write_text("\n".join(lines))


def _skip_foreign(app, what, name, obj, skip, options):
    """Skip class attributes that are other libraries' functions (the ``ops`` tables
    hold ``math.sin``, ``sympy.sin``...): their docstrings are not ours to render."""
    module = getattr(obj, "__module__", None) or ""
    if what == "class" and callable(obj) and not module.startswith("ahv_analysis"):
        return True
    return skip


def setup(app):
    app.connect("autodoc-skip-member", _skip_foreign)
    app.connect("builder-inited", _copy_notebooks)
    app.connect("builder-inited", _coefficient_tables)
    app.connect("builder-inited", _command_help)
    app.connect("builder-inited", _public_api)
