"""ahv_analysis: flexible air-breathing hypersonic vehicle model and flight control.

The names a user needs are importable from the package itself::

    from ahv_analysis import ahv_plant, find_trim, linearize_at_trim
    from ahv_analysis import paper_scenario, run_scenario, simulate_fast

They are loaded on first use (PEP 562 ``__getattr__``), so ``import ahv_analysis`` and
``ahv-analysis --help`` do not pay for python-control, SciPy, sympy or numba.  Each name
is the object of its home module (``ahv_analysis.find_trim is
ahv_analysis.analysis.trim.find_trim``); the documentation's API reference lists them.

Quick map of the subpackages:

* :mod:`ahv_analysis.model` -- parameter sets, atmosphere, propulsion, the equations
  (:mod:`~ahv_analysis.model.dynamics`) and the python-control plant block.
* :mod:`ahv_analysis.analysis` -- trim, linearisation, envelope sweeps.
* :mod:`ahv_analysis.controllers` -- performance functions, references, the velocity and
  altitude laws of An et al. (2020), scenarios, the closed loop.
* :mod:`ahv_analysis.simulation` -- flying a run (:mod:`~ahv_analysis.simulation.run`,
  both engines' runs), the compiled fast path, Monte Carlo.
* :mod:`ahv_analysis.symbolic`, :mod:`ahv_analysis.certify` -- the proof's expressions
  and their certified bounds.
* :mod:`ahv_analysis.baselines`, :mod:`ahv_analysis.comparison` -- baseline controllers
  and the comparison study.
* :mod:`ahv_analysis.reporting` -- figures, summaries, the verdicts on the paper's claims.

The certificate function is exported as :func:`certify_envelope`: the attribute
``ahv_analysis.certify`` is the subpackage (Python sets it when the subpackage is
imported), so a function of the same name would be shadowed.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ahv_analysis._version import __version__

# public name -> (home module, name there)
_EXPORTS: dict[str, tuple[str, str]] = {
    # model
    "ahv_plant": ("ahv_analysis.model.plant", "ahv_plant"),
    "load_parameters": ("ahv_analysis.model.parameters", "load_parameters"),
    "perturb_parameters": ("ahv_analysis.model.parameters", "perturb_parameters"),
    "available_parameter_sets": ("ahv_analysis.model.parameters",
                                 "available_parameter_sets"),
    "ParameterSet": ("ahv_analysis.model.parameters", "ParameterSet"),
    # analysis
    "find_trim": ("ahv_analysis.analysis.trim", "find_trim"),
    "TrimResult": ("ahv_analysis.analysis.trim", "TrimResult"),
    "linearize_at_trim": ("ahv_analysis.analysis.linearize", "linearize_at_trim"),
    "Linearization": ("ahv_analysis.analysis.linearize", "Linearization"),
    # scenario and closed loop
    "Scenario": ("ahv_analysis.controllers.scenario", "Scenario"),
    "paper_scenario": ("ahv_analysis.controllers.scenario", "paper_scenario"),
    "load_scenario": ("ahv_analysis.controllers.scenario", "load_scenario"),
    "build_closed_loop": ("ahv_analysis.controllers.closedloop", "build_closed_loop"),
    "simulate": ("ahv_analysis.simulation.reference", "simulate"),
    "run_scenario": ("ahv_analysis.simulation.run", "run_scenario"),
    "ClosedLoop": ("ahv_analysis.controllers.result", "ClosedLoop"),
    "RunResult": ("ahv_analysis.controllers.result", "RunResult"),
    # fast path
    "simulate_fast": ("ahv_analysis.simulation.fast", "simulate_fast"),
    "fast_system": ("ahv_analysis.simulation.fast", "fast_system"),
    "fast_inputs": ("ahv_analysis.simulation.fast", "fast_inputs"),
    "FastSystem": ("ahv_analysis.simulation.fast", "FastSystem"),
    # certified bounds
    "certify_envelope": ("ahv_analysis.certify.compute", "certify"),
    "Certificate": ("ahv_analysis.certify.certificate", "Certificate"),
    "recheck_certificate": ("ahv_analysis.certify.recheck", "recheck_certificate"),
    "compare_with_run": ("ahv_analysis.certify.flight_check", "compare_with_run"),
    "Envelope": ("ahv_analysis.certify.hypothesis", "Envelope"),
    "default_envelope": ("ahv_analysis.certify.hypothesis", "default_envelope"),
    "load_envelope": ("ahv_analysis.certify.hypothesis", "load_envelope"),
    "check_run": ("ahv_analysis.certify.flight_check", "check_run"),
    # Monte Carlo
    "run_montecarlo": ("ahv_analysis.simulation.montecarlo", "run_montecarlo"),
    "read_study": ("ahv_analysis.simulation.montecarlo", "read_study"),
    "StudyResult": ("ahv_analysis.simulation.montecarlo", "StudyResult"),
    # comparison
    "run_comparison": ("ahv_analysis.comparison.study", "run_comparison"),
    "write_comparison": ("ahv_analysis.comparison.study", "write_comparison"),
    "ComparisonResult": ("ahv_analysis.comparison.study", "ComparisonResult"),
    # verdicts on the paper's claims
    "claim_verdicts": ("ahv_analysis.reporting.verdicts", "claim_verdicts"),
}

__all__ = [
    "__version__", "ahv_plant", "load_parameters", "perturb_parameters",
    "available_parameter_sets", "ParameterSet", "find_trim", "TrimResult",
    "linearize_at_trim", "Linearization", "Scenario", "paper_scenario", "load_scenario",
    "build_closed_loop", "simulate", "run_scenario", "ClosedLoop", "RunResult",
    "simulate_fast", "fast_system", "fast_inputs", "FastSystem", "certify_envelope",
    "Certificate", "recheck_certificate", "compare_with_run", "Envelope",
    "default_envelope", "load_envelope", "check_run", "run_montecarlo", "read_study",
    "StudyResult", "run_comparison", "write_comparison", "ComparisonResult",
    "claim_verdicts",
]

if TYPE_CHECKING:  # static checkers and IDEs see the real objects
    from ahv_analysis.analysis.linearize import Linearization, linearize_at_trim
    from ahv_analysis.analysis.trim import TrimResult, find_trim
    from ahv_analysis.certify.certificate import Certificate
    from ahv_analysis.certify.compute import certify as certify_envelope
    from ahv_analysis.certify.flight_check import check_run, compare_with_run
    from ahv_analysis.certify.hypothesis import Envelope, default_envelope, load_envelope
    from ahv_analysis.certify.recheck import recheck_certificate
    from ahv_analysis.comparison.study import (ComparisonResult, run_comparison,
                                               write_comparison)
    from ahv_analysis.controllers.closedloop import build_closed_loop
    from ahv_analysis.controllers.result import ClosedLoop, RunResult
    from ahv_analysis.controllers.scenario import Scenario, load_scenario, paper_scenario
    from ahv_analysis.model.parameters import (ParameterSet, available_parameter_sets,
                                               load_parameters, perturb_parameters)
    from ahv_analysis.model.plant import ahv_plant
    from ahv_analysis.reporting.verdicts import claim_verdicts
    from ahv_analysis.simulation.fast import (FastSystem, fast_inputs, fast_system,
                                              simulate_fast)
    from ahv_analysis.simulation.montecarlo import StudyResult, read_study, run_montecarlo
    from ahv_analysis.simulation.reference import simulate
    from ahv_analysis.simulation.run import run_scenario


def __getattr__(name: str) -> Any:
    try:
        module_name, attribute = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'ahv_analysis' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module_name), attribute)
    globals()[name] = value       # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
