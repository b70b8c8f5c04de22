"""Trim of the flexible AHV at a flight condition.

At given ``V``, ``h``, ``gamma`` the trim makes ``V_dot = gamma_dot = Q_dot = 0`` with
``Q = 0`` (so ``alpha_dot = 0``) and the elastic states at their static deflection
``eta_i = N_i / omega_i^2`` (``eta_i_dot = 0``), which is exact because ``Q_dot = 0``
in eq. (6).  The canard makes ``alpha`` a free choice, so two problems are offered:

* ``alpha`` given: solve ``(Phi, delta_c, delta_e)``;
* ``delta_c`` given (default ``delta_c = 0``): solve ``(alpha, Phi, delta_e)``.

The three equations are solved by ``scipy.optimize.root`` (``hybr``) on the model's
one formulation with the FER left unsaturated; the solution is then checked on the
real, saturated plant.  A trim that does not converge, leaves a residual, or needs an
FER outside ``[Phi_cool, Phi_choke]`` raises :class:`TrimError`; no silent wrong point
is ever returned.

Validated envelope (:data:`VALIDATED_ENVELOPE`): a flight condition outside it is
**refused** (:class:`TrimError` naming the bounds) unless ``outside_envelope=True``,
which trims anyway and flags the result (``TrimResult.outside_envelope`` names the
quantities beyond their bounds).  The envelope is what this toolkit's checks exercise
(trims, linearisations and closed-loop runs between 5,000 and 9,000 ft/s, 70,000 and
100,000 ft) with a margin: 4,500-10,000 ft/s and 60,000-110,000 ft.  The coefficient
fits of Parker et al. (2007) were made for hypersonic cruise near Mach 8; beyond this
box nothing says they hold.  A domain error of the model on the way (a detached
forebody shock, a subsonic free stream for the choking model, an altitude beyond the
atmosphere) is reported as the quantity that left its domain, its value and the flight
condition, never as a bare "math domain error".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any
import dataclasses
import math

import numpy as np

from ahv_analysis.model.atmosphere import MAX_ALTITUDE_FT
from ahv_analysis.model.domain import explain_domain_error
from ahv_analysis.model.dynamics import INPUTS, STATES, plant_equations
from ahv_analysis.model.propulsion import CONSTANT
from ahv_analysis.model.plant import plant_params

from ahv_analysis.model.aliases import ChokingLike, ParamsLike

__all__ = ["TrimError", "TrimResult", "find_trim", "VALIDATED_ENVELOPE",
           "envelope_violations"]

RESIDUAL_TOL = 1e-8

#: The model's validated flight envelope: quantity -> (low, high, unit).
VALIDATED_ENVELOPE = {
    "V": (4500.0, 10000.0, "ft/s"),
    "h": (60000.0, 110000.0, "ft"),
}


class TrimError(ValueError):
    """A trim that cannot be found or is not physical."""


class OutsideEnvelopeError(TrimError):
    """A trim refused because its condition is beyond :data:`VALIDATED_ENVELOPE`.

    Its message names the API keyword that allows it; :meth:`for_command` gives the
    message a command prints, naming ``--outside-envelope`` only where the command has
    that flag (``trim``, ``linearize``, ``envelope``), never elsewhere.
    """

    def __init__(self, condition: str) -> None:
        self.condition = condition
        super().__init__(f"{condition}; pass outside_envelope=True to trim there anyway")

    def for_command(self, has_flag: bool) -> str:
        """The refusal of a command with (or without) the ``--outside-envelope`` flag.

        Parameters
        ----------
        has_flag : bool
            Whether the command has ``--outside-envelope``.

        Returns
        -------
        str
            The message naming the flag, or asking for a condition inside.
        """
        if has_flag:
            return f"{self.condition}; pass --outside-envelope to trim there anyway"
        return f"{self.condition}; give a flight condition inside it"


@dataclasses.dataclass(frozen=True)
class TrimResult:
    """A converged trim point.

    Attributes
    ----------
    states : ndarray
        Plant states in the order of ``STATES`` (ft, ft/s, rad, rad/s).
    inputs : ndarray
        Plant inputs ``(Phi_com, delta_c, delta_e, thrust_dist)`` (rad for surfaces).
    residual : ndarray
        State derivatives at the trim, ``h_dot`` left out (it is ``V sin gamma``).
    residual_norm : float
        Scaled norm of ``residual`` (``V_dot/g``, ``gamma_dot V/g``, rates in rad/s).
    success : bool
        Solver status (always True for a returned result).
    message : str
        Solver message.
    nfev : int
        Number of residual evaluations.
    signals : dict
        ``Mach``, ``qbar`` [psf], ``Phi_choke``, ``T``, ``L``, ``D`` at the trim.
    solved_for : tuple of str
        The unknowns of the problem that was solved.
    params : dict
        Plant parameters used.
    outside_envelope : tuple of str
        Quantities of the flight condition beyond :data:`VALIDATED_ENVELOPE` (empty
        inside; non-empty only when trimmed with ``outside_envelope=True``).
    """

    states: np.ndarray
    inputs: np.ndarray
    residual: np.ndarray
    residual_norm: float
    success: bool
    message: str
    nfev: int
    signals: dict[str, float]
    solved_for: tuple[str, ...]
    params: dict[str, Any] = dataclasses.field(repr=False)
    outside_envelope: tuple[str, ...] = ()

    def __getattr__(self, name: str) -> float:
        if name in STATES:
            return float(self.states[STATES.index(name)])
        if name in ("Phi", "delta_c", "delta_e"):
            return float(self.inputs[INPUTS.index("Phi_com" if name == "Phi" else name)])
        raise AttributeError(name)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary with stable keys (degrees only in ``*_deg`` names).

        Returns
        -------
        dict
            ``V`` [ft/s], ``h`` [ft], ``gamma_deg``, ``alpha_deg``, ``Phi``,
            ``delta_c_deg``, ``delta_e_deg``, ``eta1``, ``eta2``, ``Mach``, ``qbar``
            [lbf/ft^2], ``Phi_choke``, ``residual_norm``, ``solved_for`` and
            ``outside_envelope``.
        """
        return {
            "V": self.V, "h": self.h, "gamma_deg": math.degrees(self.gamma),
            "alpha_deg": math.degrees(self.alpha), "Phi": self.Phi,
            "delta_c_deg": math.degrees(self.delta_c),
            "delta_e_deg": math.degrees(self.delta_e),
            "eta1": self.eta1, "eta2": self.eta2,
            "Mach": float(self.signals["Mach"]), "qbar": float(self.signals["qbar"]),
            "Phi_choke": float(self.signals["Phi_choke"]),
            "residual_norm": float(self.residual_norm),
            "solved_for": list(self.solved_for),
            "outside_envelope": list(self.outside_envelope),
        }


def envelope_violations(V: float, h: float) -> list[str]:
    """Messages for each quantity of ``(V, h)`` beyond :data:`VALIDATED_ENVELOPE`."""
    found = []
    for name, value in (("V", V), ("h", h)):
        low, high, unit = VALIDATED_ENVELOPE[name]
        if not low <= value <= high:
            found.append(f"{name} = {value:g} {unit} outside [{low:g}, {high:g}] {unit}")
    return found


def find_trim(V: float, h: float, gamma: float = 0.0, *, alpha: float | None = None,
              delta_c: float | None = None, params: ParamsLike = None,
              choking: ChokingLike = "rayleigh",
              x0: Sequence[float] | None = None, outside_envelope: bool = False) -> TrimResult:
    """Trim the plant at ``(V, h, gamma)``.

    Parameters
    ----------
    V : float
        Velocity [ft/s], > 0.
    h : float
        Altitude [ft], in [0, 282,152].
    gamma : float, optional
        Flight-path angle [rad], ``|gamma| < pi/2``.
    alpha : float, optional
        Angle of attack [rad] to hold; then ``(Phi, delta_c, delta_e)`` are solved.
    delta_c : float, optional
        Canard deflection [rad] to hold; then ``(alpha, Phi, delta_e)`` are solved.
        Default 0 when ``alpha`` is not given.
    params : ParameterSet, str, path-like or dict, optional
        Parameter set, or a plant parameter dictionary (:func:`plant_params`).
    choking : {"rayleigh"} or float or ChokingTable, optional
        Choking limit, when ``params`` is not already a plant dictionary.
    x0 : sequence of 3 float, optional
        Initial guess of the unknowns (rad for angles); by default a few fixed
        starting points are tried in turn.
    outside_envelope : bool, optional
        Trim a condition beyond :data:`VALIDATED_ENVELOPE` instead of refusing it; the
        result then names the quantities outside (``TrimResult.outside_envelope``).

    Returns
    -------
    TrimResult

    Raises
    ------
    TrimError
        Bad flight condition, a condition outside the validated envelope (unless
        ``outside_envelope``), a domain error of the model (named), no convergence,
        residual above tolerance, or an FER outside ``[Phi_cool, Phi_choke]``.

    Examples
    --------
    >>> import math
    >>> from ahv_analysis import find_trim
    >>> trim = find_trim(6000.0, 80000.0)
    >>> round(math.degrees(trim.alpha), 3), round(trim.Phi, 3)
    (2.383, 0.333)
    >>> trim.residual_norm < 1e-8
    True
    """
    V, h, gamma = _check_condition(V, h, gamma)
    beyond = envelope_violations(V, h)
    if beyond and not outside_envelope:
        raise OutsideEnvelopeError(f"flight condition {'; '.join(beyond)}: beyond the "
                                   "model's validated envelope (V, h bounds in "
                                   "VALIDATED_ENVELOPE)")
    if alpha is not None and delta_c is not None:
        raise TrimError(f"give alpha or delta_c, not both (alpha = {alpha!r}, "
                        f"delta_c = {delta_c!r}): the trim has three unknowns")
    if isinstance(params, Mapping):
        c = params if isinstance(params, dict) else dict(params)
    else:
        c = plant_params(params, choking=choking)
    free = dict(c, Phi_cool=-1e9, choking=CONSTANT, choke_const=1e9)
    g = c["g0"]

    if alpha is not None:
        alpha = _check_angle(alpha, "alpha", limit=math.radians(30.0))
        solved_for = ("Phi", "delta_c", "delta_e")

        def unpack(z: Sequence[float]) -> tuple[float, float, float, float]:
            return alpha, z[0], z[1], z[2]
        guesses = [[0.3, 0.0, 0.2], [0.3, -0.1, 0.2], [0.4, 0.1, 0.25], [0.5, -0.2, 0.1]]
    else:
        delta_c = 0.0 if delta_c is None else _check_angle(delta_c, "delta_c",
                                                           limit=math.radians(60.0))
        solved_for = ("alpha", "Phi", "delta_e")

        def unpack(z: Sequence[float]) -> tuple[float, float, float, float]:
            return z[0], z[1], delta_c, z[2]
        guesses = [[0.03, 0.3, 0.2], [0.06, 0.3, 0.1], [0.01, 0.4, 0.3], [0.1, 0.5, 0.0]]
    if x0 is not None:
        guesses = [list(x0)]

    def point(z: Sequence[float], coeffs: Mapping[str, Any]
              ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        a, phi, dc, de = unpack(z)
        n1 = coeffs["N1_alpha2"] * a * a + coeffs["N1_alpha"] * a + coeffs["N1_0"]
        n2 = (coeffs["N2_alpha2"] * a * a + coeffs["N2_alpha"] * a + coeffs["N2_0"]
              + coeffs["N2_dc"] * dc + coeffs["N2_de"] * de)
        x = (V, h, gamma, a, 0.0, n1 / coeffs["omega1"] ** 2, 0.0,
             n2 / coeffs["omega2"] ** 2, 0.0)
        u = (phi, dc, de, 0.0)
        return x, u

    def scaled(xdot: Sequence[float]) -> np.ndarray:
        return np.array([xdot[0] / g, xdot[2] * V / g, xdot[4]])

    def residual(z: Sequence[float]) -> np.ndarray:
        x, u = point(z, free)
        try:
            xdot, _ = plant_equations(0.0, x, u, free)
        except (ValueError, ArithmeticError) as exc:
            raise TrimError(_domain_message(exc, x, c)) from exc
        return scaled(xdot)

    # scipy is imported here, not at the top: ``ahv-analysis trim --help`` reads this
    # module's VALIDATED_ENVELOPE and must stay light (docs/commands.md).
    from scipy.optimize import root

    # The drag is quadratic in the deflections, so Powell's method can stall from a
    # poor start; a few fixed starting points cover the envelope (deterministic).
    for guess in guesses:
        sol = root(residual, guess, method="hybr", options={"xtol": 1e-13})
        if sol.success and np.all(np.isfinite(sol.x)):
            break
    if not sol.success or not np.all(np.isfinite(sol.x)):
        message = " ".join(str(sol.message).split())   # scipy's text has newlines
        raise TrimError(f"trim did not converge at V = {V} ft/s, h = {h} ft, "
                        f"gamma = {math.degrees(gamma):.4g} deg ({message})")
    x, u = point(sol.x, c)
    try:
        xdot, sig = plant_equations(0.0, x, u, c)
    except (ValueError, ArithmeticError) as exc:
        raise TrimError(_domain_message(exc, x, c)) from exc
    phi = u[0]
    if phi < c["Phi_cool"] or phi > sig["Phi_choke"]:
        raise TrimError(
            f"trim at V = {V} ft/s, h = {h} ft needs Phi = {phi:.4f}, outside the FER "
            f"limits [Phi_cool, Phi_choke] = [{c['Phi_cool']:.4f}, {sig['Phi_choke']:.4f}]")
    res = np.array([xdot[i] for i in range(len(STATES)) if STATES[i] != "h"], dtype=float)
    res_norm = float(np.linalg.norm(scaled(xdot)))
    if not res_norm < RESIDUAL_TOL:
        raise TrimError(f"trim residual {res_norm:.3e} above {RESIDUAL_TOL:.0e} at "
                        f"V = {V} ft/s, h = {h} ft")
    a = x[3]
    if abs(a) > math.radians(30.0):
        raise TrimError(f"trim found alpha = {math.degrees(a):.2f} deg, outside the "
                        "model's validity (|alpha| <= 30 deg)")
    return TrimResult(
        states=np.array(x, dtype=float), inputs=np.array(u, dtype=float), residual=res,
        residual_norm=res_norm, success=True, message=str(sol.message),
        nfev=int(sol.nfev),
        signals={k: float(sig[k]) for k in ("Mach", "qbar", "Phi_choke", "T", "L", "D")},
        solved_for=solved_for, params=c, outside_envelope=tuple(
            b.split(" ", 1)[0] for b in beyond))


def _domain_message(exc: BaseException, x: Sequence[float], c: Mapping[str, Any]) -> str:
    """Say which quantity of the model left its domain at trial point ``x``."""
    return explain_domain_error(exc, x, c, where="a point the trim evaluated")


def _check_condition(V: Any, h: Any, gamma: Any) -> tuple[float, float, float]:
    for label, value in (("V", V), ("h", h), ("gamma", gamma)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
                or not math.isfinite(value):
            raise TrimError(f"{label} = {value!r} must be a finite number")
    if not V > 0.0:
        raise TrimError(f"V = {V!r} ft/s must be > 0")
    if not 0.0 <= h <= MAX_ALTITUDE_FT:
        raise TrimError(f"h = {h!r} ft must be in [0, {MAX_ALTITUDE_FT:.0f}] ft "
                        "(the standard atmosphere's range)")
    if not abs(gamma) < math.pi / 2:
        raise TrimError(f"gamma = {gamma!r} rad must satisfy |gamma| < pi/2")
    return float(V), float(h), float(gamma)


def _check_angle(value: Any, label: str, *, limit: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
            or not math.isfinite(value):
        raise TrimError(f"{label} = {value!r} must be a finite number [rad]")
    angle = float(value)
    if abs(angle) > limit:
        raise TrimError(f"{label} = {value!r} rad ({math.degrees(angle):.1f} deg) is "
                        f"beyond +/-{math.degrees(limit):.0f} deg")
    return angle
