"""The simulation scenario as data: the paper's Sect. 4 study and its choices.

A :class:`Scenario` holds everything a closed-loop run needs: the parameter set, the
initial trim, the commands and filters, the performance functions, the gains, the
adaptive-law settings, the uncertainty draw, the thrust disturbance and the solver.
:func:`paper_scenario` is Sect. 4 of An et al. (2020); any field can be overridden
from Python (:meth:`Scenario.replace`), from a TOML/JSON file
(:func:`load_scenario`) or from the command line.

Angles are given in degrees at this boundary (names ending ``_deg``) and converted to
radians once, in :func:`controller_params`.

Choices the paper leaves open (see also ``README.md``):

* Adaptive velocity law (Remark 5), by a rule.  With ``a_V = min{2 k_V,
  kappa_V1/rho_V1, kappa_V2/rho_V2}`` and ``b_V = eps + kappa_V1 Theta^2/2 +
  kappa_V2 ||Theta_Phi||^2/2`` of (33), Remark 5 asks for small ``eps``, ``kappa_V1``,
  ``kappa_V2`` and for ``rho_Vi`` much smaller than ``kappa_Vi``.  The defaults take
  ``rho_Vi = kappa_Vi / (2 k_V)``: neither leakage limits ``a_V = 2 k_V = 10`` and each
  ``rho`` is ten times smaller than its ``kappa``.  ``kappa_V1 = 5`` (``rho_V1 =
  0.5``), ``eps = 0.1``: in ``studies/velocity_adaptation.py`` the final ``|e_V|``
  falls with ``kappa_V1`` (0.59 ft/s at 200, 0.058 at 5, 0.020 at 1 on the seed-2020
  draw with thrust also drawn) while the peak FER command does not change; below 5
  the gain is small and ``Theta_hat`` grows.  ``kappa_V2 = 0.5`` (``rho_V2 = 0.05``):
  with the rule the leakage ``kappa_V2/rho_V2 = 10`` 1/s dominates the update (31),
  whatever ``kappa_V2``, and ``Theta_Phi_hat`` settles on the inner edge of its
  projection box; only a slow update (``rho_V2 >> kappa_V2``, against Remark 5) lets
  it stay near its truth, and the tracking is the same either way (README).
  ``Theta_hat(0) = 0``.  ``Theta_Phi_hat(0)`` is ``theta_phi_hat0_scale`` (1) times the
  nominal ``Theta_Phi`` of the designer's parameter set; the projection box is
  ``nominal ± 50 %`` per component, checked at construction to keep
  ``Theta_Phi_hat^T Psi_Phi > 0`` for every AoA in ``[proj_alpha_min_deg,
  proj_alpha_max_deg]``.  ``c = 0.2785``.
* Start (``start``): ``"consistent"`` (default) puts the plant at the trim of the plant it
  flies and moves ``gamma(0)``, ``alpha(0)`` and the governor state ``V_adj(0)`` until the
  laws command that trim at ``t = 0`` (:mod:`ahv_analysis.controllers.start`);
  ``"zero-error"`` is the former start (nominal trim, zero errors, zero commands).
* Initial errors ``e_V0 = V(0) - V_ref(0)`` [ft/s] and ``e_h0 = h(0) - h_ref(0)`` [ft]
  (0): the plant starts at its trim and the references start offset
  (``V_des(0) = V0 - e_V0``, ``h_ref(0) = h0 - e_h0``).  ``|e_V0| < beta_V(0)`` is
  required; ``e_h0`` enters through (15), (35) and (48) and is refused when
  ``e_gamma(0)``, ``e_alpha(0)`` or ``e_Q(0)`` leaves its bound (with ``k_alpha = 8``
  the pitch-rate loop is the first to refuse: about 41 ft).
* ``choke_scale`` multiplies the choking FER limit (None: the parameter set's, 1).
* The thrust disturbance is ``0.05 sin(1.0 t)`` (relative); the frequency is ours.
* The aerodynamic coefficients are drawn once per run (``perturb_parameters``) with
  ``uncertainty = 0.2`` and ``seed = 2020``; ``nominal = True`` turns it off.
  ``uncertainty_lift``, ``_drag``, ``_moment`` (None: ``uncertainty``),
  ``uncertainty_thrust`` and ``uncertainty_generalized_force`` (0) set each group's
  range on their own; the paper's scenario draws the aerodynamic groups only.
* Duration 250 s (past the end of FER saturation the paper reports at 113 s).
* Actuators (:mod:`ahv_analysis.controllers.actuators`, beyond the paper).
  ``actuators = "ideal"`` (default): the surfaces take the laws' commands at once,
  unlimited unless ``limit_surfaces`` clips them to ``±surface_limit_deg`` (the
  paper's laws clip inside the altitude block; a replacement controller gets a clip
  block); the engine takes ``Phi_com`` at once.  ``actuators = "second-order"``:
  each surface is a second-order servo (``surface_omega_n`` [rad/s],
  ``surface_zeta``) limited to ``±surface_limit_deg`` and ``±surface_rate_limit_deg_s``,
  always; the engine follows ``Phi_com`` with a first-order lag of
  ``fer_time_constant_s`` [s] (0: no lag).  With ``"ideal"`` the servo and lag fields
  are not used.  Defaults 40 rad/s, 0.7, 60 deg/s, 0.1 s are assumptions (reasons in
  :mod:`ahv_analysis.controllers.actuators`).
* ``aux_decay`` (1 1/s) and ``aux_gain_scale`` (1) are read only by the servo-aware
  variant ``tangent_aux`` (:mod:`ahv_analysis.baselines.auxiliary`,
  ``docs/guide-design.md``): the leakage of its auxiliary system and the scale of its
  elevator-effectiveness estimate.
* Solver: ``method`` (``Radau``), ``rtol``, ``atol`` (1e-6) of the python-control
  path (the fast path always integrates with Rodas5P at ``rtol``, ``atol``), and the
  python-control path's budget: a run stops after ``max_evaluations`` right-hand-side
  evaluations (default 1,000,000, about 24 times the 42,006 of the 250-s paper run;
  raise it for much longer runs) or ``max_wall_s`` seconds of wall time (default
  1800), with a failure diagnostic ("integration failed at t = ... s: the evaluation
  budget was reached ...") and the results kept up to there, as the fast path stops
  a loop whose step size falls below its floor.  A stiff loop then ends instead of
  running for hours.
"""

from __future__ import annotations

from typing import Any
import dataclasses
import functools
import json
import math
import tomllib
import types
import typing
from pathlib import Path

import numpy as np

from ahv_analysis.controllers import laws
from ahv_analysis.controllers.laws import alpha_nominal
from ahv_analysis.controllers.performance import PerformanceFunction
from ahv_analysis.ops import NUMERIC

from ahv_analysis._types import PathLike

__all__ = ["Scenario", "ScenarioError", "paper_scenario", "load_scenario",
           "controller_params", "parameter_sets", "initial_references", "PAPER_REPORTED",
           "FIELD_RULES", "Rule", "check_field", "parse_field", "check_duration",
           "DURATION_MAX_S", "N_POINTS_MAX",
           "ACTUATOR_MODELS"]

# Values of Scenario.actuators (see ahv_analysis.controllers.actuators).
ACTUATOR_MODELS = ("ideal", "second-order")

# Values the paper reports for its own run (Sect. 4), set beside ours in summaries.
PAPER_REPORTED = {
    "t_precision_V_s": 0.71,
    "final_abs_eV_ftps_below": 0.15,
    "fer_saturation_end_s": 113.0,
    "bounds_held": True,
    "alpha_band_held": True,
    "trim_Phi": 0.452,
    "trim_delta_c_deg": 2.52,
    "trim_delta_e_deg": 15.4,
    "trim_eta1": 0.832,
    "trim_eta2": 0.121,
}


class ScenarioError(ValueError):
    """A scenario that is inconsistent or outside what the laws allow."""


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A closed-loop run of the An et al. (2020) controller (defaults: Sect. 4)."""

    # vehicle and initial condition (trim at V0, h0, gamma0 with alpha0 given)
    params: str = "an2020-substitute"
    choking: str = "rayleigh"
    V0: float = 6000.0
    h0: float = 80000.0
    gamma0_deg: float = 0.0
    alpha0_deg: float = 3.5
    # commands and second-order filters
    V_cmd: float = 8000.0
    h_cmd: float = 90000.0
    filter_zeta: float = 0.9
    filter_omega_n: float = 0.02
    # velocity loop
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
    projection_halfwidth: float = 0.5
    proj_alpha_min_deg: float = -2.0
    proj_alpha_max_deg: float = 10.0
    # altitude loop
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
    # surfaces: the laws assume unlimited deflection; limits are an option
    limit_surfaces: bool = False
    surface_limit_deg: float = 30.0
    # where a run starts (ahv_analysis.controllers.start): "consistent", the plant at its
    # own trim with the laws commanding that trim at t = 0 (the paper's Sect. 4), or
    # "zero-error", the nominal trim with zero errors (the former start)
    start: str = "consistent"
    # initial errors: the references start offset, the plant at its trim (Sect. 3.1)
    e_V0: float = 0.0
    e_h0: float = 0.0
    # choking-limit scale (None: the parameter set's choke_scale, 1 as shipped)
    choke_scale: float | None = None
    # initial estimate of Theta_Phi: this factor times the nominal thrust coefficients
    theta_phi_hat0_scale: float = 1.0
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
    # uncertainty and disturbance
    nominal: bool = False
    uncertainty: float = 0.2
    uncertainty_lift: float | None = None
    uncertainty_drag: float | None = None
    uncertainty_moment: float | None = None
    uncertainty_thrust: float = 0.0
    uncertainty_generalized_force: float = 0.0
    seed: int = 2020
    time_varying: bool = False
    disturbance_amplitude: float = 0.05
    disturbance_frequency: float = 1.0
    # run
    duration: float = 250.0
    n_points: int = 2501
    method: str = "Radau"
    rtol: float = 1e-6
    atol: float = 1e-6
    # budget of a python-control run: it stops (a failure diagnostic, results kept)
    # after this many right-hand-side evaluations or this much wall time [s]
    max_evaluations: int = 1_000_000
    max_wall_s: float = 1800.0

    def __post_init__(self):
        _validate(self)

    def replace(self, **changes):
        """A copy with some fields changed (validated); unknown names are refused.

        Returns
        -------
        Scenario
            The new scenario; this one is unchanged.

        Raises
        ------
        ScenarioError
            A name that is not a scenario field, or an invalid value.
        """
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise ScenarioError(f"unknown scenario field(s) {', '.join(unknown)}; known: "
                                f"{', '.join(f.name for f in dataclasses.fields(self))}")
        return dataclasses.replace(self, **changes)

    def to_dict(self):
        """All fields as a JSON-ready dictionary.

        Returns
        -------
        dict
            Field name to value, in the fields' units (see ``docs/controllers.md``).
        """
        return dataclasses.asdict(self)

    @property
    def choking_model(self):
        """The plant's choking setting: ``"rayleigh"`` or the constant FER limit (float).

        The one place the ``choking`` field is read: every plant, trim and compiled
        structure of the scenario takes this value.
        """
        return "rayleigh" if self.choking == "rayleigh" else float(self.choking)

    def uncertainty_fractions(self):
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
        out = {}
        for group in ("lift", "drag", "moment"):
            own = getattr(self, f"uncertainty_{group}")
            out[group] = self.uncertainty if own is None else own
        out["thrust"] = self.uncertainty_thrust
        out["generalized_force"] = self.uncertainty_generalized_force
        return {g: float(x) for g, x in out.items() if x > 0.0}

    # performance functions in native units -----------------------------------------
    @property
    def beta_V(self):
        return PerformanceFunction(self.beta_V_w0, self.beta_V_winf, self.beta_V_tau)

    @property
    def beta_gamma(self):
        return PerformanceFunction(math.radians(self.beta_gamma_w0_deg),
                                   math.radians(self.beta_gamma_winf_deg),
                                   self.beta_gamma_tau)

    @property
    def beta_alpha(self):
        return PerformanceFunction(math.radians(self.beta_alpha_w0_deg),
                                   math.radians(self.beta_alpha_winf_deg),
                                   self.beta_alpha_tau)

    @property
    def beta_Q(self):
        return PerformanceFunction(math.radians(self.beta_Q_w0_deg),
                                   math.radians(self.beta_Q_winf_deg), self.beta_Q_tau)

    def alpha_nom(self, t, ops=NUMERIC):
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
        return alpha_nominal(t, _alpha_nominal_params(self), ops)[0]


def paper_scenario(**overrides: Any) -> Scenario:
    """The simulation study of Sect. 4, with ``overrides`` applied.

    Returns
    -------
    Scenario
        The paper's scenario, with the fields named in ``overrides`` replaced
        (validated, see :meth:`Scenario.replace`).

    Examples
    --------
    >>> from ahv_analysis import paper_scenario
    >>> s = paper_scenario(duration=1.0)
    >>> s.V0, s.h0, s.V_cmd, s.h_cmd, s.duration
    (6000.0, 80000.0, 8000.0, 90000.0, 1.0)
    """
    return Scenario().replace(**overrides) if overrides else Scenario()


def load_scenario(path: PathLike, **overrides: Any) -> Scenario:
    """Read a scenario from a TOML or JSON file of field values (others default).

    Parameters
    ----------
    path : str or os.PathLike
        A ``.json`` file, or a TOML file (any other suffix) of scenario fields, at
        the top level or in one ``[scenario]`` table.

    Returns
    -------
    Scenario
        The scenario of the file, with ``overrides`` applied after it.

    Raises
    ------
    ScenarioError
        Unreadable file, a top level that is not a table, a section other than
        ``[scenario]``, an unknown field, a value of the wrong type or range (the
        message names the file, the field, the value and the rule), or an inconsistent
        scenario.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from ahv_analysis import load_scenario
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "short.toml").write_text("[scenario]\\nduration = 2.0\\n")
    >>> s = load_scenario(folder / "short.toml", k_V=4.0)
    >>> s.duration, s.k_V, s.V0
    (2.0, 4.0, 6000.0)
    >>> import shutil; shutil.rmtree(folder)
    """
    path = Path(path)
    if path.is_dir():
        raise ScenarioError(f"scenario file {str(path)!r} is a folder; give a TOML or JSON "
                            "file")
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist")
    try:
        text = path.read_text()
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (OSError, ValueError) as exc:
        raise ScenarioError(f"cannot read scenario file {str(path)!r}: {exc}") from exc
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario file {str(path)!r}: the top level is a "
                            f"{type(data).__name__}; expected a table of scenario fields "
                            "(or one [scenario] table)")
    if "scenario" in data:
        extra = sorted(set(data) - {"scenario"})
        if extra:
            raise ScenarioError(f"scenario file {str(path)!r}: unknown section(s) or "
                                f"key(s) {', '.join(extra)} beside [scenario]")
        data = data["scenario"]
        if not isinstance(data, dict):
            raise ScenarioError(f"scenario file {str(path)!r}: scenario = {data!r} must "
                                "be a table of fields")
    data = dict(data)
    data.update(overrides)
    try:
        return Scenario().replace(**data)
    except ScenarioError as exc:
        raise ScenarioError(f"scenario file {str(path)!r}: {exc}") from exc


def parameter_sets(scenario, *, seed=None):
    """The designer's nominal set and the simulated plant's set of ``scenario``.

    The nominal set is ``scenario.params`` with ``choke_scale`` applied when the
    scenario gives one; the plant's set is drawn from it by
    :func:`~ahv_analysis.model.parameters.perturb_parameters` with
    :meth:`Scenario.uncertainty_fractions` and the scenario's seed (the nominal set
    itself when no group is perturbed).

    Parameters
    ----------
    scenario : Scenario
    seed : int, optional
        Draw with this seed instead of ``scenario.seed``: the sets of
        ``scenario.replace(seed=seed)``, without validating a new scenario (a Monte
        Carlo worker draws thousands).

    Returns
    -------
    tuple of ParameterSet
        ``(nominal, plant)``.
    """
    from ahv_analysis.model.parameters import load_parameters, perturb_parameters

    nominal = load_parameters(scenario.params)
    if scenario.choke_scale is not None:
        nominal = nominal.with_overrides({"choke_scale": scenario.choke_scale},
                                         source="scenario choke_scale (stated choice)",
                                         name=nominal.name)
    fractions = scenario.uncertainty_fractions()
    if not fractions:
        return nominal, nominal
    return nominal, perturb_parameters(
        nominal, uncertainty=fractions, seed=scenario.seed if seed is None else seed,
        time_varying=scenario.time_varying)


def controller_params(scenario, nominal_set):
    """Parameters of every controller block for ``scenario``.

    Parameters
    ----------
    scenario : Scenario
    nominal_set : ParameterSet
        The designer's nominal model (for ``mass``, ``S``, ``g0``, the signs of
        ``g_gamma`` and ``g_Q``, and ``Theta_Phi_hat(0)``).

    Returns
    -------
    dict
        ``{"velocity": {...}, "altitude": {...}, "theta_phi0": (4 floats)}``.
    """
    s = scenario
    theta_phi_nom = tuple(nominal_set[k] for k in ("CTPhi_3", "CTPhi_2", "CTPhi_1",
                                                   "CTPhi_0"))
    theta_phi0 = tuple(s.theta_phi_hat0_scale * v for v in theta_phi_nom)
    half = s.projection_halfwidth
    lo = tuple(v - half * abs(v) for v in theta_phi_nom)
    hi = tuple(v + half * abs(v) for v in theta_phi_nom)
    _check_projection_box(lo, hi, math.radians(s.proj_alpha_min_deg),
                          math.radians(s.proj_alpha_max_deg))
    vel = {
        "vel_k_V": s.k_V, "vel_w0": s.beta_V_w0, "vel_winf": s.beta_V_winf,
        "vel_tau": s.beta_V_tau, "vel_rho1": s.rho_V1, "vel_rho2": s.rho_V2,
        "vel_kappa1": s.kappa_V1, "vel_kappa2": s.kappa_V2, "vel_eps": s.eps,
        "vel_c": s.c_tanh, "vel_mass": nominal_set["mass"], "vel_S": nominal_set["S"],
        "vel_g": nominal_set["g0"],
    }
    for i in range(4):
        vel[f"vel_box_lo_{i}"] = lo[i]
        vel[f"vel_box_hi_{i}"] = hi[i]
    sign_g_gamma = float(np.sign(nominal_set["CL_dc"]))
    sign_g_Q = float(np.sign(nominal_set["CM_de"]))
    if sign_g_gamma == 0.0:
        raise ScenarioError("C_L^dc = 0 in the parameter set: the CDA law (41) needs a "
                            "canard with lift effectiveness (sign(g_gamma) != 0)")
    if sign_g_Q == 0.0:
        raise ScenarioError("C_M^de = 0 in the parameter set: the EDA law (56) needs "
                            "sign(g_Q) != 0")
    alt = _altitude_params(s, sign_g_gamma, sign_g_Q)
    return {"velocity": vel, "altitude": alt, "theta_phi0": theta_phi0}


def initial_references(scenario):
    """Initial states of the command filters: ``(V_des(0), h_ref(0))`` [ft/s, ft].

    The plant starts at its trim ``(V0, h0)``; the references start offset by the
    initial errors, ``V_des(0) = V0 - e_V0`` (with ``V_adj(0) = 0``, so
    ``e_V(0) = V(0) - V_ref(0) = e_V0``) and ``h_ref(0) = h0 - e_h0``.
    """
    return scenario.V0 - scenario.e_V0, scenario.h0 - scenario.e_h0


def _altitude_params(s, sign_g_gamma, sign_g_Q):
    """``alt_*`` parameters of the altitude controller for scenario ``s``."""
    limit = math.radians(s.surface_limit_deg) if s.limit_surfaces else None
    bg, ba, bq = s.beta_gamma, s.beta_alpha, s.beta_Q
    return {
        "alt_k_gamma": s.k_gamma, "alt_k_alpha": s.k_alpha, "alt_k_Q": s.k_Q,
        "alt_bg_w0": bg.w0, "alt_bg_winf": bg.winf, "alt_bg_tau": bg.tau,
        "alt_ba_w0": ba.w0, "alt_ba_winf": ba.winf, "alt_ba_tau": ba.tau,
        "alt_bq_w0": bq.w0, "alt_bq_winf": bq.winf, "alt_bq_tau": bq.tau,
        **_alpha_nominal_params(s),
        "alt_sign_g_gamma": sign_g_gamma, "alt_sign_g_Q": sign_g_Q,
        "alt_limit_dc": limit, "alt_limit_de": limit,
    }


def _alpha_nominal_params(s, prefix="alt_"):
    """The parameters of :func:`~ahv_analysis.controllers.laws.alpha_nominal` [rad]."""
    return {f"{prefix}anom_a": math.radians(s.alpha_nom_a_deg),
            f"{prefix}anom_b": math.radians(s.alpha_nom_b_deg),
            f"{prefix}anom_rate": s.alpha_nom_rate}


def _check_projection_box(lo, hi, alpha_min, alpha_max):
    """Refuse a box in which ``Theta_Phi_hat^T [a^3, a^2, a, 1]`` can reach zero."""
    alphas = np.linspace(alpha_min, alpha_max, 2001)
    powers = np.stack([alphas ** 3, alphas ** 2, alphas, np.ones_like(alphas)])
    lo_a, hi_a = np.asarray(lo)[:, None], np.asarray(hi)[:, None]
    worst = np.sum(np.where(powers > 0, lo_a, hi_a) * powers, axis=0)
    if np.min(worst) <= 0.0:
        i = int(np.argmin(worst))
        raise ScenarioError(
            f"projection box of Theta_Phi_hat admits Theta_Phi_hat^T Psi_Phi <= 0 at "
            f"alpha = {math.degrees(alphas[i]):.2f} deg (value {worst[i]:.3g}); the FER "
            "law (29) divides by it: narrow projection_halfwidth or the AoA range")


# -------------------------------------------------------------------------------------
# Validation, table-driven: every field is checked against its annotation (type, and
# finiteness for numbers), then against its rule in FIELD_RULES, then the cross-field
# conditions.  A new field gets its type check for free and its range with one line.

#: Longest simulated time a scenario may ask for [s] (40 times the paper's 250 s).
DURATION_MAX_S = 10000.0
#: Most output samples a run may ask for (10 per second over DURATION_MAX_S).
N_POINTS_MAX = 100001


@dataclasses.dataclass(frozen=True)
class Rule:
    """A range (or a set of choices) a scenario field must satisfy.

    ``low``/``high`` bound the value (``None``: unbounded), ``open_low``/``open_high``
    exclude the bound itself, ``choices`` lists the allowed values, ``text`` says the
    rule in the refusal message (default: built from the bounds).
    """

    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False
    choices: tuple = ()
    text: str = ""

    def holds(self, value):
        if self.choices:
            return value in self.choices
        if self.low is not None and not (value > self.low if self.open_low
                                         else value >= self.low):
            return False
        return self.high is None or (value < self.high if self.open_high
                                     else value <= self.high)

    def describe(self):
        if self.text:
            return self.text
        if self.choices:
            return "one of " + ", ".join(map(repr, self.choices))
        if self.high is None:
            return f"a finite number {'>' if self.open_low else '>='} {self.low:g}"
        if self.low is None:
            return f"a finite number {'<' if self.open_high else '<='} {self.high:g}"
        return (f"a number in {'(' if self.open_low else '['}{self.low:g}, {self.high:g}"
                f"{')' if self.open_high else ']'}")


_POS = Rule(low=0.0, open_low=True)
_FRACTION = Rule(low=0.0, high=1.0, open_high=True, text="a fraction in [0, 1)")
_NONNEG = Rule(low=0.0)
_ALT = Rule(low=0.0, high=282152.0, text="an altitude in [0, 282152] ft (the standard "
            "atmosphere's range)")
_AOA = Rule(low=-30.0, high=30.0, text="an angle of attack in [-30, 30] deg (the model's "
            "validity)")

#: Range of each field (fields not listed: type and finiteness only).
FIELD_RULES = {
    "V0": _POS, "h0": _ALT,
    "gamma0_deg": Rule(low=-90.0, high=90.0, open_low=True, open_high=True),
    "alpha0_deg": _AOA,
    "V_cmd": _POS, "h_cmd": _ALT,
    "filter_zeta": _POS, "filter_omega_n": _POS,
    "beta_V_w0": _POS, "beta_V_winf": _POS, "beta_V_tau": _POS,
    "k_V": _POS, "k_V_governor": _POS, "rho_V1": _POS, "rho_V2": _POS,
    "kappa_V1": _POS, "kappa_V2": _POS, "eps": _POS, "c_tanh": _POS,
    "theta_hat0": _NONNEG,
    "projection_halfwidth": Rule(low=0.0, high=1.0, open_low=True, open_high=True),
    "proj_alpha_min_deg": _AOA, "proj_alpha_max_deg": _AOA,
    "k_h": _POS, "k_gamma": _POS, "k_alpha": _POS, "k_Q": _POS,
    "alpha_nom_rate": _NONNEG,
    "beta_gamma_w0_deg": _POS, "beta_gamma_winf_deg": _POS, "beta_gamma_tau": _POS,
    "beta_alpha_w0_deg": _POS, "beta_alpha_winf_deg": _POS, "beta_alpha_tau": _POS,
    "beta_Q_w0_deg": _POS, "beta_Q_winf_deg": _POS, "beta_Q_tau": _POS,
    "alpha_min_deg": _AOA, "alpha_max_deg": _AOA,
    "surface_limit_deg": Rule(low=0.0, high=90.0, open_low=True),
    "actuators": Rule(choices=ACTUATOR_MODELS),
    "start": Rule(choices=("consistent", "zero-error")),
    "surface_omega_n": _POS, "surface_zeta": _POS, "surface_rate_limit_deg_s": _POS,
    "fer_time_constant_s": _NONNEG,
    "aux_decay": _NONNEG, "aux_gain_scale": _NONNEG,
    "uncertainty": _FRACTION,
    "uncertainty_lift": _FRACTION, "uncertainty_drag": _FRACTION,
    "uncertainty_moment": _FRACTION, "uncertainty_thrust": _FRACTION,
    "uncertainty_generalized_force": _FRACTION,
    "choke_scale": _POS, "theta_phi_hat0_scale": _POS,
    "seed": Rule(low=0, text="a non-negative integer"),
    "disturbance_amplitude": Rule(low=0.0, high=1.0, text="a fraction of the thrust in "
                                  "[0, 1]"),
    "disturbance_frequency": _NONNEG,
    "duration": Rule(low=0.0, high=DURATION_MAX_S, open_low=True,
                     text=f"a finite number > 0 and <= {DURATION_MAX_S:g} s"),
    "n_points": Rule(low=2, high=N_POINTS_MAX,
                     text=f"an integer in [2, {N_POINTS_MAX}]"),
    "method": Rule(choices=("LSODA", "Radau", "BDF", "RK45", "DOP853")),
    "params": Rule(text="a string: a parameter set name or a TOML file"),
    "choking": Rule(text="a string: 'rayleigh' or a constant FER limit such as '0.9'"),
    "rtol": Rule(low=0.0, high=1.0, open_low=True, open_high=True),
    "atol": _POS,
    "max_evaluations": Rule(low=1, text="an integer >= 1 (right-hand-side evaluations)"),
    "max_wall_s": Rule(low=0.0, open_low=True, text="a finite number of seconds > 0"),
}


def check_field(name, value, annotation):
    """``value`` converted to the field's type, or :class:`ScenarioError`.

    Numbers (``float``) accept an integer and must be finite; ``int`` needs an integer
    (not a bool); ``bool`` needs ``True``/``False`` (not ``"false"`` or ``0``);
    ``X | None`` accepts ``None``; other annotations are taken as they are.
    """
    options = typing.get_args(annotation) if isinstance(annotation, types.UnionType) \
        else (annotation,)
    if value is None:
        if type(None) in options:
            return None
        raise ScenarioError(f"{name} = None: a value is needed")
    kinds = [k for k in options if k is not type(None)]
    rule = FIELD_RULES.get(name)
    # A value of another declared kind (a mapping, a tuple, ...) is that kind's to check.
    others = tuple(typing.get_origin(k) or k for k in kinds
                   if (typing.get_origin(k) or k) not in (float, int, bool, str))
    others = tuple(k for k in others if isinstance(k, type))
    if others and isinstance(value, others):
        return value
    if float in kinds:
        if isinstance(value, (bool, np.bool_)) \
                or not isinstance(value, (int, float, np.integer, np.floating)) \
                or not math.isfinite(value):
            raise ScenarioError(f"{name} = {value!r} must be "
                                f"{rule.describe() if rule else 'a finite number'}")
        return float(value)
    if int in kinds:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise ScenarioError(f"{name} = {value!r} must be "
                                f"{rule.describe() if rule else 'an integer'}")
        return int(value)
    if bool in kinds:
        if not isinstance(value, (bool, np.bool_)):
            raise ScenarioError(f"{name} = {value!r} must be true or false (a boolean, "
                                "not a string or a number)")
        return bool(value)
    if str in kinds:
        if not isinstance(value, str):
            raise ScenarioError(f"{name} = {value!r} must be "
                                f"{rule.describe() if rule else 'a string'}")
        return value
    return value


def parse_field(name, text):
    """The value of field ``name`` written as ``text`` (``--set name=text``), checked.

    Raises
    ------
    ScenarioError
        Unknown field, or a text that is not of the field's type or range.
    """
    fields = {f.name: f for f in dataclasses.fields(Scenario)}
    if name not in fields:
        raise ScenarioError(f"--set {name!r}: unknown scenario field; known: "
                            f"{', '.join(fields)}")
    annotation = _field_types()[name]
    options = typing.get_args(annotation) if isinstance(annotation, types.UnionType) \
        else (annotation,)
    low = text.strip().lower()
    if type(None) in options and low == "none":
        return None
    if bool in options:
        if low in ("1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off"):
            return False
        raise ScenarioError(f"--set {name}={text!r}: expected true or false")
    if int in options:
        try:
            return int(text)
        except ValueError:
            raise ScenarioError(f"--set {name}={text!r}: expected an integer") from None
    if float in options:
        try:
            value = float(text)
        except ValueError:
            raise ScenarioError(f"--set {name}={text!r}: expected a number") from None
        rule = FIELD_RULES.get(name)
        if not math.isfinite(value):
            raise ScenarioError(f"--set {name}={text!r}: must be "
                                f"{rule.describe() if rule else 'a finite number'}")
        return value
    return text


def check_duration(value, flag="--duration"):
    """``value`` [s] if it is a finite number in ``(0, DURATION_MAX_S]``, else refused."""
    rule = FIELD_RULES["duration"]
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or not rule.holds(value):
        raise ScenarioError(f"{flag} {value!r}: must be {rule.describe()}")
    return float(value)


@functools.cache
def _field_types(cls=None):
    """Each field's annotation as a type (the module defers annotations to strings)."""
    return typing.get_type_hints(Scenario if cls is None else cls)


def _validate(s):
    types_ = _field_types(type(s))
    for field in dataclasses.fields(s):
        value = check_field(field.name, getattr(s, field.name), types_[field.name])
        if value is not getattr(s, field.name):
            object.__setattr__(s, field.name, value)
        rule = FIELD_RULES.get(field.name)
        if rule is not None and isinstance(value, (int, float, str)) \
                and not rule.holds(value):
            raise ScenarioError(f"{field.name} = {value!r} must be {rule.describe()}")
    if s.k_V_governor is not None and s.k_V_governor != s.k_V:
        raise ScenarioError(
            f"k_V_governor = {s.k_V_governor!r} must equal k_V = {s.k_V!r} (or be None): "
            "the FER law (29) cancels the governor's decay -k_V V_adj of (14) with k_V, "
            "and the error dynamics (20) hold only when the two are one gain")
    scale = s.theta_phi_hat0_scale
    if not abs(scale - 1.0) <= s.projection_halfwidth:
        raise ScenarioError(
            f"theta_phi_hat0_scale = {scale!r} must lie in [1 - projection_halfwidth, "
            f"1 + projection_halfwidth] = [{1.0 - s.projection_halfwidth:g}, "
            f"{1.0 + s.projection_halfwidth:g}]: Theta_Phi_hat(0) starts inside the "
            "projection box")
    for label in ("V", "gamma", "alpha", "Q"):
        w0 = getattr(s, f"beta_{label}_w0" + ("" if label == "V" else "_deg"))
        winf = getattr(s, f"beta_{label}_winf" + ("" if label == "V" else "_deg"))
        if not 0.0 < winf < w0:
            raise ScenarioError(f"beta_{label}: need 0 < winf < w0 (eq. (16)), got "
                                f"w0 = {w0!r}, winf = {winf!r}")
    if not s.proj_alpha_min_deg < s.proj_alpha_max_deg:
        raise ScenarioError(f"proj_alpha_min_deg = {s.proj_alpha_min_deg!r} must be below "
                            f"proj_alpha_max_deg = {s.proj_alpha_max_deg!r}")
    if s.alpha_min_deg is not None and s.alpha_max_deg is not None \
            and not s.alpha_min_deg < s.alpha_max_deg:
        raise ScenarioError(f"alpha_min_deg = {s.alpha_min_deg!r} must be below "
                            f"alpha_max_deg = {s.alpha_max_deg!r}")
    if s.choking != "rayleigh":
        try:
            limit = float(s.choking)
        except (TypeError, ValueError):
            raise ScenarioError(f"choking = {s.choking!r}: 'rayleigh' or a constant "
                                "FER limit") from None
        if not (math.isfinite(limit) and limit > 0.0):
            raise ScenarioError(f"choking = {s.choking!r}: a constant FER limit must be "
                                "a finite number > 0")
    _check_alpha_band(s)
    _check_initial_errors(s)


def _check_initial_errors(s):
    """Refuse initial errors outside their bounds at ``t = 0`` (tangent laws (18), (39)).

    ``|e_V0| < beta_V(0)``; ``e_h0`` enters through the FPA governor (15),
    ``gamma_ref(0) = asin(-k_h e_h0 / V0)``, and then the AoA and pitch-rate errors
    through (35) and (48): each must stay below its bound at ``t = 0`` (the plant at its
    trim: ``gamma = gamma0``, ``alpha = alpha0``, ``Q = 0``).
    """
    if not abs(s.e_V0) < s.beta_V_w0:
        raise ScenarioError(
            f"e_V0 = {s.e_V0!r} ft/s: |e_V(0)| must be below beta_V(0) = varpi_V,0 = "
            f"{s.beta_V_w0!r} ft/s (the tangent transform (18) needs |e_V| < beta_V)")
    V_des0, h_ref0 = initial_references(s)
    arg = laws.fpa_governor_argument(s.h0, h_ref0, 0.0, s.V0, s.k_h)
    if not -1.0 <= arg <= 1.0:
        raise ScenarioError(
            f"e_h0 = {s.e_h0!r} ft: the FPA governor (15) argument -k_h e_h0 / V0 = "
            f"{arg:.6g} leaves [-1, 1]")
    p = _altitude_params(s, 1.0, 1.0)
    gamma_ref0 = laws.fpa_reference(s.h0, h_ref0, 0.0, s.V0, s.k_h)
    r = laws.altitude_law(0.0, math.radians(s.gamma0_deg), gamma_ref0,
                          math.radians(s.alpha0_deg), 0.0, p)
    for loop, err, bnd, why in (("flight-path angle", "e_gamma", "beta_gamma", "(15)"),
                                ("angle of attack", "e_alpha", "beta_alpha",
                                 "(15) and (35)"),
                                ("pitch rate", "e_Q", "beta_Q", "(15), (35) and (48)")):
        if not abs(r[err]) < r[bnd]:
            unit = "deg/s" if err == "e_Q" else "deg"
            raise ScenarioError(
                f"{loop} loop: initial error {err}(0) = {math.degrees(r[err]):.6g} {unit} "
                f"is outside +-{bnd}(0) = {math.degrees(r[bnd]):.6g} {unit}; it follows "
                f"through {why} from e_h0 = {s.e_h0!r} ft, gamma0_deg = {s.gamma0_deg!r}, "
                f"alpha0_deg = {s.alpha0_deg!r} (the plant starts at its trim, Q = 0)")


def _check_alpha_band(s):
    """``beta_gamma + beta_alpha <= min(alpha_max - alpha_nom, alpha_nom - alpha_min)``."""
    if s.alpha_min_deg is None and s.alpha_max_deg is None:
        return
    t = np.linspace(0.0, s.duration, 2001)
    nom = np.degrees(s.alpha_nom(t, ops=np))
    band = np.degrees(s.beta_gamma.value(t, ops=np) + s.beta_alpha.value(t, ops=np))
    room = np.full_like(t, np.inf)
    if s.alpha_max_deg is not None:
        room = np.minimum(room, s.alpha_max_deg - nom)
    if s.alpha_min_deg is not None:
        room = np.minimum(room, nom - s.alpha_min_deg)
    bad = band > room + 1e-12
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ScenarioError(
            f"AoA band inconsistent at t = {t[i]:.2f} s: beta_gamma + beta_alpha = "
            f"{band[i]:.4f} deg exceeds min(alpha_max - alpha_nom, alpha_nom - alpha_min)"
            f" = {room[i]:.4f} deg (alpha_nom = {nom[i]:.4f} deg, alpha_min_deg = "
            f"{s.alpha_min_deg}, alpha_max_deg = {s.alpha_max_deg})")
