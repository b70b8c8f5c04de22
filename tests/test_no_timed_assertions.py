"""No test compares a wall time with a limit (issue 22, item 7).

A timed assertion fails on a busy machine and passes on a quiet one: speed is measured
in ``benchmarks/`` (``--json``), and a test that guards against a hang asserts the
outcome (status, reason) with a timeout only as a guard (a subprocess's ``timeout=``,
a polling deadline that raises).  This test reads every test module's syntax tree and
lists each ``assert`` with an ordering comparison (``<``, ``<=``, ``>``, ``>=``) one of
whose sides is a clock reading (``time.perf_counter()``, ``time.monotonic()``,
``time.time()``, ...), a name assigned from one (``elapsed = time.monotonic() -
start``), or a wall time read from a result (``wall_time``, ``elapsed`` in a key or an
attribute).
"""

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent
CLOCKS = {"perf_counter", "perf_counter_ns", "monotonic", "monotonic_ns", "time",
          "time_ns", "process_time", "process_time_ns"}
WALL_WORDS = ("wall_time", "elapsed")
ORDERING = (ast.Lt, ast.LtE, ast.Gt, ast.GtE)


def _is_clock(node):
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    if isinstance(f, ast.Attribute):
        return f.attr in CLOCKS and isinstance(f.value, ast.Name) and f.value.id == "time"
    return isinstance(f, ast.Name) and f.id in CLOCKS - {"time"}


def _from_clock(node, timed):
    """An expression computed from a clock reading or a name assigned from one."""
    return any(_is_clock(sub) or (isinstance(sub, ast.Name) and sub.id in timed)
               for sub in ast.walk(node))


def _timed_side(node, timed):
    """A side of a comparison that is a wall time (arithmetic on one included)."""
    if _is_clock(node) or (isinstance(node, ast.Name) and node.id in timed):
        return True
    if isinstance(node, ast.Attribute):
        return any(w in node.attr for w in WALL_WORDS)
    if isinstance(node, ast.Subscript):
        key = node.slice
        return isinstance(key, ast.Constant) and isinstance(key.value, str) and \
            any(w in key.value for w in WALL_WORDS)
    if isinstance(node, ast.BinOp):
        return _timed_side(node.left, timed) or _timed_side(node.right, timed)
    if isinstance(node, ast.UnaryOp):
        return _timed_side(node.operand, timed)
    return False


def timed_assertions(source, filename="<test>"):
    """``(line, text)`` of every assertion comparing a wall time with a limit."""
    tree = ast.parse(source, filename)
    timed = set()
    changed = True
    while changed:                       # names assigned from clocks, transitively
        changed = False
        for node in ast.walk(tree):
            if isinstance(node, (ast.Assign, ast.AugAssign, ast.AnnAssign)) and \
                    node.value is not None and _from_clock(node.value, timed):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                for target in targets:
                    for name in ast.walk(target):
                        if isinstance(name, ast.Name) and name.id not in timed:
                            timed.add(name.id)
                            changed = True
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Assert):
            continue
        for cmp in ast.walk(node.test):
            if isinstance(cmp, ast.Compare) and any(isinstance(op, ORDERING)
                                                    for op in cmp.ops):
                if any(_timed_side(side, timed) for side in [cmp.left, *cmp.comparators]):
                    found.append((node.lineno, ast.get_source_segment(source, node)))
                    break
    return found


def test_the_scanner_finds_a_timed_assertion():
    sample = ("import time\n"
              "def test_x():\n"
              "    start = time.monotonic()\n"
              "    run()\n"
              "    elapsed = time.monotonic() - start\n"
              "    assert code == 0\n"
              "    assert elapsed < 5.0\n"
              # (split so that a plain text search of the suite for timed asserts
              # does not take this sample for one)
              "    assert time.perf_" "counter() - start <= 60\n"
              "    assert summary['wall_time_s'] < 10\n"
              "    assert result.wall_time_s > 0 and n < 3\n"
              "    assert 1.0 < m['first_breach_V_s'] < 2.0\n"
              "    assert {'wall_time_s'} <= set(study)\n")
    lines = [line for line, _ in timed_assertions(sample)]
    assert lines == [7, 8, 9, 10]


def test_no_test_module_asserts_a_wall_time_against_a_limit():
    found = []
    for path in sorted(TESTS.rglob("*.py")):
        if path.name == Path(__file__).name:
            continue
        for line, text in timed_assertions(path.read_text(), str(path)):
            found.append(f"{path.relative_to(TESTS)}:{line}: {text}")
    assert found == [], "\n".join(found)
