"""The lambda chain of the paper's proofs, written once for floats, sympy and balls.

=============================  ==================================================
function                       equation
=============================  ==================================================
:func:`lambda_loop`            (44), (52), (59): ``max{|e_tan(0)|, f_max / (k g_min)}``
:func:`normalized_bound`       (45), (53), (60): ``2 arctan(lambda) / pi``
:func:`v_Q_rate_bound`         (49) with (54): ``k_a pi/2 (1 + lambda_a^2) |e_a_nor_dot|max``
:func:`velocity_constants`     (33): ``a_V``, ``b_V``
:func:`lambda_velocity`        (33): ``sqrt(2 max{L_V(0), b_V / a_V})``
=============================  ==================================================

Each takes an ``ops`` namespace: :data:`ahv_analysis.ops.NUMERIC`,
:data:`ahv_analysis.ops.SYMBOLIC` (the notebook prints the formulas from these very
functions) or :data:`BALL`, python-flint ``arb`` arithmetic, which the certificate
uses so that every number of the chain is rounded outward.
"""

import math

import sympy as sp
from flint import arb

from ahv_analysis.certify.interval import upper_float
from ahv_analysis.ops import NUMERIC, SYMBOLIC

__all__ = ["BALL", "lambda_loop", "normalized_bound", "v_Q_rate_bound",
           "velocity_constants", "lambda_velocity", "tangent_of", "certified_upper"]


class _BallOps:
    """The operations of the chain on ``arb`` balls."""

    name = "ball"
    pi = arb.pi()

    @staticmethod
    def atan(x):
        return _ball(x).atan()

    @staticmethod
    def sqrt(x):
        return _ball(x).sqrt()

    @staticmethod
    def tan(x):
        return _ball(x).tan()

    @staticmethod
    def max(a, b):
        return _ball(a).max(_ball(b))

    @staticmethod
    def min(a, b):
        return _ball(a).min(_ball(b))

    @staticmethod
    def abs(x):
        return abs(_ball(x))

    @staticmethod
    def number(x):
        return _ball(x)


BALL = _BallOps()


def lambda_loop(e_tan0, f_max, g_min, k, ops=NUMERIC):
    """``lambda_x = max{|e_x_tan(0)|, |f_x|max / (k_x |g_x|min)}``, eqs. (44), (52), (59).

    Parameters
    ----------
    e_tan0 : number
        Initial tangent error ``e_x_tan(0)`` [-].
    f_max : number
        ``|f_x|max`` [1/s].
    g_min : number
        ``|g_x|min`` (> 0) [1/s per unit of the loop's input].
    k : number
        The loop's gain ``k_x`` (> 0) [unit of the input].
    """
    return _max(ops, _abs(ops, e_tan0), _num(ops, f_max) / (_num(ops, k) * _num(ops, g_min)))


def normalized_bound(lam, ops=NUMERIC):
    """``|e_x_nor| <= 2 arctan(lambda_x) / pi``, eqs. (45), (53), (60)."""
    return 2 * ops.atan(_num(ops, lam)) / ops.pi


def tangent_of(e_nor, ops=NUMERIC):
    """``e_tan = tan(pi e_nor / 2)``, eq. (39), for an initial normalized error."""
    return ops.tan(ops.pi * _num(ops, e_nor) / 2)


def v_Q_rate_bound(lam_alpha, f_alpha_max, g_alpha_max, k_alpha, ops=NUMERIC):
    """Bound on ``|v_Q_dot|`` from (49), (54) and (47).

    ``|v_Q_dot| <= k_alpha pi/2 (1 + lambda_alpha^2) |e_alpha_nor_dot|max`` with
    ``|e_alpha_nor_dot| = |f_alpha + g_alpha v_Q| <= |f_alpha|max + |g_alpha|max
    k_alpha lambda_alpha`` (``v_Q = -k_alpha e_alpha_tan``, ``|e_alpha_tan| <=
    lambda_alpha``).
    """
    lam, k = _num(ops, lam_alpha), _num(ops, k_alpha)
    rate = _num(ops, f_alpha_max) + _num(ops, g_alpha_max) * k * lam
    return k * ops.pi / 2 * (1 + lam * lam) * rate


def velocity_constants(k_V, kappa1, rho1, kappa2, rho2, eps, theta, theta_phi_norm,
                       ops=NUMERIC):
    """``a_V = min{2 k_V, kappa_V1/rho_V1, kappa_V2/rho_V2}``,
    ``b_V = eps + kappa_V1 Theta^2 / 2 + kappa_V2 ||Theta_Phi||^2 / 2``, eq. (33)."""
    a = _min(ops, _min(ops, 2 * _num(ops, k_V), _num(ops, kappa1) / _num(ops, rho1)),
             _num(ops, kappa2) / _num(ops, rho2))
    th, tp = _num(ops, theta), _num(ops, theta_phi_norm)
    b = _num(ops, eps) + _num(ops, kappa1) * th * th / 2 + _num(ops, kappa2) * tp * tp / 2
    return a, b


def lambda_velocity(L_V0, a_V, b_V, ops=NUMERIC):
    """``lambda_V = sqrt(2 max{L_V(0), b_V / a_V})``, eq. (33)."""
    return ops.sqrt(2 * _max(ops, _num(ops, L_V0), _num(ops, b_V) / _num(ops, a_V)))


def certified_upper(ball):
    """A float ``>=`` the ball (the certificate's rounding of a chain number)."""
    return upper_float(ball)


def _num(ops, x):
    return ops.number(x) if ops is BALL else x


def _max(ops, a, b):
    if ops is BALL:
        return BALL.max(a, b)
    if ops is SYMBOLIC:
        return sp.Max(a, b)
    return max(a, b)


def _min(ops, a, b):
    if ops is BALL:
        return BALL.min(a, b)
    if ops is SYMBOLIC:
        return sp.Min(a, b)
    return min(a, b)


def _abs(ops, x):
    if ops is BALL:
        return BALL.abs(x)
    return ops.abs(x)


def _ball(x):
    if isinstance(x, arb):
        return x
    if isinstance(x, float) and not math.isfinite(x):
        raise ValueError(f"chain value {x!r} is not finite")
    return arb(x)
