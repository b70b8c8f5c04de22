"""Where the model's equations are defined, and what left that domain when they fail.

The equations of :mod:`ahv_analysis.model.dynamics` are evaluated with ``math`` in the
reference path, so a state outside their domain raises a bare ``ValueError: math domain
error`` (a square root or an inverse cosine of an impossible argument).  This module
names the quantity instead: :func:`domain_violation` checks the conditions the model
needs, in the order the equations meet them, and :func:`explain_domain_error` turns a
failure into a message with the quantity, its value and the flight condition.

Conditions:

* the altitude lies in the 1976 standard atmosphere's range ``[0, MAX_ALTITUDE_FT]``;
* for the Rayleigh / oblique-shock choking model: the free stream is supersonic
  (Mach > 1), the forebody deflection ``theta = ramp_angle + alpha`` is positive (a
  compression) and below the shock-detachment angle at that Mach number
  (:func:`~ahv_analysis.model.propulsion.shock_detached`).
"""

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ahv_analysis.model.atmosphere import MAX_ALTITUDE_FT, speed_of_sound
from ahv_analysis.model.propulsion import shock_detached

__all__ = ["domain_violation", "explain_domain_error"]


def domain_violation(V: float, h: float, alpha: float, c: Mapping[str, Any]) -> str | None:
    """The first condition of the model that ``(V, h, alpha)`` breaks, or ``None``.

    Parameters
    ----------
    V, h, alpha : float
        Velocity [ft/s], altitude [ft], angle of attack [rad].
    c : mapping
        Plant parameters (``ramp_angle`` [rad], ``gamma_inlet`` and ``choking`` for the
        choking model; without them, or with a constant or tabulated limit, only the
        atmosphere is checked).

    Returns
    -------
    str or None
        The quantity, its value and the rule it breaks.
    """
    if not 0.0 <= h <= MAX_ALTITUDE_FT:
        return (f"altitude h = {h:g} ft is outside the standard atmosphere's "
                f"[0, {MAX_ALTITUDE_FT:.0f}] ft")
    mach = V / float(speed_of_sound(h))
    choking = c.get("choking")
    if "ramp_angle" not in c or getattr(choking, "kind", "rayleigh") != "rayleigh":
        return None       # a constant or tabulated limit has no shock to detach
    theta = c["ramp_angle"] + alpha
    if not mach > 1.0:
        return (f"free-stream Mach = {mach:.4g} is not supersonic (the choking model's "
                "oblique shock needs Mach > 1)")
    if not theta > 0.0:
        return (f"forebody deflection theta = ramp_angle + alpha = "
                f"{math.degrees(theta):.3g} deg is not > 0 (no compression shock) at "
                f"Mach {mach:.4g}")
    if shock_detached(mach, theta, c["gamma_inlet"]):
        return (f"forebody deflection theta = ramp_angle + alpha = "
                f"{math.degrees(theta):.3g} deg is beyond the shock-detachment angle at "
                f"Mach {mach:.4g} (no attached oblique shock for the choking model)")
    return None


def explain_domain_error(exc: BaseException, x: Sequence[float] | np.ndarray, c: Mapping[str, Any],
                         *, where: str = "") -> str:
    """A message for a failure ``exc`` of the equations at plant state ``x``.

    Parameters
    ----------
    exc : Exception
        What the equations raised.
    x : sequence of float
        Plant state (``V, h, gamma, alpha, ...``, :data:`~ahv_analysis.model.dynamics.STATES`).
    c : mapping
        Plant parameters.
    where : str, optional
        What the state is (e.g. "a point the trim evaluated", "the last accepted step
        at t = 12.3 s"), added to the flight condition.
    """
    V, h, alpha = float(x[0]), float(x[1]), float(x[3])
    condition = (f"at V = {V:g} ft/s, h = {h:g} ft, alpha = {math.degrees(alpha):.3g} deg"
                 + (f" ({where})" if where else ""))
    try:
        found = domain_violation(V, h, alpha, c)
    except (ValueError, ArithmeticError):
        found = None
    if found is not None:
        return f"{found} {condition}"
    return f"the model's equations left their domain ({type(exc).__name__}: {exc}) {condition}"
