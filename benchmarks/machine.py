"""What the benchmarks record of the machine they ran on (the ``machine`` key)."""

import os
import platform


def machine_record():
    """``{"platform", "processor", "cpu_count", "python", "numba"}`` of this machine."""
    import numba

    return {"platform": platform.platform(), "processor": platform.processor(),
            "cpu_count": os.cpu_count(), "python": platform.python_version(),
            "numba": numba.__version__}
