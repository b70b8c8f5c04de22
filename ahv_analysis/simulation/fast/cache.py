"""The cache folder of the generated modules, and importing a module from it.

Apart from the code generator (:mod:`ahv_analysis.simulation.fast.codegen`), so that a
process that only runs modules generated elsewhere (a Monte Carlo worker, see
:mod:`ahv_analysis.simulation.fast.shipping`) finds and imports them without sympy.
See :mod:`ahv_analysis.simulation.fast` for where the cache is.
"""

import hashlib
import importlib.util
import os
import sys
import types
from pathlib import Path

from ahv_analysis.outputs import atomic_path

__all__ = ["atomic_write", "cache_dir", "import_module", "seal", "intact", "DamagedModule"]

#: The first line of a generated module: the SHA-256 of every line below it (first, so
#: that a truncated module keeps it).
_SEAL = "# ahv-analysis-sha256 "


class DamagedModule(ImportError):
    """A cached module whose text fails its seal, or that does not import: regenerate."""


def cache_dir() -> Path:
    """Folder of the generated modules (see the module docstring)."""
    root = os.environ.get("AHV_ANALYSIS_CACHE")
    if root:
        return Path(root) / "fast"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "ahv_analysis" / "fast"


def seal(text):
    """``text`` of a generated module with its seal appended (see :func:`intact`)."""
    return f"{_SEAL}{hashlib.sha256(text.encode()).hexdigest()}\n{text}"


def intact(path):
    """False when the module at ``path`` is sealed and its text no longer matches.

    A module written before seals existed (no seal line) is taken as intact here; it
    still has to import (:func:`import_module`).
    """
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError):
        return False
    first, _, body = text.partition("\n")
    if not first.startswith(_SEAL):
        return bool(text.strip())
    return hashlib.sha256(body.encode()).hexdigest() == first[len(_SEAL):].strip()
def atomic_write(path: str | os.PathLike[str], data: bytes | str, *,
                 mtime_ns: int | None = None) -> None:
    """Write ``data`` (bytes or str) to ``path`` under a temporary name, then rename it.

    A reader sees the old file or the whole new one, never part of it; an interruption
    (SIGINT, SIGTERM, an error) removes the temporary file.  ``mtime_ns`` sets the
    file's modification time [ns] before the rename.
    """
    with atomic_path(path, mtime_ns=mtime_ns) as tmp:
        if isinstance(data, str):
            tmp.write_text(data)
        else:
            tmp.write_bytes(data)


def import_module(path: Path) -> types.ModuleType:
    """Import a cached module (once per process); :class:`DamagedModule` if it is not
    sound (its seal fails, or importing it raises), so the caller writes it again."""
    name = f"ahv_fast_{path.stem}"
    if name in sys.modules:
        return sys.modules[name]
    if not intact(path):
        raise DamagedModule(f"cached module {str(path)!r} is damaged (its text does not "
                            "match its SHA-256 seal)")
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise DamagedModule(f"cached module {str(path)!r} does not import "
                            f"({type(exc).__name__}: {exc})") from exc
    return module
