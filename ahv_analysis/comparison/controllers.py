"""The controllers of the comparison, by name: see :mod:`ahv_analysis.baselines.registry`.

The registry sits with the baselines, below the simulation layer, so that a Monte Carlo
study of a named controller needs no import from the comparison; this name stays so that
existing user code keeps working (nothing inside the package imports it).
"""

from ahv_analysis.baselines.registry import *  # noqa: F401,F403
from ahv_analysis.baselines.registry import __all__  # noqa: F401
