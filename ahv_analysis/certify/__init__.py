"""Certified bounds over a stated hypothesis: brackets, the lambda chain, the certificate.

* :mod:`~ahv_analysis.certify.hypothesis` -- the hypothesis box (an :class:`Envelope`) as
  data;
* :mod:`~ahv_analysis.certify.flight_check` -- whether and when a flight leaves it
  (:func:`check_run`), and :func:`compare_with_run`;
* :mod:`~ahv_analysis.certify.bounds` -- ``[found, certified]`` brackets (LP + search,
  ``arb`` branch-and-bound);
* :mod:`~ahv_analysis.certify.chain` -- eqs. (33), (44), (45), (49), (52)-(54), (59), (60);
* :mod:`~ahv_analysis.certify.certificate` -- the record, :class:`Certificate`;
* :mod:`~ahv_analysis.certify.compute` -- its computation, :func:`certify`;
* :mod:`~ahv_analysis.certify.recheck` -- its re-check, :func:`recheck_certificate`.
"""

from ahv_analysis.certify.certificate import Certificate
from ahv_analysis.certify.compute import certify
from ahv_analysis.certify.flight_check import check_run, compare_with_run
from ahv_analysis.certify.hypothesis import Envelope, default_envelope, load_envelope
from ahv_analysis.certify.recheck import recheck_certificate

__all__ = ["Certificate", "Envelope", "certify", "check_run", "compare_with_run",
           "default_envelope", "load_envelope", "recheck_certificate"]
