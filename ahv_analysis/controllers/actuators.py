"""Actuators between the controllers and the plant: surfaces and the engine.

The laws of An et al. (2020) assume that the canard, the elevator and the engine do at
once what they are told.  The blocks here put real hardware behind the commands:

======================= ================== ================== ==========================
block (name)            input              states             outputs
======================= ================== ================== ==========================
``canard_actuator``     ``delta_c_cmd``    ``delta_c``,       ``delta_c``,
                                           ``delta_c_rate``   ``delta_c_rate``,
                                                              ``delta_c_rate_demand``
``elevator_actuator``   ``delta_e_cmd``    ``delta_e``,       (the same for ``delta_e``)
                                           ``delta_e_rate``
``fer_lag``             ``Phi_com``        ``Phi_lag``        ``Phi_lag``
``surface_limiter``     ``delta_c_cmd``,   --                 ``delta_c``, ``delta_e``
                        ``delta_e_cmd``
======================= ================== ================== ==========================

Naming.  ``delta_c`` and ``delta_e`` always mean the surface positions the plant
feels (what ``summary.json`` reports): with actuators, the block that commands the
surfaces (the altitude law or its replacement) has its outputs renamed
``delta_c_cmd``, ``delta_e_cmd`` (:func:`~ahv_analysis.forms.relabel`), and the
actuators' outputs carry the plain names, so the plant and the velocity law (whose
regressors use the deflections) read the real positions.  ``Phi_com`` stays the FER
law's command, so the velocity governor (14) still compares the command with the FER
the engine applies (``Phi``); with the engine lag the plant reads ``Phi_lag``
instead of ``Phi_com`` (its input is renamed) and saturates it as before, eq. (13).

Surface actuator (one formulation, :func:`surface_actuator_rates`): a second-order
servo ``delta'' = wn^2 (u - delta) - 2 zeta wn delta'`` written as a rate loop, so that
the limits act where hardware has them::

    u_lim   = clip(u, -L, L)                      position limit on the command
    r_dem   = wn / (2 zeta) (u_lim - delta)        rate the servo asks for
    r'      = 2 zeta wn (clip(r_dem, -R, R) - r)   rate limit
    delta'  = 0 at a stop moving outwards, else r  position stop

Inside both limits this is exactly the linear second-order servo above; ``|r| <= R``
holds for all time once it holds at the start (``r'`` points inwards at ``|r| = R``),
and the position output is clipped to ``[-L, L]``, so neither limit is ever exceeded on
the output.  The rate output is ``delta'``, the actuator's own rate state (zero at a
stop).

Engine lag (:func:`fer_lag_rate`): ``Phi_lag' = (Phi_com - Phi_lag) / tau``.

Defaults (scenario fields, see :mod:`ahv_analysis.controllers.scenario`); none is given
by the paper, which has no actuators, and the model's sources give none for this
vehicle, so each is an assumption, stated with its reason:

* position limit ``surface_limit_deg = 30``: the ±30° the project already states as
  the physical limit of both surfaces;
* ``surface_omega_n = 40`` rad/s, ``surface_zeta = 0.7``: a well-damped servo a few
  hertz fast (6.4 Hz), an order of magnitude faster than the rigid pitch motion the
  laws shape (``k_alpha = 8`` 1/s), as flight-control surface servos are sized;
* ``surface_rate_limit_deg_s = 60``: a moderate rate for a heavily loaded surface
  (a few times the rate a ±30° sweep in one second needs);
* ``fer_time_constant_s = 0.1``: the fuel system and combustor answer about ten times
  faster than the velocity bound contracts (``1 / beta_V_tau = 1.25`` s).

Parameters of the blocks are the prefix ``act_dc_``, ``act_de_`` (the two servos),
``act_`` (the engine lag) or ``act_clip_`` (the limiter) plus the scenario field's
name (radians without its ``_deg`` ending): ``act_dc_surface_omega_n``,
``act_de_surface_limit``, ``act_fer_time_constant_s``, unique across the closed loop.
"""

import functools
import math

import control as ct
import numpy as np

from ahv_analysis.forms import ControllerForm, attach_form
from ahv_analysis.ops import NUMERIC

__all__ = ["surface_actuator_rates", "fer_lag_rate", "surface_actuator", "fer_lag",
           "surface_limiter", "SURFACES"]

# (surface signal, block name, parameter prefix)
SURFACES = (("delta_c", "canard_actuator", "act_dc_"),
            ("delta_e", "elevator_actuator", "act_de_"))


def surface_actuator_rates(delta, rate, command, omega_n, zeta, position_limit, rate_limit,
                           ops=NUMERIC):
    """Second-order surface servo with position and rate limits (module docstring).

    Parameters
    ----------
    delta : float
        Surface position state [rad].
    rate : float
        Rate state ``r`` [rad/s].
    command : float
        Commanded position ``u`` [rad].
    omega_n : float
        Natural frequency [rad/s], > 0.
    zeta : float
        Damping ratio [-], > 0.
    position_limit : float
        ``L`` [rad], > 0.
    rate_limit : float
        ``R`` [rad/s], > 0.
    ops : namespace, optional

    Returns
    -------
    dict
        ``delta_dot``, ``rate_dot`` (the state rates), ``position`` (the output
        position, within ``[-L, L]``), ``rate_demand`` (``r_dem``, the rate the servo
        asks for before the rate limit: the limit acts when ``|r_dem| >= R``).
    """
    target = ops.clip(command, -position_limit, position_limit)
    demand = omega_n / (2.0 * zeta) * (target - delta)
    rate_dot = 2.0 * zeta * omega_n * (ops.clip(demand, -rate_limit, rate_limit) - rate)
    stopped = ops.or_(ops.and_(ops.ge(delta, position_limit), ops.gt(rate, 0.0)),
                      ops.and_(ops.le(delta, -position_limit), ops.lt(rate, 0.0)))
    delta_dot = ops.where(stopped, 0.0, rate)
    return {"delta_dot": delta_dot, "rate_dot": rate_dot,
            "position": ops.clip(delta, -position_limit, position_limit),
            "rate_demand": demand}


def fer_lag_rate(phi_lag, phi_com, time_constant):
    """First-order engine lag ``Phi_lag' = (Phi_com - Phi_lag) / tau`` [1/s]."""
    return (phi_com - phi_lag) / time_constant


def _surface_evaluate(t, x, u, p, ops=NUMERIC, *, signal, prefix):
    r = surface_actuator_rates(x[0], x[1], u[0], p[f"{prefix}surface_omega_n"],
                               p[f"{prefix}surface_zeta"], p[f"{prefix}surface_limit"],
                               p[f"{prefix}surface_rate_limit"], ops)
    return (r["delta_dot"], r["rate_dot"]), {
        signal: r["position"], f"{signal}_rate": r["delta_dot"],
        f"{signal}_rate_demand": r["rate_demand"]}


def surface_actuator(signal, *, omega_n, zeta, position_limit_deg, rate_limit_deg_s,
                     prefix, name):
    """The second-order actuator of one surface as a named IO block.

    Parameters
    ----------
    signal : {"delta_c", "delta_e"}
        The surface; the block reads ``<signal>_cmd`` and outputs ``<signal>``,
        ``<signal>_rate`` [rad/s] and ``<signal>_rate_demand`` [rad/s].
    omega_n, zeta : float
        Natural frequency [rad/s] and damping ratio [-] of the servo, both > 0.
    position_limit_deg, rate_limit_deg_s : float
        Position limit [deg] and rate limit [deg/s], both > 0.
    prefix, name : str
        Parameter prefix (``"act_dc_"``, ``"act_de_"``) and block name.

    Returns
    -------
    control.NonlinearIOSystem
        States ``<signal>`` [rad] and ``<signal>_rate`` [rad/s]; parameters
        ``<prefix>surface_omega_n``, ``<prefix>surface_zeta``,
        ``<prefix>surface_limit`` [rad], ``<prefix>surface_rate_limit`` [rad/s] (the
        scenario's fields, in radians without their ``_deg`` ending).
    """
    for label, value in (("omega_n", omega_n), ("zeta", zeta),
                         ("position_limit_deg", position_limit_deg),
                         ("rate_limit_deg_s", rate_limit_deg_s)):
        _positive(value, f"{name} {label}")
    names = (signal, f"{signal}_rate")
    return _block(ControllerForm(
        name=name, inputs=(f"{signal}_cmd",), states=names,
        outputs=names + (f"{signal}_rate_demand",), control_outputs=(signal,),
        evaluate=functools.partial(_surface_evaluate, signal=signal, prefix=prefix),
        params={f"{prefix}surface_omega_n": float(omega_n),
                f"{prefix}surface_zeta": float(zeta),
                f"{prefix}surface_limit": math.radians(position_limit_deg),
                f"{prefix}surface_rate_limit": math.radians(rate_limit_deg_s)}))


def _fer_evaluate(t, x, u, p, ops=NUMERIC):
    rate = fer_lag_rate(x[0], u[0], p["act_fer_time_constant_s"])
    return (rate,), {"Phi_lag": x[0]}


def fer_lag(*, time_constant, name="fer_lag"):
    """First-order engine lag: ``Phi_com`` in, ``Phi_lag`` out (``act_fer_time_constant_s``).

    Parameters
    ----------
    time_constant : float
        ``tau`` [s], > 0.
    """
    _positive(time_constant, "fer_lag time_constant")
    return _block(ControllerForm(
        name=name, inputs=("Phi_com",), states=("Phi_lag",), outputs=("Phi_lag",),
        control_outputs=("Phi_lag",), evaluate=_fer_evaluate,
        params={"act_fer_time_constant_s": float(time_constant)}))


def _limiter_evaluate(t, x, u, p, ops=NUMERIC):
    limit = p["act_clip_surface_limit"]
    return (), {"delta_c": ops.clip(u[0], -limit, limit),
                "delta_e": ops.clip(u[1], -limit, limit)}


def surface_limiter(*, position_limit_deg, name="surface_limiter"):
    """Ideal surfaces with a position limit: ``delta = clip(delta_cmd, -L, L)``.

    The clip that ``limit_surfaces = true`` asks of every controller; the paper's
    altitude law applies it itself (``alt_limit_dc``), a replacement gets this block.

    Parameters
    ----------
    position_limit_deg : float
        ``L`` [deg], > 0 (parameter ``act_clip_surface_limit`` [rad]).
    """
    _positive(position_limit_deg, "surface_limiter position_limit_deg")
    return _block(ControllerForm(
        name=name, inputs=("delta_c_cmd", "delta_e_cmd"), states=(),
        outputs=("delta_c", "delta_e"), control_outputs=("delta_c", "delta_e"),
        evaluate=_limiter_evaluate,
        params={"act_clip_surface_limit": math.radians(position_limit_deg)}))


def _block(form):
    """The python-control block of ``form``, evaluated as is at every pass.

    :func:`~ahv_analysis.forms.block_from_form` returns zeros while all inputs are
    zero (a guard for laws that divide by their inputs); an actuator commanded to 0
    must still output its position, so it runs its formulation unguarded.
    """
    names = form.outputs

    def update(t, x, u, p):
        rates, _ = form.evaluate(t, x, u, p, NUMERIC)
        return np.array(rates, dtype=float)

    def output(t, x, u, p):
        _, outs = form.evaluate(t, x, u, p, NUMERIC)
        return np.array([outs[k] for k in names], dtype=float)

    block = ct.nlsys(update if form.states else None, output, inputs=list(form.inputs),
                     outputs=list(names), states=list(form.states) or None,
                     name=form.name, params=dict(form.params))
    return attach_form(block, form)


def _positive(value, label):
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or not value > 0.0:
        raise ValueError(f"{label} = {value!r} must be a finite number > 0")
