"""Atmosphere: the model's exponential density and the 1976 U.S. Standard Atmosphere.

The control-oriented model uses its own exponential density fit (Parker et al. 2007),
``rho = rho0 exp(-(h - h0)/hs)``.  Temperature and speed of sound, needed for the Mach
number and for the choking limit, come from the 1976 U.S. Standard Atmosphere.

:func:`temperature` is a closed form of the standard's layers (geopotential altitude,
linear lapse rates), written with an ``ops`` namespace so that the same code runs in
floats, in sympy and in the compiled fast path.  :func:`standard_atmosphere` is the
reference: the maintained ``ambiance`` package (ICAO 1993, identical to the 1976
standard below 80 km); the tests hold the closed form against it.

Units: altitude in ft, temperature in K (the standard's own unit), speed in ft/s.
"""

import numpy as np

from ahv_analysis.ops import NUMERIC

__all__ = [
    "FT_TO_M",
    "R_AIR",
    "density",
    "temperature",
    "speed_of_sound",
    "standard_atmosphere",
    "MAX_ALTITUDE_FT",
]

FT_TO_M = 0.3048
R_AIR = 287.05287          # J/(kg K), 1976 U.S. Standard Atmosphere
GAMMA_AIR = 1.4
EARTH_RADIUS_M = 6356766.0  # m, radius used by the standard for geopotential altitude
# (base geopotential altitude [m], base temperature [K], lapse rate [K/m])
_LAYERS = (
    (0.0, 288.15, -0.0065),
    (11000.0, 216.65, 0.0),
    (20000.0, 216.65, 0.001),
    (32000.0, 228.65, 0.0028),
    (47000.0, 270.65, 0.0),
    (51000.0, 270.65, -0.0028),
    (71000.0, 214.65, -0.002),
)
MAX_ALTITUDE_FT = 86000.0 / FT_TO_M


def density(h, c, ops=NUMERIC):
    """Air density of the model's exponential fit.

    Parameters
    ----------
    h : float
        Altitude [ft].
    c : mapping
        Coefficients ``rho0`` [slug/ft^3], ``h0`` [ft], ``hs`` [ft].

    Returns
    -------
    float
        Density [slug/ft^3].
    """
    return c["rho0"] * ops.exp(-(h - c["h0"]) / c["hs"])


def temperature(h, ops=NUMERIC):
    """Static temperature of the 1976 U.S. Standard Atmosphere (closed form).

    Parameters
    ----------
    h : float
        Geometric altitude [ft], 0 to 282,152 ft (86 km).

    Returns
    -------
    float
        Temperature [K].
    """
    z = h * FT_TO_M
    geo = EARTH_RADIUS_M * z / (EARTH_RADIUS_M + z)
    # Piecewise from the lowest layer upward: each layer takes over above its base.
    value = _LAYERS[0][1] + _LAYERS[0][2] * (geo - _LAYERS[0][0])
    for base, t_base, lapse in _LAYERS[1:]:
        value = ops.where(ops.lt(geo, base), value, t_base + lapse * (geo - base))
    return value


def speed_of_sound(h, ops=NUMERIC):
    """Speed of sound of the 1976 U.S. Standard Atmosphere [ft/s] at altitude ``h`` [ft]."""
    return ops.sqrt(GAMMA_AIR * R_AIR * temperature(h, ops)) / FT_TO_M


def standard_atmosphere(h):
    """Reference temperature [K] and speed of sound [ft/s] from ``ambiance``.

    Parameters
    ----------
    h : float or array_like
        Geometric altitude [ft], 0 to 262,467 ft (ambiance's 80 km limit).

    Returns
    -------
    tuple of ndarray
        ``(temperature_K, speed_of_sound_ftps)``.
    """
    from ambiance import Atmosphere

    h = np.atleast_1d(np.asarray(h, dtype=float))
    if np.any(h < 0.0) or np.any(h > 80000.0 / FT_TO_M):
        raise ValueError(f"altitude h = {h} ft is outside ambiance's range 0..262467 ft")
    atm = Atmosphere(h * FT_TO_M)
    return atm.temperature, atm.speed_of_sound / FT_TO_M
