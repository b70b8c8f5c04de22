"""Docstring coverage of the public API, in the manner of python-control's
docstring test: every public function of ``ahv_analysis.__all__`` and every
public method defined in a public class documents each parameter of its
signature in a numpydoc ``Parameters`` section, and has a ``Returns`` (or
``Yields``) section unless it returns None (see docs/api.md for the API
reference these docstrings feed).
"""
from __future__ import annotations

import ast
import inspect
import re
import textwrap

import ahv_analysis

_SECTION = re.compile(r"^(\w[\w ]*)\n-{3,}\s*$", re.MULTILINE)


def _sections(doc: str) -> dict[str, str]:
    """Split a numpydoc docstring into {section title: body}."""
    doc = inspect.cleandoc(doc)
    out: dict[str, str] = {}
    matches = list(_SECTION.finditer(doc))
    for i, m in enumerate(matches):
        end = matches[i + 1].start() if i + 1 < len(matches) else len(doc)
        out[m.group(1).strip()] = doc[m.end():end]
    return out


def _documented_names(body: str) -> set[str]:
    """Names on the unindented lines ``name : type`` / ``a, b : type`` of a section."""
    names: set[str] = set()
    for line in body.splitlines():
        if not line or line[0].isspace():
            continue
        head = line.split(":", 1)[0]
        for part in head.split(","):
            part = part.strip().lstrip("*")
            if part:
                names.add(part)
    return names


def _returns_value(func) -> bool:
    """True if the function's annotation or source says it returns a value."""
    try:
        ann = inspect.signature(func).return_annotation
    except (TypeError, ValueError):
        ann = inspect.Signature.empty
    if ann is not inspect.Signature.empty:
        return ann not in (None, "None")
    try:
        src = textwrap.dedent(inspect.getsource(func))
    except (OSError, TypeError):
        return True
    tree = ast.parse(src)
    top = tree.body[0]
    for node in ast.walk(top):
        if isinstance(node, (ast.Yield, ast.YieldFrom)):
            return True
        if isinstance(node, ast.Return) and node.value is not None:
            if not (isinstance(node.value, ast.Constant) and node.value.value is None):
                return True
    return False


def docstring_problems(func, name: str) -> list[str]:
    """What is missing from ``func``'s docstring (empty list if nothing)."""
    doc = inspect.getdoc(func)
    if not doc:
        return [f"{name}: no docstring"]
    secs = _sections(doc)
    problems = []
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        sig = None
    wanted = []
    if sig is not None:
        for p in sig.parameters.values():
            if p.name in ("self", "cls"):
                continue
            if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                continue
            wanted.append(p.name)
    if wanted:
        documented = _documented_names(secs.get("Parameters", ""))
        missing = [n for n in wanted if n not in documented]
        if missing:
            problems.append(f"{name}: parameters not documented: {', '.join(missing)}")
    if _returns_value(func) and not ("Returns" in secs or "Yields" in secs):
        problems.append(f"{name}: no Returns section")
    return problems


def public_callables():
    """(qualified name, callable) for every function and public method in __all__."""
    out = []
    for name in ahv_analysis.__all__:
        obj = getattr(ahv_analysis, name)
        if inspect.isfunction(obj):
            out.append((name, obj))
        elif inspect.isclass(obj):
            for attr, value in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(value, (staticmethod, classmethod)):
                    value = value.__func__
                if inspect.isfunction(value):
                    out.append((f"{name}.{attr}", value))
    return out


def test_every_public_callable_documents_parameters_and_return():
    callables = public_callables()
    # The package exports functions and classes with methods; an empty scan
    # would make this test pass vacuously.
    assert len(callables) > 40
    problems = [p for name, f in callables for p in docstring_problems(f, name)]
    assert not problems, (
        f"{len(problems)} docstring problems:\n" + "\n".join(problems))


def test_the_check_reports_an_undocumented_parameter_and_missing_returns():
    def synthetic(a, b, *args, **kwargs):
        """Add two numbers.

        Parameters
        ----------
        a : float
            First term.
        """
        return a + b

    assert docstring_problems(synthetic, "synthetic") == [
        "synthetic: parameters not documented: b",
        "synthetic: no Returns section",
    ]

    def quiet(x) -> None:
        """Do nothing.

        Parameters
        ----------
        x : int
            Ignored.
        """

    assert docstring_problems(quiet, "quiet") == []


def test_the_check_reads_the_source_when_there_is_no_annotation():
    def generator(n):
        """Count.

        Parameters
        ----------
        n : int
            How far.
        """
        yield from range(n)

    def procedure(items):
        """Clear a list.

        Parameters
        ----------
        items : list
            Cleared in place.
        """
        items.clear()
        return

    assert docstring_problems(generator, "generator") == ["generator: no Returns section"]
    assert docstring_problems(procedure, "procedure") == []
