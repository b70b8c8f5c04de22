"""Performance functions and error transforms, eqs. (16)-(19), (38), (39), (49).

A performance (bound) function is ``beta(t) = (w0 - winf) exp(-tau t) + winf`` (16).
The tracking error ``e`` is kept inside ``|e| < beta`` through the normalized error
``e_nor = e / beta`` (38) and the tangent error ``e_tan = tan(pi e_nor / 2)`` (18),
(39), which grows without bound as ``|e_nor| -> 1``.

All functions take an ``ops`` namespace (:mod:`ahv_analysis.ops`) so that the laws
built on them run in floats, in sympy and in generated code alike.
"""

import dataclasses
import math
from typing import Any

from ahv_analysis.ops import NUMERIC

__all__ = [
    "PerformanceFunction",
    "bound",
    "bound_rate",
    "design_decay_rate",
    "normalized_error",
    "normalized_error_rate",
    "tangent_error",
    "tangent_error_rate",
    "inverse_tangent_error",
    "tangent_error_gain",
    "ErrorTransform",
    "TANGENT",
]


@dataclasses.dataclass(frozen=True)
class PerformanceFunction:
    """The bound function ``beta(t) = (w0 - winf) exp(-tau t) + winf``, eq. (16).

    Parameters
    ----------
    w0 : float
        Initial bound ``varpi_0`` (> ``winf``) [unit of the error].
    winf : float
        Final bound ``varpi_inf`` (> 0) [unit of the error].
    tau : float
        Decay rate (> 0) [1/s].
    """

    w0: float
    winf: float
    tau: float

    def __post_init__(self):
        for label in ("w0", "winf", "tau"):
            value = getattr(self, label)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ValueError(f"PerformanceFunction {label} = {value!r} must be a "
                                 "finite number")
        if not self.winf > 0.0:
            raise ValueError(f"PerformanceFunction winf = {self.winf!r} must be > 0")
        if not self.w0 > self.winf:
            raise ValueError(f"PerformanceFunction w0 = {self.w0!r} must be > winf = "
                             f"{self.winf!r} (eq. (16): the bound decays)")
        if not self.tau > 0.0:
            raise ValueError(f"PerformanceFunction tau = {self.tau!r} must be > 0")

    def value(self, t: Any, ops: Any = NUMERIC) -> Any:
        """``beta(t)``."""
        return bound(t, self.w0, self.winf, self.tau, ops)

    def rate(self, t, ops=NUMERIC):
        """``d beta / dt``."""
        return bound_rate(t, self.w0, self.winf, self.tau, ops)

    def convergence_time(self, precision):
        """Time after which ``beta < precision`` (Sect. 3.1): ``ln((w0-winf)/(p-winf))/tau``."""
        if not self.winf < precision < self.w0:
            raise ValueError(f"precision = {precision!r} must lie in (winf, w0) = "
                             f"({self.winf}, {self.w0})")
        return math.log((self.w0 - self.winf) / (precision - self.winf)) / self.tau

    def scaled(self, factor):
        """The same function with ``w0`` and ``winf`` multiplied by ``factor``."""
        return PerformanceFunction(self.w0 * factor, self.winf * factor, self.tau)


def bound(t: Any, w0: Any, winf: Any, tau: Any, ops: Any = NUMERIC) -> Any:
    """``beta(t) = (w0 - winf) exp(-tau t) + winf``, eq. (16) (no validation)."""
    return (w0 - winf) * ops.exp(-tau * t) + winf


def bound_rate(t, w0, winf, tau, ops=NUMERIC):
    """``d beta/dt = -tau (w0 - winf) exp(-tau t)``."""
    return -tau * (w0 - winf) * ops.exp(-tau * t)


def design_decay_rate(w0, winf, precision, convergence_time):
    """Smallest decay rate allowed by eq. (17) / Remark 3.

    ``tau > ln((w0 - winf) / (precision - winf)) / t_con`` guarantees that the bound
    falls below ``precision`` before ``convergence_time``.

    Parameters
    ----------
    w0 : float
        Initial bound (largest expected initial error).
    winf : float
        Final bound.
    precision : float
        Designated tracking precision ``varpi_des``.
    convergence_time : float
        Designated convergence time ``t_con`` [s].

    Returns
    -------
    float
        The lower limit of ``tau`` [1/s]; choose ``tau`` above it.

    Raises
    ------
    ValueError
        Unless ``0 < winf < precision < w0`` and ``convergence_time > 0``.
    """
    if not winf > 0.0:
        raise ValueError(f"winf = {winf!r} must be > 0")
    if not winf < precision:
        raise ValueError(f"winf = {winf!r} must be < precision = {precision!r} "
                         "(Remark 3: varpi_inf < varpi_des)")
    if not precision < w0:
        raise ValueError(f"precision = {precision!r} must be < w0 = {w0!r} "
                         "(Remark 3: varpi_des < varpi_0)")
    if not convergence_time > 0.0:
        raise ValueError(f"convergence_time = {convergence_time!r} s must be > 0")
    return math.log((w0 - winf) / (precision - winf)) / convergence_time


def normalized_error(e, beta):
    """``e_nor = e / beta``, eq. (38)."""
    return e / beta


def normalized_error_rate(e_dot, e_nor, beta, beta_dot):
    """``d e_nor/dt = (e_dot - beta_dot e_nor) / beta``, eqs. (40), (47), (55)."""
    return (e_dot - beta_dot * e_nor) / beta


def tangent_error(e_nor, ops=NUMERIC):
    """``e_tan = tan(pi e_nor / 2)``, eqs. (18), (39); defined for ``|e_nor| < 1``."""
    return ops.tan(0.5 * ops.pi * e_nor)


def tangent_error_rate(e_nor, e_nor_dot, ops=NUMERIC):
    """``d e_tan/dt = pi e_nor_dot / (2 cos^2(pi e_nor / 2))``, eqs. (19), (49)."""
    return 0.5 * ops.pi * e_nor_dot / ops.cos(0.5 * ops.pi * e_nor) ** 2


def inverse_tangent_error(e_tan, ops=NUMERIC):
    """``e_nor = 2 arctan(e_tan) / pi``, the inverse of :func:`tangent_error`."""
    return 2.0 * ops.atan(e_tan) / ops.pi


def tangent_error_gain(e_nor, beta, ops=NUMERIC):
    """``d e_tan / d e = pi (1 + e_tan^2) / (2 beta)`` (``Upsilon_V`` of eq. (26))."""
    e_tan = tangent_error(e_nor, ops)
    return ops.pi * (1.0 + e_tan * e_tan) / (2.0 * beta)


@dataclasses.dataclass(frozen=True)
class ErrorTransform:
    """An error transformation of prescribed-performance control.

    Attributes
    ----------
    name : str
        Suffix of the transformed-error signals (``"tan"`` gives ``e_V_tan``).
    value : callable
        ``value(e_nor, ops)``: odd, increasing, unbounded as ``|e_nor| -> 1``.
    gain : callable
        ``gain(e_nor, beta, ops)``: derivative of the transformed error with respect
        to the error ``e = beta e_nor``.
    """

    name: str
    value: object
    gain: object


TANGENT = ErrorTransform("tan", tangent_error, tangent_error_gain)
