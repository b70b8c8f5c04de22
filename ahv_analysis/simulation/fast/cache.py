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

__all__ = ["atomic_write", "cache_dir", "import_module"]


def cache_dir():
    """Folder of the generated modules (see the module docstring)."""
    root = os.environ.get("AHV_ANALYSIS_CACHE")
    if root:
        return Path(root) / "fast"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "ahv_analysis" / "fast"


def atomic_write(path, data, *, mtime_ns=None):
    """Write ``data`` (bytes or str) to ``path`` under a temporary name, then rename it.

    A reader sees the old file or the whole new one, never part of it; an interruption
    (SIGINT, SIGTERM, an error) removes the temporary file.  ``mtime_ns`` sets the
    file's modification time [ns] before the rename.
    """
    path = Path(path)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        if isinstance(data, str):
            tmp.write_text(data)
        else:
            tmp.write_bytes(data)
        if mtime_ns is not None:
            os.utime(tmp, ns=(mtime_ns, mtime_ns))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def import_module(path):
    name = f"ahv_fast_{path.stem}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
