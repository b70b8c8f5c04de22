"""Exit statuses of ``ahv-analysis``: one rule, defined here and nowhere else.

=====  ==================  ==============================================================
code   name                meaning
=====  ==================  ==============================================================
0      ``OK``              done; for a study (``montecarlo``, ``compare``,
                           ``robustness-map``): every run is accounted for, whatever the
                           runs' outcomes (a run stopped at a bound is data of the study)
1      ``STOPPED``         ``reproduce``: the single run stopped at a bound (written)
1      ``NOT_DOMINATED``   ``certify --from-run``: a certified bound is below the run's
2      ``REFUSED``         refused input (a flag, a file, a field, an ``--out``), said on
                           stderr before any long computation
3      ``RECHECK_FAILED``  ``certify --recheck``: the certificate fails its re-check
4      ``UNFINISHED``      a study could not finish (scheduler unreachable, no worker
                           for ``--connect-timeout`` s, a task lost); what is finished is
                           kept, ``--resume`` completes it
70     ``INTERNAL``        an unexpected error (a bug: the traceback is printed)
130    ``INTERRUPTED``     interrupted by SIGINT (Ctrl-C); a study keeps its chunks
143    ``TERMINATED``      ended by SIGTERM, handled as SIGINT (bookkeeping kept)
=====  ==================  ==============================================================
"""

import signal
from collections.abc import Callable
from types import FrameType
from typing import Any

__all__ = ["OK", "STOPPED", "NOT_DOMINATED", "REFUSED", "RECHECK_FAILED", "UNFINISHED",
           "INTERNAL", "INTERRUPTED", "TERMINATED", "EPILOG", "Terminated",
           "sigterm_as_interrupt"]

OK = 0
STOPPED = 1
NOT_DOMINATED = 1
REFUSED = 2
RECHECK_FAILED = 3
UNFINISHED = 4
INTERNAL = 70
INTERRUPTED = 128 + signal.SIGINT
TERMINATED = 128 + signal.SIGTERM

EPILOG = f"""exit status:
  {OK}    done; a study (montecarlo, compare) once every run is accounted for,
       whatever the runs' outcomes
  {STOPPED}    reproduce: the run stopped at a bound (results written);
       certify --from-run: a certified bound does not dominate the run
  {REFUSED}    refused input (flag, file, field, --out), before any long work
  {RECHECK_FAILED}    certify --recheck: the certificate fails its re-check
  {UNFINISHED}    a study could not finish (scheduler, workers); --resume completes it
  {INTERNAL}   unexpected error (traceback printed)
  {INTERRUPTED}  interrupted (SIGINT); a study keeps its finished chunks
  {TERMINATED}  ended by SIGTERM, handled as SIGINT"""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the process runs so that cleanup runs as for Ctrl-C."""


def _raise_terminated(signum, frame):
    raise Terminated()


def sigterm_as_interrupt() -> Callable[[int, FrameType | None], Any] | int | None:
    """Make SIGTERM raise :class:`Terminated` (a ``KeyboardInterrupt``) in the main thread.

    Returns the previous handler (for :func:`signal.signal`), or None when not in the
    main thread (where handlers cannot be installed).
    """
    try:
        return signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:
        return None
