"""ahv_analysis: flexible air-breathing hypersonic vehicle model and flight control.

Quick map:

* :mod:`ahv_analysis.model` — parameter sets, atmosphere, propulsion, the equations
  (:mod:`~ahv_analysis.model.dynamics`) and the python-control plant block.
* :mod:`ahv_analysis.analysis` — trim, linearisation, envelope sweeps.
* :mod:`ahv_analysis.controllers` — performance functions, references, the velocity and
  altitude laws of An et al. (2020), the closed loop.
* :mod:`ahv_analysis.simulation` — scenarios, the compiled fast path, Monte Carlo.
* :mod:`ahv_analysis.symbolic`, :mod:`ahv_analysis.certify` — the proof's expressions
  and their certified bounds.
"""

__version__ = "0.1.0"
