"""Scramjet: thrust (10), the FER saturation (13) and the thermal-choking limit.

The choking limit of the paper (its ref. [38]) is not public.  The default here is the
physics model described on the model page of the documentation
(``docs/model.md``, provenance: assumed): one oblique forebody shock of
deflection ``theta = ramp_angle + alpha`` from the free stream, an adiabatic inlet, and
a constant-area combustor under Rayleigh heat addition that chokes (exit Mach 1) when
the stagnation-temperature ratio reaches its Rayleigh maximum.

The oblique shock is solved in closed form (the weak root of the theta-beta-Mach cubic,
trigonometric form), so the hot path needs no iteration and the same code runs in
floats, in sympy and in the compiled fast path.  The tests hold it against the
``pygasflow`` solvers.

A constant limit and a user table ``Phi_choke(M, alpha)`` are the alternatives
(:class:`ChokingTable`, and the ``choking=`` option of
:func:`ahv_analysis.model.plant.ahv_plant`).
"""

import dataclasses

import numpy as np

from ahv_analysis.ops import NUMERIC

__all__ = [
    "thrust",
    "oblique_shock_angle",
    "post_shock_mach",
    "rayleigh_choking_ratio",
    "choking_fer",
    "fer_saturation",
    "ChokingModel",
    "RayleighChoking",
    "ConstantChoking",
    "ChokingTable",
    "RAYLEIGH",
    "CONSTANT",
    "as_choking_model",
]


def thrust(alpha, Phi, qbar, c, ops=NUMERIC):
    """Thrust per unit span, eq. (10) [lbf/ft].

    Parameters
    ----------
    alpha : float
        Angle of attack [rad].
    Phi : float
        Applied fuel-to-air equivalence ratio [-].
    qbar : float
        Dynamic pressure [lbf/ft^2].
    c : mapping
        Coefficients ``CT_0..CT_3``, ``CTPhi_0..CTPhi_3`` and ``S``.
    """
    a2 = alpha * alpha
    a3 = a2 * alpha
    base = c["CT_3"] * a3 + c["CT_2"] * a2 + c["CT_1"] * alpha + c["CT_0"]
    per_phi = c["CTPhi_3"] * a3 + c["CTPhi_2"] * a2 + c["CTPhi_1"] * alpha + c["CTPhi_0"]
    return qbar * c["S"] * (base + per_phi * Phi)


def oblique_shock_angle(mach, theta, gamma, ops=NUMERIC):
    """Weak oblique-shock wave angle [rad] for deflection ``theta`` [rad] (closed form).

    Beyond the detachment angle the cosine argument is clamped at -1 (and the
    discriminant at a tiny positive value), which evaluates a shock near detachment;
    callers that must refuse detached shocks check :func:`shock_detached` first.
    """
    m2 = mach * mach
    t = ops.tan(theta)
    a = 1.0 + 0.5 * (gamma - 1.0) * m2
    b = 1.0 + 0.5 * (gamma + 1.0) * m2
    disc = (m2 - 1.0) ** 2 - 3.0 * a * b * t * t
    lam = ops.sqrt(ops.clip(disc, 1e-12, 1e300))
    chi = ((m2 - 1.0) ** 3 - 9.0 * a * (a + 0.25 * (gamma + 1.0) * m2 * m2) * t * t) / lam ** 3
    chi = ops.clip(chi, -1.0, 1.0)
    tan_beta = (m2 - 1.0 + 2.0 * lam * ops.cos((4.0 * ops.pi + ops.acos(chi)) / 3.0)) \
        / (3.0 * a * t)
    return ops.atan(tan_beta)


def shock_detached(mach, theta, gamma):
    """True when no attached oblique shock exists (``theta`` beyond detachment).

    The weak and strong roots of the theta-beta-Mach cubic merge at detachment, where
    the cosine argument ``chi`` of the trigonometric solution reaches -1; beyond it
    ``chi < -1`` (well before the discriminant ``lambda^2`` turns negative).
    """
    m2 = mach * mach
    t = np.tan(theta)
    a = 1.0 + 0.5 * (gamma - 1.0) * m2
    b = 1.0 + 0.5 * (gamma + 1.0) * m2
    disc = (m2 - 1.0) ** 2 - 3.0 * a * b * t * t
    if disc <= 0.0:
        return True
    chi = ((m2 - 1.0) ** 3 - 9.0 * a * (a + 0.25 * (gamma + 1.0) * m2 * m2) * t * t) \
        / disc ** 1.5
    return bool(chi < -1.0)


def post_shock_mach(mach, theta, gamma, ops=NUMERIC):
    """Mach number behind the weak oblique shock of deflection ``theta`` [rad]."""
    beta = oblique_shock_angle(mach, theta, gamma, ops)
    mn1 = mach * ops.sin(beta)
    mn1_2 = mn1 * mn1
    mn2_2 = (1.0 + 0.5 * (gamma - 1.0) * mn1_2) / (gamma * mn1_2 - 0.5 * (gamma - 1.0))
    return ops.sqrt(mn2_2) / ops.sin(beta - theta)


def rayleigh_choking_ratio(mach, gamma):
    """Rayleigh-flow ratio ``T_t*/T_t`` that chokes a flow entering at ``mach``.

    ``(1 + g M^2)^2 / (2 (g + 1) M^2 (1 + (g - 1) M^2 / 2))``.
    """
    m2 = mach * mach
    return (1.0 + gamma * m2) ** 2 / (2.0 * (gamma + 1.0) * m2 * (1.0 + 0.5 * (gamma - 1.0) * m2))


def choking_fer(mach, alpha, temperature, c, ops=NUMERIC):
    """Thermal-choking FER limit of the assumed Rayleigh / oblique-shock model [-].

    Parameters
    ----------
    mach : float
        Free-stream Mach number [-].
    alpha : float
        Angle of attack [rad].
    temperature : float
        Free-stream static temperature [K].
    c : mapping
        ``ramp_angle`` [rad], ``gamma_inlet``, ``gamma_burn``, ``cp_burn`` [J/(kg K)],
        ``f_st``, ``H_f`` [J/kg], ``eta_c`` and ``choke_scale``.

    Notes
    -----
    ``choke_scale`` multiplies the limit: 1 is the model as derived.  It is the one
    place the scale enters, so the python-control plant and the generated fast path
    both see it.
    """
    gi = c["gamma_inlet"]
    m_comb = post_shock_mach(mach, c["ramp_angle"] + alpha, gi, ops)
    t_total = temperature * (1.0 + 0.5 * (gi - 1.0) * mach * mach)
    ratio = rayleigh_choking_ratio(m_comb, c["gamma_burn"])
    limit = c["cp_burn"] * t_total * (ratio - 1.0) / (c["f_st"] * c["H_f"] * c["eta_c"])
    return c["choke_scale"] * limit


def fer_saturation(Phi_com, Phi_cool, Phi_choke, ops=NUMERIC):
    """Applied FER, eq. (13): ``Phi_com`` limited to ``[Phi_cool, Phi_choke]``."""
    return ops.clip(Phi_com, Phi_cool, Phi_choke)


class ChokingModel:
    """A thermal-choking limit ``Phi_choke``: one object wherever the model is evaluated.

    Subclasses give :meth:`limit`; :attr:`kind` names the model and :attr:`key` is a
    hashable description of its structure (the compiled fast path generates one module
    per key).  The plant carries the model in its parameter dictionary under
    ``"choking"`` (:func:`ahv_analysis.model.plant.plant_params`).
    """

    kind = "abstract"
    symbolic = True  # can be evaluated with ops=SYMBOLIC

    @property
    def key(self):
        return (self.kind,)

    def limit(self, mach, alpha, temperature, c, ops=NUMERIC):
        """``Phi_choke`` at Mach ``mach``, AoA ``alpha`` [rad], free-stream ``temperature`` [K]."""
        raise NotImplementedError

    def __repr__(self):
        return f"{type(self).__name__}()"


class RayleighChoking(ChokingModel):
    """The assumed Rayleigh / oblique-shock limit (:func:`choking_fer`)."""

    kind = "rayleigh"

    def limit(self, mach, alpha, temperature, c, ops=NUMERIC):
        return choking_fer(mach, alpha, temperature, c, ops)


class ConstantChoking(ChokingModel):
    """A constant limit: the plant parameter ``choke_const`` [-]."""

    kind = "constant"

    def limit(self, mach, alpha, temperature, c, ops=NUMERIC):
        return c["choke_const"]


RAYLEIGH = RayleighChoking()
CONSTANT = ConstantChoking()


def as_choking_model(value):
    """The :class:`ChokingModel` behind a parameter dictionary's ``"choking"`` entry.

    Raises
    ------
    TypeError
        ``value`` is not a :class:`ChokingModel`.
    """
    if isinstance(value, ChokingModel):
        return value
    raise TypeError(f"choking = {value!r} must be a ChokingModel (RAYLEIGH, CONSTANT or a "
                    "ChokingTable)")


@dataclasses.dataclass(frozen=True)
class ChokingTable(ChokingModel):
    """A user table of the choking limit ``Phi_choke(M, alpha)``, bilinear inside.

    Parameters
    ----------
    mach : sequence of float
        Strictly increasing Mach numbers [-].
    alpha : sequence of float
        Strictly increasing angles of attack [rad].
    values : 2-D array_like
        ``values[i, j] = Phi_choke(mach[i], alpha[j])`` [-], positive.

    Outside the table the nearest edge value is used (documented clamp).
    """

    mach: tuple
    alpha: tuple
    values: tuple

    def __post_init__(self):
        mach = np.asarray(self.mach, dtype=float)
        alpha = np.asarray(self.alpha, dtype=float)
        values = np.asarray(self.values, dtype=float)
        for label, axis in (("mach", mach), ("alpha", alpha)):
            if axis.ndim != 1 or axis.size < 2 or np.any(np.diff(axis) <= 0):
                raise ValueError(f"ChokingTable {label} = {axis.tolist()} must be a "
                                 "strictly increasing sequence of at least 2 values")
        if values.shape != (mach.size, alpha.size):
            raise ValueError(f"ChokingTable values have shape {values.shape}; expected "
                             f"(len(mach), len(alpha)) = {(mach.size, alpha.size)}")
        if not np.all(np.isfinite(values)) or np.any(values <= 0):
            raise ValueError("ChokingTable values must be finite and > 0")
        object.__setattr__(self, "mach", tuple(mach))
        object.__setattr__(self, "alpha", tuple(alpha))
        object.__setattr__(self, "values", tuple(map(tuple, values)))
        from scipy.interpolate import RegularGridInterpolator   # a table only: stays light

        object.__setattr__(self, "_interp", RegularGridInterpolator(
            (mach, alpha), values, method="linear", bounds_error=False, fill_value=None))

    kind = "table"
    symbolic = False

    @property
    def key(self):
        return (self.kind, self.mach, self.alpha, self.values)

    def limit(self, mach, alpha, temperature, c, ops=NUMERIC):
        if ops.name != "numeric":
            raise TypeError("a ChokingTable is numeric only: its bilinear interpolation has "
                            "no symbolic form (use the Rayleigh model or a constant)")
        return self(mach, alpha)

    def __call__(self, mach, alpha):
        m = min(max(float(mach), self.mach[0]), self.mach[-1])
        a = min(max(float(alpha), self.alpha[0]), self.alpha[-1])
        return float(self._interp((m, a)))
