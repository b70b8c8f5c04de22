"""The scenario's settings grouped by component: one frozen dataclass per part of the loop.

:class:`~ahv_analysis.controllers.scenario.Scenario` is all of them at once (it
inherits every group), so each field keeps its one flat name (``--set k_V=4``, a
scenario file's ``k_V = 4``, ``scenario.k_V``).  Each group holds its fields with
their defaults (the paper's Sect. 4, reasons in :mod:`ahv_analysis.controllers.scenario`),
the rule of each ranged field (:data:`RULES`, checked by
:func:`~ahv_analysis.controllers.scenario_rules.check_value` and
:meth:`~ahv_analysis.controllers.scenario_rules.Rule.holds`), the conditions between
its own fields (``_check``) and what it derives from them (the performance functions,
the nominal AoA, the uncertainty ranges).

=======================  ===========================================================
group                    fields
=======================  ===========================================================
:class:`Vehicle`         parameter set, choking, trim point, start, initial errors
:class:`CommandFilters`  step commands and the second-order filters
:class:`VelocityLoop`    velocity bound, gains and the adaptive law's settings
:class:`AltitudeLoops`   FPA, AoA and pitch-rate gains and bounds, nominal AoA, band
:class:`Actuators`       surface limits, servos and engine lag
:class:`Uncertainty`     the coefficient draw and the thrust disturbance
:class:`RunSettings`     duration, output samples, solver and its budget
=======================  ===========================================================
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

from ahv_analysis.controllers.laws import alpha_nominal
from ahv_analysis.controllers.performance import PerformanceFunction
from ahv_analysis.controllers.scenario_rules import (
    ALTITUDE, ANGLE_OF_ATTACK, DURATION, FRACTION, N_POINTS_MAX, NON_NEGATIVE, POSITIVE,
    Rule, ScenarioError)
from ahv_analysis.ops import NUMERIC

__all__ = ["Vehicle", "CommandFilters", "VelocityLoop", "AltitudeLoops", "Actuators",
           "Uncertainty", "RunSettings", "GROUPS", "RULES", "ACTUATOR_MODELS",
           "VELOCITY_FIELDS", "alpha_nominal_params"]

# Values of Scenario.actuators (see ahv_analysis.controllers.actuators).
ACTUATOR_MODELS = ("ideal", "second-order")

# The scenario fields the velocity law reads, each as the block parameter ``vel_<field>``.
VELOCITY_FIELDS = ("k_V", "beta_V_w0", "beta_V_winf", "beta_V_tau", "rho_V1", "rho_V2",
                   "kappa_V1", "kappa_V2", "eps", "c_tanh")


def _bounds_ordered(label: str, w0: float, winf: float) -> None:
    if not 0.0 < winf < w0:
        raise ScenarioError(f"beta_{label}: need 0 < winf < w0 (eq. (16)), got "
                            f"w0 = {w0!r}, winf = {winf!r}")


class _Group:
    """What every group has: the rules of its fields and the check of its conditions."""

    RULES: ClassVar[dict[str, Rule]] = {}

    def _check(self) -> None:
        """The conditions between the group's own fields (none unless it says)."""


@dataclasses.dataclass(frozen=True)
class Vehicle(_Group):
    """The vehicle and where a run starts: parameter set, choking, trim, initial errors."""

    # vehicle and initial condition (trim at V0, h0, gamma0 with alpha0 given)
    params: str = "an2020-substitute"
    choking: str = "rayleigh"
    V0: float = 6000.0
    h0: float = 80000.0
    gamma0_deg: float = 0.0
    alpha0_deg: float = 3.5
    # where a run starts (ahv_analysis.controllers.start): "consistent", the plant at its
    # own trim with the laws commanding that trim at t = 0 (the paper's Sect. 4), or
    # "zero-error", the nominal trim with zero errors (the former start)
    start: str = "consistent"
    # initial errors: the references start offset, the plant at its trim (Sect. 3.1)
    e_V0: float = 0.0
    e_h0: float = 0.0
    # choking-limit scale (None: the parameter set's choke_scale, 1 as shipped)
    choke_scale: float | None = None

    RULES: ClassVar[dict[str, Rule]] = {
        "V0": POSITIVE, "h0": ALTITUDE,
        "gamma0_deg": Rule(low=-90.0, high=90.0, open_low=True, open_high=True),
        "alpha0_deg": ANGLE_OF_ATTACK,
        "start": Rule(choices=("consistent", "zero-error")),
        "choke_scale": POSITIVE,
        "params": Rule(text="a string: a parameter set name or a TOML file"),
        "choking": Rule(text="a string: 'rayleigh' or a constant FER limit such as '0.9'"),
    }

    @property
    def choking_model(self) -> str | float:
        """The plant's choking setting: ``"rayleigh"`` or the constant FER limit (float).

        The one place the ``choking`` field is read: every plant, trim and compiled
        structure of the scenario takes this value.
        """
        return "rayleigh" if self.choking == "rayleigh" else float(self.choking)

    def _check(self) -> None:
        if self.choking == "rayleigh":
            return
        try:
            limit = float(self.choking)
        except (TypeError, ValueError):
            raise ScenarioError(f"choking = {self.choking!r}: 'rayleigh' or a constant "
                                "FER limit") from None
        if not (math.isfinite(limit) and limit > 0.0):
            raise ScenarioError(f"choking = {self.choking!r}: a constant FER limit must "
                                "be a finite number > 0")


@dataclasses.dataclass(frozen=True)
class CommandFilters(_Group):
    """The step commands and their second-order filters (``V_des``, ``h_ref``)."""

    # the steps the filters smooth [ft/s], [ft] (Sect. 4: 6000 -> 8000 ft/s, 80000 ->
    # 90000 ft)
    V_cmd: float = 8000.0
    h_cmd: float = 90000.0
    # one damping [-] and natural frequency [rad/s] for both filters
    filter_zeta: float = 0.9
    filter_omega_n: float = 0.02

    RULES: ClassVar[dict[str, Rule]] = {
        "V_cmd": POSITIVE, "h_cmd": ALTITUDE,
        "filter_zeta": POSITIVE, "filter_omega_n": POSITIVE,
    }


@dataclasses.dataclass(frozen=True)
class VelocityLoop(_Group):
    """The velocity loop: its bound, the FER law's gains and the adaptive law (29)-(31)."""

    beta_V_w0: float = 50.0
    beta_V_winf: float = 4.0
    beta_V_tau: float = 0.8
    k_V: float = 5.0
    # the governor (14) decays at k_V, the gain the law (29) cancels it with: None (the
    # default) is k_V itself; any other value is refused (it would break (20))
    k_V_governor: float | None = None
    rho_V1: float = 0.5
    rho_V2: float = 0.05
    kappa_V1: float = 5.0
    kappa_V2: float = 0.5
    eps: float = 0.1
    c_tanh: float = 0.2785
    theta_hat0: float = 0.0
    # initial estimate of Theta_Phi: this factor times the nominal thrust coefficients,
    # inside the projection box nominal +- projection_halfwidth, checked for AoA in
    # [proj_alpha_min_deg, proj_alpha_max_deg]
    theta_phi_hat0_scale: float = 1.0
    projection_halfwidth: float = 0.5
    proj_alpha_min_deg: float = -2.0
    proj_alpha_max_deg: float = 10.0

    RULES: ClassVar[dict[str, Rule]] = {
        "beta_V_w0": POSITIVE, "beta_V_winf": POSITIVE, "beta_V_tau": POSITIVE,
        "k_V": POSITIVE, "k_V_governor": POSITIVE, "rho_V1": POSITIVE,
        "rho_V2": POSITIVE, "kappa_V1": POSITIVE, "kappa_V2": POSITIVE, "eps": POSITIVE,
        "c_tanh": POSITIVE, "theta_hat0": NON_NEGATIVE, "theta_phi_hat0_scale": POSITIVE,
        "projection_halfwidth": Rule(low=0.0, high=1.0, open_low=True, open_high=True),
        "proj_alpha_min_deg": ANGLE_OF_ATTACK, "proj_alpha_max_deg": ANGLE_OF_ATTACK,
    }

    @property
    def beta_V(self) -> PerformanceFunction:
        """The velocity bound ``beta_V`` (16) [ft/s]."""
        return PerformanceFunction(self.beta_V_w0, self.beta_V_winf, self.beta_V_tau)

    def _check(self) -> None:
        if self.k_V_governor is not None and self.k_V_governor != self.k_V:
            raise ScenarioError(
                f"k_V_governor = {self.k_V_governor!r} must equal k_V = {self.k_V!r} (or be "
                "None): the FER law (29) cancels the governor's decay -k_V V_adj of (14) "
                "with k_V, and the error dynamics (20) hold only when the two are one gain")
        scale, half = self.theta_phi_hat0_scale, self.projection_halfwidth
        if not abs(scale - 1.0) <= half:
            raise ScenarioError(
                f"theta_phi_hat0_scale = {scale!r} must lie in [1 - projection_halfwidth, "
                f"1 + projection_halfwidth] = [{1.0 - half:g}, {1.0 + half:g}]: "
                "Theta_Phi_hat(0) starts inside the projection box")
        _bounds_ordered("V", self.beta_V_w0, self.beta_V_winf)
        if not self.proj_alpha_min_deg < self.proj_alpha_max_deg:
            raise ScenarioError(f"proj_alpha_min_deg = {self.proj_alpha_min_deg!r} must be "
                                f"below proj_alpha_max_deg = {self.proj_alpha_max_deg!r}")


def alpha_nominal_params(s: AltitudeLoops, prefix: str = "alt_") -> dict[str, float]:
    """The parameters of :func:`~ahv_analysis.controllers.laws.alpha_nominal` [rad].

    Parameters
    ----------
    s : AltitudeLoops
        The settings (a scenario).
    prefix : str, optional
        The block's prefix (default ``"alt_"``).

    Returns
    -------
    dict of str to float
        ``<prefix>alpha_nom_a``, ``<prefix>alpha_nom_b`` [rad], ``<prefix>alpha_nom_rate``
        [1/s].
    """
    return {f"{prefix}alpha_nom_a": math.radians(s.alpha_nom_a_deg),
            f"{prefix}alpha_nom_b": math.radians(s.alpha_nom_b_deg),
            f"{prefix}alpha_nom_rate": s.alpha_nom_rate}


@dataclasses.dataclass(frozen=True)
class AltitudeLoops(_Group):
    """The altitude loops: FPA governor, FPA, AoA and pitch-rate gains and bounds."""

    k_h: float = 0.02
    k_gamma: float = 0.5
    k_alpha: float = 8.0
    k_Q: float = 25.0
    alpha_nom_a_deg: float = 2.0
    alpha_nom_b_deg: float = 1.5
    alpha_nom_rate: float = 0.01
    beta_gamma_w0_deg: float = 0.4
    beta_gamma_winf_deg: float = 0.2
    beta_gamma_tau: float = 0.1
    beta_alpha_w0_deg: float = 0.4
    beta_alpha_winf_deg: float = 0.2
    beta_alpha_tau: float = 0.1
    beta_Q_w0_deg: float = 14.0
    beta_Q_winf_deg: float = 4.0
    beta_Q_tau: float = 0.1
    alpha_min_deg: float | None = None
    alpha_max_deg: float | None = None

    RULES: ClassVar[dict[str, Rule]] = {
        "k_h": POSITIVE, "k_gamma": POSITIVE, "k_alpha": POSITIVE, "k_Q": POSITIVE,
        "alpha_nom_rate": NON_NEGATIVE,
        **{f"beta_{loop}_{part}": POSITIVE for loop in ("gamma", "alpha", "Q")
           for part in ("w0_deg", "winf_deg", "tau")},
        "alpha_min_deg": ANGLE_OF_ATTACK, "alpha_max_deg": ANGLE_OF_ATTACK,
    }

    def _bound(self, loop: str) -> PerformanceFunction:
        return PerformanceFunction(math.radians(getattr(self, f"beta_{loop}_w0_deg")),
                                   math.radians(getattr(self, f"beta_{loop}_winf_deg")),
                                   getattr(self, f"beta_{loop}_tau"))

    @property
    def beta_gamma(self) -> PerformanceFunction:
        """The FPA bound ``beta_gamma`` [rad]."""
        return self._bound("gamma")

    @property
    def beta_alpha(self) -> PerformanceFunction:
        """The AoA bound ``beta_alpha`` [rad]."""
        return self._bound("alpha")

    @property
    def beta_Q(self) -> PerformanceFunction:
        """The pitch-rate bound ``beta_Q`` [rad/s]."""
        return self._bound("Q")

    def alpha_nom(self, t: Any, ops: Any = NUMERIC) -> Any:
        """Nominal AoA [rad] at time ``t`` [s], by :func:`~.laws.alpha_nominal`.

        ``ops=numpy`` evaluates it on an array of times.

        Parameters
        ----------
        t : float or ndarray
            Time [s].
        ops : optional
            The operations the law is evaluated with: ``ahv_analysis.ops.NUMERIC``
            (default, floats), ``numpy`` (arrays), or another set of
            :mod:`ahv_analysis.ops` (symbols, balls).

        Returns
        -------
        float or ndarray
            The nominal angle of attack [rad], of the shape of ``t``.
        """
        return alpha_nominal(t, alpha_nominal_params(self), ops)[0]

    def _check(self) -> None:
        for loop in ("gamma", "alpha", "Q"):
            _bounds_ordered(loop, getattr(self, f"beta_{loop}_w0_deg"),
                            getattr(self, f"beta_{loop}_winf_deg"))
        if self.alpha_min_deg is not None and self.alpha_max_deg is not None \
                and not self.alpha_min_deg < self.alpha_max_deg:
            raise ScenarioError(f"alpha_min_deg = {self.alpha_min_deg!r} must be below "
                                f"alpha_max_deg = {self.alpha_max_deg!r}")


@dataclasses.dataclass(frozen=True)
class Actuators(_Group):
    """The surfaces and the engine: limits, servos and lag (beyond the paper)."""

    # surfaces: the laws assume unlimited deflection; limits are an option
    limit_surfaces: bool = False
    surface_limit_deg: float = 30.0
    # actuators: "ideal" surfaces and engine do at once what they are told (the paper);
    # "second-order" puts limited surface servos and an engine lag behind the commands
    actuators: str = "ideal"
    surface_omega_n: float = 40.0
    surface_zeta: float = 0.7
    surface_rate_limit_deg_s: float = 60.0
    fer_time_constant_s: float = 0.1
    # the auxiliary system of the servo-aware variant tangent_aux
    # (ahv_analysis.baselines.auxiliary): its decay [1/s] and its elevator-gain scale [-]
    aux_decay: float = 1.0
    aux_gain_scale: float = 1.0

    RULES: ClassVar[dict[str, Rule]] = {
        "surface_limit_deg": Rule(low=0.0, high=90.0, open_low=True),
        "actuators": Rule(choices=ACTUATOR_MODELS),
        "surface_omega_n": POSITIVE, "surface_zeta": POSITIVE,
        "surface_rate_limit_deg_s": POSITIVE, "fer_time_constant_s": NON_NEGATIVE,
        "aux_decay": NON_NEGATIVE, "aux_gain_scale": NON_NEGATIVE,
    }


@dataclasses.dataclass(frozen=True)
class Uncertainty(_Group):
    """The coefficient draw of the simulated plant and the thrust disturbance."""

    # the plant's coefficients are drawn once per run (perturb_parameters) within these
    # fractions of the nominal set (None: ``uncertainty``), unless ``nominal``
    nominal: bool = False
    uncertainty: float = 0.2
    uncertainty_lift: float | None = None
    uncertainty_drag: float | None = None
    uncertainty_moment: float | None = None
    uncertainty_thrust: float = 0.0
    uncertainty_generalized_force: float = 0.0
    seed: int = 2020
    time_varying: bool = False
    # the relative thrust disturbance amplitude sin(frequency t)
    disturbance_amplitude: float = 0.05
    disturbance_frequency: float = 1.0

    RULES: ClassVar[dict[str, Rule]] = {
        **{name: FRACTION for name in (
            "uncertainty", "uncertainty_lift", "uncertainty_drag", "uncertainty_moment",
            "uncertainty_thrust", "uncertainty_generalized_force")},
        "seed": Rule(low=0, text="a non-negative integer"),
        "disturbance_amplitude": Rule(low=0.0, high=1.0, text="a fraction of the thrust "
                                      "in [0, 1]"),
        "disturbance_frequency": NON_NEGATIVE,
    }

    def uncertainty_fractions(self) -> dict[str, float]:
        """Largest relative deviation per perturbed coefficient group [fraction].

        ``uncertainty`` applies to the aerodynamic groups ``lift``, ``drag`` and
        ``moment`` unless ``uncertainty_<group>`` is given; ``thrust`` and
        ``generalized_force`` have their own fields (0 in the paper's scenario).
        Groups at 0 are left out; ``nominal = True`` gives an empty mapping.

        Returns
        -------
        dict of str to float
            Group name to its largest relative deviation.
        """
        if self.nominal:
            return {}
        out: dict[str, float] = {}
        for group in ("lift", "drag", "moment"):
            own = getattr(self, f"uncertainty_{group}")
            out[group] = self.uncertainty if own is None else own
        out["thrust"] = self.uncertainty_thrust
        out["generalized_force"] = self.uncertainty_generalized_force
        return {g: float(x) for g, x in out.items() if x > 0.0}


@dataclasses.dataclass(frozen=True)
class RunSettings(_Group):
    """How long a run is, how it is sampled and solved, and its budget."""

    # simulated time [s] and output samples (every 0.1 s)
    duration: float = 250.0
    n_points: int = 2501
    # the python-control path's solver and tolerances (the fast path: Rodas5P at these)
    method: str = "Radau"
    rtol: float = 1e-6
    atol: float = 1e-6
    # budget of a python-control run: it stops (a failure diagnostic, results kept)
    # after this many right-hand-side evaluations or this much wall time [s]
    max_evaluations: int = 1_000_000
    max_wall_s: float = 1800.0

    RULES: ClassVar[dict[str, Rule]] = {
        "duration": DURATION,
        "n_points": Rule(low=2, high=N_POINTS_MAX,
                         text=f"an integer in [2, {N_POINTS_MAX}]"),
        "method": Rule(choices=("LSODA", "Radau", "BDF", "RK45", "DOP853")),
        "rtol": Rule(low=0.0, high=1.0, open_low=True, open_high=True),
        "atol": POSITIVE,
        "max_evaluations": Rule(low=1, text="an integer >= 1 (right-hand-side "
                                "evaluations)"),
        "max_wall_s": Rule(low=0.0, open_low=True, text="a finite number of seconds > 0"),
    }


#: The groups, in the order of the scenario's fields.
GROUPS = (Vehicle, CommandFilters, VelocityLoop, AltitudeLoops, Actuators, Uncertainty,
          RunSettings)

#: Range of each ranged field, all groups together (other fields: type and finiteness).
RULES: dict[str, Rule] = {name: rule for group in GROUPS for name, rule in
                          group.RULES.items()}
