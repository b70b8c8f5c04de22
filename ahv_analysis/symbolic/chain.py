"""The lambda chain of the paper's proofs, written once for floats, sympy and balls.

=============================  ==================================================
function                       equation
=============================  ==================================================
:func:`lambda_loop`            (44), (52), (59): ``max{|e_tan(0)|, f_max / (k g_min)}``
:func:`normalized_bound`       (45), (53), (60): ``2 arctan(lambda) / pi``
:func:`v_Q_rate_bound`         (49) with (54): ``k_a pi/2 (1 + lambda_a^2) |e_a_nor_dot|max``
:func:`velocity_constants`     (33): ``a_V``, ``b_V``
:func:`lambda_velocity`        (33): ``sqrt(2 max{L_V(0), b_V / a_V})``
:func:`velocity_constants_tv`  (33) re-derived for ``Theta_Phi(t) = (1 + d(t))
                               Theta_Phi0`` with ``|d_dot| <= D`` (the thrust
                               disturbance as a bounded term)
=============================  ==================================================

Each takes an ``ops`` namespace of :mod:`ahv_analysis.ops`:
:data:`~ahv_analysis.ops.NUMERIC`, :data:`~ahv_analysis.ops.SYMBOLIC` (the notebook
prints the formulas from these very functions, and
:func:`~ahv_analysis.symbolic.expressions.derive_expressions` builds the symbolic (33)
from them) or :data:`~ahv_analysis.ops.BALL`, python-flint ``arb`` arithmetic, which
the certificate uses so that every number of the chain is rounded outward.  Plain
numbers enter through ``ops.number``, maxima and minima through ``ops.max`` and
``ops.min``: nothing here depends on which namespace it is given.

This module sits below both the symbolic layer and the certificate;
:mod:`ahv_analysis.certify.chain` re-exports it.
"""

from typing import Any

from ahv_analysis.ops import BALL, NUMERIC

__all__ = ["BALL", "lambda_loop", "normalized_bound", "v_Q_rate_bound",
           "velocity_constants", "velocity_constants_tv", "lambda_velocity", "tangent_of"]


def lambda_loop(e_tan0: Any, f_max: Any, g_min: Any, k: Any, ops: Any = NUMERIC) -> Any:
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
    return ops.max(ops.abs(ops.number(e_tan0)),
                   ops.number(f_max) / (ops.number(k) * ops.number(g_min)))


def normalized_bound(lam: Any, ops: Any = NUMERIC) -> Any:
    """``|e_x_nor| <= 2 arctan(lambda_x) / pi``, eqs. (45), (53), (60)."""
    return 2 * ops.atan(ops.number(lam)) / ops.pi


def tangent_of(e_nor: Any, ops: Any = NUMERIC) -> Any:
    """``e_tan = tan(pi e_nor / 2)``, eq. (39), for an initial normalized error."""
    return ops.tan(ops.pi * ops.number(e_nor) / 2)


def v_Q_rate_bound(lam_alpha: Any, f_alpha_max: Any, g_alpha_max: Any, k_alpha: Any,
                   ops: Any = NUMERIC) -> Any:
    """Bound on ``|v_Q_dot|`` from (49), (54) and (47).

    ``|v_Q_dot| <= k_alpha pi/2 (1 + lambda_alpha^2) |e_alpha_nor_dot|max`` with
    ``|e_alpha_nor_dot| = |f_alpha + g_alpha v_Q| <= |f_alpha|max + |g_alpha|max
    k_alpha lambda_alpha`` (``v_Q = -k_alpha e_alpha_tan``, ``|e_alpha_tan| <=
    lambda_alpha``).
    """
    lam, k = ops.number(lam_alpha), ops.number(k_alpha)
    rate = ops.number(f_alpha_max) + ops.number(g_alpha_max) * k * lam
    return k * ops.pi / 2 * (1 + lam * lam) * rate


def velocity_constants(k_V: Any, kappa1: Any, rho1: Any, kappa2: Any, rho2: Any, eps: Any,
                       theta: Any, theta_phi_norm: Any, ops: Any = NUMERIC) -> tuple[Any, Any]:
    """``a_V = min{2 k_V, kappa_V1/rho_V1, kappa_V2/rho_V2}``,
    ``b_V = eps + kappa_V1 Theta^2 / 2 + kappa_V2 ||Theta_Phi||^2 / 2``, eq. (33)."""
    a = ops.min(ops.min(2 * ops.number(k_V), ops.number(kappa1) / ops.number(rho1)),
                ops.number(kappa2) / ops.number(rho2))
    th, tp = ops.number(theta), ops.number(theta_phi_norm)
    b = ops.number(eps) + ops.number(kappa1) * th * th / 2 + ops.number(kappa2) * tp * tp / 2
    return a, b


def velocity_constants_tv(k_V: Any, kappa1: Any, rho1: Any, kappa2: Any, rho2: Any, eps: Any,
                          theta: Any, theta_phi_norm: Any, theta_phi0_norm: Any, d_rate: Any,
                          mu: Any, ops: Any = NUMERIC) -> tuple[Any, Any]:
    """(33) with a time-varying ``Theta_Phi(t) = (1 + d(t)) Theta_Phi0``, ``|d_dot| <= D``.

    In ``L_V_dot`` the estimation error ``Theta_Phi_tilde = Theta_Phi - Theta_Phi_hat``
    now has the rate ``Theta_Phi_dot - Theta_Phi_hat_dot``, which adds
    ``rho_V2 d_dot Theta_Phi_tilde^T Theta_Phi0`` to the paper's bound.  By Young's
    inequality with a weight ``mu`` in ``(0, 1)`` it is at most ``mu kappa_V2 / 2
    ||Theta_Phi_tilde||^2 + rho_V2^2 D^2 ||Theta_Phi0||^2 / (2 mu kappa_V2)``; the first
    part is taken from the ``-kappa_V2 / 2 ||Theta_Phi_tilde||^2`` that (33) has, so

    ``a_V = min{2 k_V, kappa_V1/rho_V1, (1 - mu) kappa_V2/rho_V2}``,
    ``b_V = eps + kappa_V1 Theta^2/2 + kappa_V2 sup||Theta_Phi||^2/2
    + rho_V2^2 D^2 ||Theta_Phi0||^2 / (2 mu kappa_V2)``.

    With ``D = 0`` and ``mu -> 0`` this is :func:`velocity_constants`.
    (``docs/certificate-closure.md`` writes the derivation out.)
    """
    n = ops.number
    a = ops.min(ops.min(2 * n(k_V), n(kappa1) / n(rho1)),
                (1 - n(mu)) * n(kappa2) / n(rho2))
    th, tp, t0, d = n(theta), n(theta_phi_norm), n(theta_phi0_norm), n(d_rate)
    b = (n(eps) + n(kappa1) * th * th / 2 + n(kappa2) * tp * tp / 2
         + n(rho2) * n(rho2) * d * d * t0 * t0 / (2 * n(mu) * n(kappa2)))
    return a, b


def lambda_velocity(L_V0: Any, a_V: Any, b_V: Any, ops: Any = NUMERIC) -> Any:
    """``lambda_V = sqrt(2 max{L_V(0), b_V / a_V})``, eq. (33)."""
    return ops.sqrt(2 * ops.max(ops.number(L_V0), ops.number(b_V) / ops.number(a_V)))
