"""Rigorous bounds of the closure's linear parts: the elastic modes and the command filters.

The elastic modes are damped oscillators (6): :func:`oscillator_gains` gives the exact
peak-to-peak gains of position, rate and acceleration (the L1 norms of the impulse
responses, in closed form over half periods, :func:`damped_cosine_l1`), and
:func:`free_response_bound` the free response from an initial state.  The second-order
command filters' exact ranges, over the whole flight or a time window, are
:func:`filter_ranges`.  All in ``arb`` balls with outward rounding; the closure
(:mod:`ahv_analysis.certify.closure`) uses them for its ``eta`` and ``h``/``V`` boxes
(``docs/certificate-closure.md``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from flint import arb

from ahv_analysis.certify.interval import lower_float, upper_float

__all__ = ["oscillator_gains", "damped_cosine_l1", "free_response_bound", "filter_ranges",
           "filter_acceleration_range"]

def damped_cosine_l1(sigma: float | arb, wd: float | arb, a: float | arb,
                     b: float | arb) -> arb:
    """``int_0^inf |exp(-sigma t) (a cos(wd t) + b sin(wd t))| dt`` as an ``arb`` ball.

    The integrand is ``R exp(-sigma t) cos(wd t - theta)``; between consecutive zeros
    (half periods ``pi / wd`` apart after the first) the integral has the closed
    form of :func:`_segment`, and each half period is the previous one times
    ``q = exp(-sigma pi / wd)``, so the sum is geometric.

    Parameters
    ----------
    sigma, wd : float or arb
        Decay rate (> 0) and damped frequency (> 0) [1/s].
    a, b : float or arb
    """
    sigma, wd, a, b = (x if isinstance(x, arb) else arb(x) for x in (sigma, wd, a, b))
    pi = arb.pi()
    r = (a * a + b * b).sqrt()
    if r == 0:
        return arb(0)
    theta = arb.atan2(b, a)
    half = pi / wd
    q = (-sigma * half).exp()
    # zeros of cos(wd t - theta) at wd t = pi/2 + theta + k pi; the first one after 0 lies
    # in (0, pi / wd]; when rounding leaves two candidates, both decompositions are
    # bounded and the larger kept (the true one is among them)
    k0 = math.floor(-float(((pi / 2 + theta) / pi).mid()))
    best = None
    for k in (k0 - 1, k0, k0 + 1, k0 + 2):
        t1 = (pi / 2 + theta + k * pi) / wd
        if not (t1.upper() > 0 and t1.lower() <= half.upper()):
            continue
        first = abs(_segment(sigma, wd, r, theta, arb(0), t1))
        second = abs(_segment(sigma, wd, r, theta, t1, t1 + half))
        total = first + second / (1 - q)
        if best is None or total.upper() > best.upper():
            best = total
    if best is None:
        raise ValueError("damped_cosine_l1: no zero found in the first half period")
    return best


def _segment(sigma, wd, r, theta, t0, t1):
    """``int_t0^t1 r exp(-sigma t) cos(wd t - theta) dt`` in closed form."""
    def prim(t):
        c, s = (wd * t - theta).cos(), (wd * t - theta).sin()
        return r * (-sigma * t).exp() * (wd * s - sigma * c) / (sigma * sigma + wd * wd)
    return prim(t1) - prim(t0)


def oscillator_gains(zeta: float, omega: float) -> dict[str, arb]:
    """Peak-to-peak (L1) gains of ``x'' + 2 zeta omega x' + omega^2 x = w``.

    Returns
    -------
    dict
        ``position``, ``rate``, ``acceleration``: ``arb`` balls of ``sup|x|``,
        ``sup|x'|``, ``sup|x''|`` per unit ``sup|w|`` from rest -- the L1 norms of
        the impulse responses ``h``, ``h'`` and ``delta + h''`` (exact, not assumed).
        ``position`` equals ``coth(zeta pi / (2 sqrt(1 - zeta^2))) / omega^2``.

    Raises
    ------
    ValueError
        For ``zeta`` outside (0, 1) or ``omega <= 0`` (an underdamped mode).
    """
    if not (0.0 < zeta < 1.0) or not omega > 0.0:
        raise ValueError(f"oscillator zeta = {zeta!r}, omega = {omega!r}: needs 0 < zeta < 1 "
                         "and omega > 0 (an underdamped mode)")
    z, w = arb(zeta), arb(omega)
    sigma = z * w
    wd = w * (1 - z * z).sqrt()
    # h = exp(-sigma t) sin(wd t) / wd; each derivative maps (a, b) -> (-sigma a + wd b,
    # -sigma b - wd a) on exp(-sigma t)(a cos + b sin)
    coeffs = [(arb(0), 1 / wd)]
    for _ in range(2):
        a, b = coeffs[-1]
        coeffs.append((-sigma * a + wd * b, -sigma * b - wd * a))
    # h'' = delta(t) (the unit jump of x' under an impulse) + the smooth part
    return {"position": damped_cosine_l1(sigma, wd, *coeffs[0]),
            "rate": damped_cosine_l1(sigma, wd, *coeffs[1]),
            "acceleration": 1 + damped_cosine_l1(sigma, wd, *coeffs[2])}


def free_response_bound(zeta: float, omega: float, x0: float | arb,
                        v0: float | arb) -> tuple[arb, arb, arb]:
    """``sup_t`` of ``|x|``, ``|x'|``, ``|x''|`` of the unforced oscillator from ``(x0, v0)``.

    ``x = exp(-sigma t)(A cos + B sin)`` with ``A = x0``, ``B = (v0 + sigma x0) / wd``,
    so ``|x| <= sqrt(A^2 + B^2)``; the rate and acceleration likewise with their own
    coefficients.  Returns three ``arb`` balls.
    """
    z, w = arb(zeta), arb(omega)
    sigma = z * w
    wd = w * (1 - z * z).sqrt()
    a, b = arb(x0), (arb(v0) + sigma * arb(x0)) / wd
    out = []
    for _ in range(3):
        out.append((a * a + b * b).sqrt())
        a, b = -sigma * a + wd * b, -sigma * b - wd * a
    return tuple(out)


def filter_ranges(x0: float, command: float, zeta: float, omega: float,
                  window: Sequence[float] | None = None
                  ) -> tuple[tuple[float, float], tuple[float, float]]:
    """Range of ``x`` and ``x'`` of the command filter's step response from rest at ``x0``.

    ``x = r - D exp(-sigma t)(cos(wd t) + sigma/wd sin(wd t))``, ``D = r - x0``: ``x``
    overshoots once by ``D q`` (``q = exp(-sigma pi / wd)``); ``x' = D omega^2/wd
    exp(-sigma t) sin(wd t)`` peaks at ``wd t = atan(wd / sigma)`` and swings back by
    ``q`` of that.  Returns ``((lo, hi), (rate_lo, rate_hi))``, floats rounded outward.

    With ``window = (t0, t1)`` the ranges over ``t0 <= t <= t1`` only (a time slice of
    :mod:`ahv_analysis.certify.tube`): both closed forms at the ends and at every
    stationary point inside (``wd t = k pi`` for ``x``, ``wd t = atan(wd / sigma) + k
    pi`` for ``x'``), in ``arb`` balls; ``t1`` may be ``inf``.
    """
    if not (0.0 < zeta < 1.0) or not omega > 0.0:
        raise ValueError(f"filter zeta = {zeta!r}, omega = {omega!r}: needs 0 < zeta < 1 "
                         "and omega > 0")
    z, w = arb(zeta), arb(omega)
    sigma, wd = z * w, w * (1 - z * z).sqrt()
    d = arb(command) - arb(x0)
    if window is not None:
        return _window_ranges(arb(x0), arb(command), d, sigma, wd, w, window)
    q = (-sigma * arb.pi() / wd).exp()
    ends = [arb(x0), arb(command) + d * q]
    ts = arb.atan2(wd, sigma) / wd
    peak = d * w * w / wd * (-sigma * ts).exp() * (wd * ts).sin()
    rates = [peak, -peak * q, arb(0)]
    return ((min(lower_float(e) for e in ends), max(upper_float(e) for e in ends)),
            (min(lower_float(e) for e in rates), max(upper_float(e) for e in rates)))


def _window_ranges(x0, r, d, sigma, wd, w, window):
    t0, t1 = (float(v) for v in window)
    if not (0.0 <= t0 <= t1):
        raise ValueError(f"window = {window!r} must have 0 <= t0 <= t1")

    def x(t):
        if t is None:
            return r
        t = t if isinstance(t, arb) else arb(t)
        e = (-sigma * t).exp()
        return r - d * e * ((wd * t).cos() + sigma / wd * (wd * t).sin())

    def rate(t):
        if t is None:
            return arb(0)
        t = t if isinstance(t, arb) else arb(t)
        return d * w * w / wd * (-sigma * t).exp() * (wd * t).sin()

    end = None if math.isinf(t1) else t1
    pos = _extremes(x, arb(0), wd, t0, t1, end)
    vel = _extremes(rate, arb.atan2(wd, sigma), wd, t0, t1, end)
    return ((min(lower_float(v) for v in pos), max(upper_float(v) for v in pos)),
            (min(lower_float(v) for v in vel), max(upper_float(v) for v in vel)))


def _extremes(fn, phase, wd, t0, t1, end):
    """``fn`` at both ends of ``[t0, t1]`` and at every ``wd t = phase + k pi`` inside."""
    pi = arb.pi()
    values = [fn(t0), fn(end)]
    k = max(0, math.floor(float(((wd * t0 - phase) / pi).mid())) - 1)
    while True:
        tk = (phase + k * pi) / wd
        if tk.lower() > t1:
            break
        if tk.upper() >= t0:
            # a stationary point that rounding leaves straddling an end counts too
            values.append(fn(tk))
        k += 1
        if k > 10000:
            break
    return values


def filter_acceleration_range(x0: float, command: float, zeta: float, omega: float,
                              window: Sequence[float]) -> tuple[float, float]:
    """Exact range of ``x''`` of the command filter's step response over ``window``.

    ``x'' = D omega^2 / wd exp(-sigma t) (wd cos(wd t) - sigma sin(wd t))`` (the
    derivative of :func:`filter_ranges`' ``x'``); its stationary points are where the
    jerk ``exp(-sigma t)((sigma^2 - wd^2) sin(wd t) - 2 sigma wd cos(wd t))`` vanishes,
    ``wd t = atan2(2 sigma wd, sigma^2 - wd^2) + k pi``.  Both ends and every
    stationary point inside, in ``arb`` balls; returns ``(lo, hi)`` rounded outward
    (the FPA governor's rate in :func:`ahv_analysis.certify.closure.gamma_ref_rate`).
    """
    if not (0.0 < zeta < 1.0) or not omega > 0.0:
        raise ValueError(f"filter zeta = {zeta!r}, omega = {omega!r}: needs 0 < zeta < 1 "
                         "and omega > 0")
    t0, t1 = (float(v) for v in window)
    if not (0.0 <= t0 <= t1):
        raise ValueError(f"window = {window!r} must have 0 <= t0 <= t1")
    z, w = arb(zeta), arb(omega)
    sigma, wd = z * w, w * (1 - z * z).sqrt()
    d = arb(command) - arb(x0)

    def acc(t):
        if t is None:
            return arb(0)
        t = t if isinstance(t, arb) else arb(t)
        return d * w * w / wd * (-sigma * t).exp() * (wd * (wd * t).cos()
                                                      - sigma * (wd * t).sin())

    end = None if math.isinf(t1) else t1
    values = _extremes(acc, arb.atan2(2 * sigma * wd, sigma * sigma - wd * wd), wd, t0, t1,
                       end)
    return min(lower_float(v) for v in values), max(upper_float(v) for v in values)
