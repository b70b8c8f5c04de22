"""The cache folder of the generated modules, and importing a module from it.

Apart from the code generator (:mod:`ahv_analysis.simulation.fast.codegen`), so that a
process that only runs modules generated elsewhere (a Monte Carlo worker, see
:mod:`ahv_analysis.simulation.fast.shipping`) finds and imports them without sympy.
See :mod:`ahv_analysis.simulation.fast` for where the cache is.
"""

import importlib.util
import os
import sys
from pathlib import Path

__all__ = ["cache_dir", "import_module"]


def cache_dir():
    """Folder of the generated modules (see the module docstring)."""
    root = os.environ.get("AHV_ANALYSIS_CACHE")
    if root:
        return Path(root) / "fast"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "ahv_analysis" / "fast"


def import_module(path):
    name = f"ahv_fast_{path.stem}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
