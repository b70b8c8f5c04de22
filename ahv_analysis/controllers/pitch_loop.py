"""The pitch loop of the paper's altitude controller as a linear system, with and without a servo.

Why the paper's guarantee needs an instantaneous elevator, measured with
python-control.  At a trim, with the tangent errors near zero (``sec^2 = 1``), the
EDA law (56) and the virtual control (48) are linear in the errors:

    delta_e = -sign(g_Q) K_Q(t) (Q - v_Q),    v_Q = -K_alpha(t) e_alpha,
    K_Q = k_Q pi / (2 beta_Q(t)),    K_alpha = k_alpha pi / (2 beta_alpha(t)),

with ``e_alpha = alpha - alpha_nom + gamma - gamma_ref`` (35), so the elevator feeds back
the pitch rate and the pitch attitude ``alpha + gamma`` with the gains of the bounds.
Broken at the elevator, the loop is

    L(s) = sign(g_Q) K_Q [G_Q(s) + K_alpha (G_alpha(s) + G_gamma(s))] A(s),

``G_x`` the plant's transfer function from ``delta_e`` to ``x`` at the trim
(:func:`~ahv_analysis.analysis.linearize.linearize_at_trim`, the flexible modes
included) and ``A(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2)`` the servo (1 for the ideal
elevator).  The slow loops (velocity, altitude, the FPA governor) are held open: at the
pitch loop's crossover they do not move.  :func:`pitch_loop` returns the loop, its
crossover, gain, phase and delay margins and the closed loop's poles
(:func:`control.stability_margins`, :func:`control.feedback`); the rate limit of a servo
is not linear and is not in ``A(s)``.  The guide page ``docs/guide-actuators-map.md``
gives the measured numbers.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["PitchLoop", "pitch_loop", "loop_margins", "servo", "FAST_RAD_S"]

#: Poles slower than this [rad/s] belong to the slow loops held open (``stable``).
FAST_RAD_S = 5.0


@dataclasses.dataclass(frozen=True)
class PitchLoop:
    """The linear pitch loop at one time of the bounds.

    Attributes
    ----------
    loop : control.StateSpace
        ``L(s)``, from ``delta_e`` (the loop broken at the elevator) back to it.
    K_Q, K_alpha : float
        The linearised gains ``k_Q pi / (2 beta_Q)`` [rad per rad/s] and ``k_alpha pi /
        (2 beta_alpha)`` [1/s].
    crossover_rad_s : float
        Gain crossover frequency of ``L`` [rad/s] (``nan``: none).
    phase_margin_deg, gain_margin : float
        Margins of :func:`control.stability_margins` (``inf``: no crossing).
    delay_margin_s : float
        ``phase margin / crossover`` [s]: the smallest added delay that destabilises
        the loop (``nan`` without a crossover; negative when the loop is unstable).
    poles : ndarray
        Poles of the closed pitch loop ``L / (1 + L)`` [rad/s], the plant's slow modes
        (velocity, altitude, phugoid) included.
    stable : bool
        Every closed-loop pole faster than :data:`FAST_RAD_S` in the open left
        half-plane (the slow modes belong to the loops held open here).
    """

    loop: object
    K_Q: float
    K_alpha: float
    crossover_rad_s: float
    phase_margin_deg: float
    gain_margin: float
    delay_margin_s: float
    poles: np.ndarray
    stable: bool

    def to_dict(self) -> dict:
        """The numbers as a JSON-ready dictionary (poles as ``[re, im]`` pairs)."""
        return {"K_Q": self.K_Q, "K_alpha": self.K_alpha,
                "crossover_rad_s": self.crossover_rad_s,
                "phase_margin_deg": self.phase_margin_deg, "gain_margin": self.gain_margin,
                "delay_margin_s": self.delay_margin_s, "stable": self.stable,
                "poles": [[float(p.real), float(p.imag)] for p in self.poles]}


def servo(omega_n: float, zeta: float):
    """The linear part of a second-order surface servo, ``wn^2 / (s^2 + 2 zeta wn s + wn^2)``.

    Raises
    ------
    ValueError
        ``omega_n`` or ``zeta`` not a finite number > 0.
    """
    import control as ct

    for name, value in (("omega_n", omega_n), ("zeta", zeta)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} = {value!r} must be a finite number > 0")
    return ct.ss(ct.tf([omega_n ** 2], [1.0, 2.0 * zeta * omega_n, omega_n ** 2]))


def loop_margins(loop, K_Q=float("nan"), K_alpha=float("nan")) -> PitchLoop:
    """Crossover, margins and closed-loop poles of a loop ``L`` (negative feedback)."""
    import control as ct

    with np.errstate(over="ignore", invalid="ignore"):     # polynomial roots of a stiff loop
        gm, pm, _, _, wgc, _ = ct.stability_margins(loop)
    wgc = float(wgc) if wgc is not None and np.isfinite(wgc) and wgc > 0 else float("nan")
    pm = float(pm)
    delay = math.radians(pm) / wgc if math.isfinite(wgc) and math.isfinite(pm) \
        else float("nan")
    closed = ct.feedback(loop, 1)
    poles = np.sort_complex(np.asarray(ct.poles(closed)))
    fast = poles[np.abs(poles) >= FAST_RAD_S]
    return PitchLoop(loop, float(K_Q), float(K_alpha), wgc, pm, float(gm), delay, poles,
                     bool(np.all(fast.real < 0.0)))


def pitch_loop(scenario=None, *, t: float = 0.0, actuator=None, trim=None) -> PitchLoop:
    """The paper's pitch loop at the scenario's trim and time ``t`` of its bounds.

    Parameters
    ----------
    scenario : Scenario, optional
        Gains and bounds (default: the paper's, :func:`~ahv_analysis.controllers.
        scenario.paper_scenario`).
    t : float, optional
        Time [s] at which ``beta_Q`` and ``beta_alpha`` are read (they contract from
        14 deg/s and 0.4 deg at 0 to 4 deg/s and 0.2 deg).
    actuator : tuple of float or "scenario", optional
        ``(omega_n, zeta)`` of a second-order servo [rad/s, -], ``"scenario"`` for the
        scenario's ``surface_omega_n`` and ``surface_zeta``; ``None`` (default): the
        ideal elevator.
    trim : TrimResult, optional
        The operating point (default: the nominal trim at ``V0``, ``h0``, ``gamma0``,
        ``alpha0``).

    Returns
    -------
    PitchLoop

    Raises
    ------
    ValueError
        ``t`` negative or not finite.
    """
    import control as ct

    from ahv_analysis.analysis.linearize import linearize_at_trim
    from ahv_analysis.analysis.trim import find_trim
    from ahv_analysis.controllers.scenario import paper_scenario
    from ahv_analysis.model.parameters import load_parameters
    from ahv_analysis.model.plant import plant_params

    if not (isinstance(t, (int, float)) and math.isfinite(t) and t >= 0.0):
        raise ValueError(f"t = {t!r} must be a finite time >= 0 [s]")
    s = paper_scenario() if scenario is None else scenario
    nominal = load_parameters(s.params)
    if trim is None:
        trim = find_trim(s.V0, s.h0, math.radians(s.gamma0_deg),
                         alpha=math.radians(s.alpha0_deg), params=plant_params(nominal))
    sys = linearize_at_trim(trim).sys
    outputs = list(sys.output_labels)
    j = list(sys.input_labels).index("delta_e")
    K_Q = s.k_Q * math.pi / (2.0 * s.beta_Q.value(t))
    K_alpha = s.k_alpha * math.pi / (2.0 * s.beta_alpha.value(t))
    sign = float(np.sign(nominal["CM_de"]))
    # One state-space model: the channels share A and the elevator's column of B; the
    # loop's output row combines the Q, alpha and gamma rows of C (a minimal model
    # without copies of the plant's modes).
    C = np.asarray(sys.C)
    row = sign * K_Q * (C[outputs.index("Q")] + K_alpha * (C[outputs.index("alpha")]
                                                           + C[outputs.index("gamma")]))
    loop = ct.ss(sys.A, np.asarray(sys.B)[:, [j]], row[None, :], [[0.0]])
    if actuator is not None:
        wn, zeta = (s.surface_omega_n, s.surface_zeta) if actuator == "scenario" \
            else actuator
        loop = ct.series(servo(wn, zeta), loop)
    return loop_margins(loop, K_Q, K_alpha)
