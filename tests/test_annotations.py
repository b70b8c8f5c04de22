"""How much of the public API is annotated (issue 20, item 6; docs/api.md).

The public callables are the functions of ``ahv_analysis.__all__`` and the public
methods (not properties, not dunders) of its classes, those defined in the package
(a class's own and those of its bases inside ``ahv_analysis``).  One is fully annotated
when every parameter but ``self``/``cls`` and its return carry an annotation, as
:func:`inspect.signature` reads them.  The modules listed for mypy in
``pyproject.toml`` are held to 95 %, and so is the whole ``__all__`` (every module
that defines a name of it is in that list).
"""

from __future__ import annotations

import inspect
import tomllib
from pathlib import Path

import ahv_analysis

ROOT = Path(__file__).resolve().parents[1]
TARGET = 0.95


def _checked_modules() -> set[str]:
    """The modules of ``[tool.mypy] files`` in pyproject.toml, as dotted names."""
    files = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]["files"]
    out = set()
    for name in files:
        if name.startswith("ahv_analysis/") and name.endswith(".py"):
            dotted = name[:-3].replace("/", ".")
            out.add(dotted.removesuffix(".__init__"))
    return out


def _public_callables() -> dict[str, object]:
    """``qualified name -> function`` for every public callable of ``__all__``."""
    out: dict[str, object] = {}
    for name in ahv_analysis.__all__:
        obj = getattr(ahv_analysis, name)
        if inspect.isclass(obj):
            for klass in obj.__mro__:
                if not klass.__module__.startswith("ahv_analysis"):
                    continue
                for attr, raw in vars(klass).items():
                    if attr.startswith("_") or isinstance(raw, property):
                        continue
                    func = raw.__func__ if isinstance(raw, (staticmethod, classmethod)) \
                        else raw
                    if inspect.isfunction(func):
                        out.setdefault(f"{name}.{attr}", func)
        elif inspect.isfunction(obj):
            out[name] = obj
    return out


def _fully_annotated(func) -> bool:
    sig = inspect.signature(func)
    params = [p for i, p in enumerate(sig.parameters.values())
              if not (i == 0 and p.name in ("self", "cls"))]
    return sig.return_annotation is not inspect.Signature.empty and all(
        p.annotation is not inspect.Parameter.empty for p in params)


def _fraction(callables: dict[str, object]) -> tuple[float, list[str]]:
    missing = sorted(k for k, f in callables.items() if not _fully_annotated(f))
    return 1.0 - len(missing) / len(callables), missing


def test_the_mypy_checked_modules_are_annotated():
    checked = _checked_modules()
    mine = {k: f for k, f in _public_callables().items() if f.__module__ in checked}
    # the scenario, the plant, the parameter sets, the trim and the linearisation at least
    assert len(mine) >= 20, sorted(mine)
    fraction, missing = _fraction(mine)
    print(f"\nannotated: {fraction:.1%} of {len(mine)} public callables of the modules "
          "mypy checks")
    assert fraction >= TARGET, missing


def test_the_whole_public_api_is_annotated():
    fraction, missing = _fraction(_public_callables())
    print(f"\nannotated: {fraction:.1%} of {len(_public_callables())} public callables "
          "of ahv_analysis.__all__")
    assert fraction >= TARGET, missing
