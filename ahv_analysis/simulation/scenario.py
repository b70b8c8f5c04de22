"""The scenario now lives in :mod:`ahv_analysis.controllers.scenario`.

It moved below the simulation layer so that the closed loop and the simulation read it
without an import running back up; this name stays so that existing user code keeps
working (nothing inside the package imports it).
"""

from ahv_analysis.controllers.scenario import *  # noqa: F401,F403
from ahv_analysis.controllers.scenario import __all__  # noqa: F401
