"""The ``Examples`` sections of the most used public functions run as doctests.

Each example is short (runs of ``duration=1.0`` s); its outputs were checked
when written and are printed rounded so they are stable.  The API reference
(docs/api.md) shows the same examples.
"""
from __future__ import annotations

import doctest
import inspect

import pytest

import ahv_analysis

#: The public functions that carry an ``Examples`` section.
WITH_EXAMPLES = (
    "available_parameter_sets", "load_parameters", "perturb_parameters", "ahv_plant",
    "find_trim", "linearize_at_trim", "paper_scenario", "load_scenario",
    "build_closed_loop", "run_scenario", "simulate_fast", "fast_system",
    "fast_inputs", "default_envelope", "load_envelope",
)


def _function(name):
    obj = getattr(ahv_analysis, name)
    return getattr(obj, "__wrapped__", obj)  # functools caches keep the docstring


def run_examples(func, name):
    """Run the doctest examples of ``func``'s docstring; their ``TestResults``."""
    finder = doctest.DocTestFinder(recurse=False)
    tests = [t for t in finder.find(func, name, globs={}) if t.examples]
    runner = doctest.DocTestRunner(
        optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in tests:
        runner.run(test, out=lambda text: print(text, end=""))
    return runner.summarize(verbose=False)


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_examples_run(name):
    func = _function(name)
    doc = inspect.getdoc(func) or ""
    assert "Examples\n--------" in doc, f"{name} has no Examples section"
    result = run_examples(func, name)
    assert result.attempted > 0, f"{name}: no doctest examples found"
    assert result.failed == 0, f"{name}: {result.failed} example(s) failed (see above)"


def test_fifteen_functions_carry_examples():
    assert len(WITH_EXAMPLES) == 15
    assert set(WITH_EXAMPLES) <= set(ahv_analysis.__all__)


def test_a_wrong_example_output_is_counted_as_a_failure():
    def synthetic():
        """Two plus two.

        Examples
        --------
        >>> 2 + 2
        5
        """

    result = run_examples(synthetic, "synthetic")
    assert (result.failed, result.attempted) == (1, 1)
