"""The simulation scenario as data: the paper's Sect. 4 study and its choices.

The settings are grouped by component (:mod:`ahv_analysis.controllers.scenario_settings`:
vehicle and start, command filters, velocity loop, altitude loops, actuators,
uncertainty, run and solver); a :class:`Scenario` is all groups at once, with one flat
name per field.  The rules of the fields are in
:mod:`ahv_analysis.controllers.scenario_rules`.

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

from typing import TYPE_CHECKING, Any, ClassVar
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
from ahv_analysis.controllers.scenario_rules import (
    DURATION_MAX_S, N_POINTS_MAX, Rule, ScenarioError, check_value)
from ahv_analysis.controllers.scenario_settings import (
    ACTUATOR_MODELS, GROUPS, RULES, VELOCITY_FIELDS, Actuators, AltitudeLoops,
    CommandFilters, RunSettings, Uncertainty, VelocityLoop, Vehicle, alpha_nominal_params)

from ahv_analysis._types import PathLike

if TYPE_CHECKING:
    from ahv_analysis.model.parameters import ParameterSet

__all__ = ["Scenario", "ScenarioError", "paper_scenario", "load_scenario",
           "controller_params", "parameter_sets", "initial_references", "PAPER_REPORTED",
           "FIELD_RULES", "Rule", "check_field", "parse_field", "check_duration",
           "DURATION_MAX_S", "N_POINTS_MAX",
           "ACTUATOR_MODELS"]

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



#: Range of each field (fields not listed: type and finiteness only), from the groups.
FIELD_RULES: dict[str, Rule] = RULES


@dataclasses.dataclass(frozen=True)
class Scenario(RunSettings, Uncertainty, Actuators, AltitudeLoops, VelocityLoop,
               CommandFilters, Vehicle):
    """A closed-loop run of the An et al. (2020) controller (defaults: Sect. 4).

    Its fields are those of the groups of
    :mod:`ahv_analysis.controllers.scenario_settings`, in the order vehicle and start,
    command filters, velocity loop, altitude loops, actuators, uncertainty, run.
    """

    RULES: ClassVar[dict[str, Rule]] = RULES

    def __post_init__(self) -> None:
        _validate(self)

    def replace(self, **changes: Any) -> Scenario:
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

    def to_dict(self) -> dict[str, Any]:
        """All fields as a JSON-ready dictionary.

        Returns
        -------
        dict
            Field name to value, in the fields' units (see ``docs/controllers.md``).
        """
        return dataclasses.asdict(self)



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


def parameter_sets(scenario: Scenario, *, seed: int | None = None
                   ) -> tuple[ParameterSet, ParameterSet]:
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


def controller_params(scenario: Scenario, nominal_set: ParameterSet) -> dict[str, Any]:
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
        ``{"velocity": {...}, "altitude": {...}, "theta_phi0": (4 floats)}``.  A
        parameter is the block's prefix plus the name of its quantity: the scenario
        field (``vel_kappa_V1`` from ``kappa_V1``; in radians without the ``_deg``
        ending where the field is in degrees, ``alt_beta_gamma_w0`` from
        ``beta_gamma_w0_deg``), the parameter set's coefficient (``vel_mass``,
        ``vel_S``, ``vel_g0``) or a derived value (``vel_box_lo_<i>``,
        ``alt_sign_g_gamma``, ``alt_limit_dc``); see ``docs/controllers.md``.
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
    vel = {f"vel_{field}": getattr(s, field) for field in VELOCITY_FIELDS}
    vel.update({f"vel_{key}": nominal_set[key] for key in ("mass", "S", "g0")})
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


def initial_references(scenario: Scenario) -> tuple[float, float]:
    """Initial states of the command filters: ``(V_des(0), h_ref(0))`` [ft/s, ft].

    The plant starts at its trim ``(V0, h0)``; the references start offset by the
    initial errors, ``V_des(0) = V0 - e_V0`` (with ``V_adj(0) = 0``, so
    ``e_V(0) = V(0) - V_ref(0) = e_V0``) and ``h_ref(0) = h0 - e_h0``.
    """
    return scenario.V0 - scenario.e_V0, scenario.h0 - scenario.e_h0


def _altitude_params(s: Scenario, sign_g_gamma: float, sign_g_Q: float
                     ) -> dict[str, Any]:
    """``alt_*`` parameters of the altitude controller for scenario ``s``."""
    limit = math.radians(s.surface_limit_deg) if s.limit_surfaces else None
    out = {f"alt_{gain}": getattr(s, gain) for gain in ("k_gamma", "k_alpha", "k_Q")}
    for loop in ("gamma", "alpha", "Q"):
        bound = getattr(s, f"beta_{loop}")
        out.update({f"alt_beta_{loop}_w0": bound.w0, f"alt_beta_{loop}_winf": bound.winf,
                    f"alt_beta_{loop}_tau": bound.tau})
    return {**out, **alpha_nominal_params(s),
            "alt_sign_g_gamma": sign_g_gamma, "alt_sign_g_Q": sign_g_Q,
            "alt_limit_dc": limit, "alt_limit_de": limit}




def _check_projection_box(lo: tuple[float, ...], hi: tuple[float, ...], alpha_min: float,
                          alpha_max: float) -> None:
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
# Validation, table-driven: every field is checked against its annotation and its rule
# in FIELD_RULES, then the conditions of its group, then the cross-field conditions.

def check_field(name: str, value: Any, annotation: Any) -> Any:
    """``value`` converted to the field's type, or :class:`ScenarioError`.

    Numbers (``float``) accept an integer and must be finite; ``int`` needs an integer
    (not a bool); ``bool`` needs ``True``/``False`` (not ``"false"`` or ``0``);
    ``X | None`` accepts ``None``; other annotations are taken as they are
    (:func:`~ahv_analysis.controllers.scenario_rules.check_value` with the field's rule).

    Parameters
    ----------
    name : str
        The field's name.
    value : object
        The value given.
    annotation : type
        The field's annotation.

    Returns
    -------
    object
        The value as the field's type.
    """
    return check_value(name, value, annotation, FIELD_RULES.get(name))


def parse_field(name: str, text: str) -> Any:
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


def check_duration(value: Any, flag: str = "--duration") -> float:
    """``value`` [s] if it is a finite number in ``(0, DURATION_MAX_S]``, else refused."""
    rule = FIELD_RULES["duration"]
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or not rule.holds(value):
        raise ScenarioError(f"{flag} {value!r}: must be {rule.describe()}")
    return float(value)



@functools.cache
def _field_types(cls: type | None = None) -> dict[str, Any]:
    """Each field's annotation as a type (the module defers annotations to strings)."""
    return typing.get_type_hints(Scenario if cls is None else cls)




def _validate(s: Scenario) -> None:
    """Each field against its type and rule, then each group's conditions, then the
    scenario's (the AoA band, the initial errors)."""
    types_ = _field_types(typing.cast(type, type(s)))
    for field in dataclasses.fields(s):
        value = check_field(field.name, getattr(s, field.name), types_[field.name])
        if value is not getattr(s, field.name):
            object.__setattr__(s, field.name, value)
        rule = FIELD_RULES.get(field.name)
        if rule is not None and isinstance(value, (int, float, str)) \
                and not rule.holds(value):
            raise ScenarioError(f"{field.name} = {value!r} must be {rule.describe()}")
    for group in GROUPS:
        group._check(s)
    _check_alpha_band(s)
    _check_initial_errors(s)


def _check_initial_errors(s: Scenario) -> None:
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


def _check_alpha_band(s: Scenario) -> None:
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
