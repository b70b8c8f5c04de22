"""Where a run starts: the plant's own trim, with the laws commanding that trim at t = 0.

An et al. (2020), Sect. 4, list the initial cruise *with its inputs*: the vehicle flies
at a trim and the controller holds it there when the study starts.  A run therefore
starts, by default (``Scenario.start = "consistent"``), where the vehicle is and where
the laws keep it:

1. the plant at the trim of **the plant it flies** (the drawn coefficients; the trim
   at ``V0``, ``h0``, ``gamma0`` holding ``alpha0``), its actuators at that trim's
   deflections and FER, at rest;
2. plus the smallest moves of a few states that make the laws' commands at ``t = 0``
   equal that trim's inputs, found by a Newton solve to full precision (residual below
   :data:`START_TOLERANCE`) on the closed loop's own output function, so both engines,
   every controller and any replaced block share one rule:

   ==================  =================================================  ===========
   move                what it changes                                    matches
   ==================  =================================================  ===========
   ``gamma_deg``       the plant's flight-path angle ``gamma(0)``         ``delta_c``
   ``alpha_deg``       the plant's angle of attack ``alpha(0)``           ``delta_e``
   ``V_adj_ftps``      the governor state ``V_adj(0)`` of (14), with      ``Phi_com``
                       ``V_des(0)`` moved the other way so that
                       ``e_V(0) = V(0) - V_ref(0)`` stays ``e_V0``
   ==================  =================================================  ===========

   The paper's laws have no feed-forward of the trim: with zero errors the CDA (41)
   and EDA (56) laws command ``delta_c = delta_e = 0`` and the FER law (29), whose
   drag is left to the robust term, commands about ``g sin(gamma) / (Theta_Phi_hat^T
   Psi_Phi)``.  Small errors of the plant's own attitude give the deflections: with
   the shipped set, ``gamma(0)`` about +0.04 deg and ``alpha(0)`` about -0.04 deg (the
   bounds are 0.4 deg).  The FER is matched through the governor (14): ``-k_V V_adj``
   in (29) is the law's only term that commands thrust at zero error, so ``V_adj(0) =
   (g sin(gamma(0)) + V_des_dot(0) - Phi_trim Theta_Phi_hat^T Psi_Phi) / k_V`` (a few
   ft/s; it decays at ``k_V`` and the error feedback takes over) and ``V_ref(0) =
   V_des(0) + V_adj(0)`` is kept at ``V(0)``.  The moves are solved with zero initial
   errors; then the references are offset by ``e_V0`` and ``e_h0`` (``V_des(0)``,
   ``h_ref(0)``), and the laws answer those errors on top of the trim, as Sect. 3.1
   intends (an initial error is a measurement error): with ``e_V0 != 0``,
   ``Phi_com(0)`` is the trim FER plus the FER law's response to ``e_V0``.

   A move whose command does not depend on it (a controller that reads neither
   ``V_adj`` nor ``V_des``) is replaced by the controller's own integrator state when
   it has one (``velocity_z_V`` of the LQR baseline, reported as ``z_V_ft``), else
   dropped and that command left as the law gives it (``unmatched`` of
   :class:`Start`).
3. refused with :class:`~ahv_analysis.controllers.scenario.ScenarioError` when no such
   state keeps every normalized error below the stop threshold.

``start = "zero-error"`` is the former start, kept for comparison: the plant at the
**nominal** trim whatever is drawn, zero errors, so the laws command ``delta_c =
delta_e = 0`` at ``t = 0`` and the pitch loop answers within milliseconds.

Nothing here imports python-control: a Monte Carlo worker solves each drawn plant's
start on the compiled output function.  The model page of the documentation
(``docs/model.md``) gives the trim; the reproduction page (``docs/reproduce-page.md``)
the start's effect.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import dataclasses
import math
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ahv_analysis.controllers.monitor import BOUND_THRESHOLD, NORMALIZED_ERRORS
from ahv_analysis.controllers.scenario import ScenarioError

if TYPE_CHECKING:
    from ahv_analysis.controllers.scenario import Scenario
    from ahv_analysis.model.aliases import ChokingLike
    from ahv_analysis.model.parameters import ParameterSet



class CompiledOutputs(Protocol):
    """What :func:`compiled_start` reads of a compiled closed loop
    (:class:`ahv_analysis.simulation.fast.FastSystem`, one layer up): its labels and its
    output function."""

    @property
    def state_labels(self) -> Sequence[str]: ...

    @property
    def output_labels(self) -> Sequence[str]: ...

    def outputs(self, t: float, x: np.ndarray, params: np.ndarray) -> np.ndarray: ...


__all__ = ["START_MODES", "START_TOLERANCE", "Start", "plant_trim", "initial_values",
           "trim_targets", "run_start", "compiled_start", "solve_start"]

#: Values of ``Scenario.start``.
START_MODES = ("consistent", "zero-error")

#: Largest residual of a consistent start: ``abs(command - trim input)`` [rad, FER].
START_TOLERANCE = 1e-11

# (move name, unit of the reported offset, states it moves with their signs, command
# outputs it matches in order of preference, conversion to the reported unit)
_MOVES = (
    ("gamma_deg", (("plant_gamma", 1.0),), ("delta_c_cmd", "delta_c"), math.degrees),
    ("alpha_deg", (("plant_alpha", 1.0),), ("delta_e_cmd", "delta_e"), math.degrees),
    ("V_adj_ftps", (("vgovernor_V_adj", 1.0), ("vfilter_V_des", -1.0)), ("Phi_com",),
     float),
)
# A controller's own integrator, used when its command reads none of the moves above:
# command -> (state label, reported name with its unit, conversion).
_FALLBACK = {"Phi_com": ("velocity_z_V", "z_V_ft", float),
             "delta_c": ("altitude_z_gamma", "z_gamma_rad_s", float),
             "delta_c_cmd": ("altitude_z_gamma", "z_gamma_rad_s", float)}


@dataclasses.dataclass(frozen=True)
class Start:
    """The initial state of a run and how it was found.

    Attributes
    ----------
    mode : str
        ``"consistent"`` or ``"zero-error"``.
    x0 : ndarray
        Initial state, in the closed loop's state order.
    offsets : dict
        Move -> value in the unit of its name (``gamma_deg``, ``alpha_deg``,
        ``V_adj_ftps``; ``z_V_ft``, ``z_gamma_rad_s`` for an integrator): what was
        added to the trim start.  Empty for ``zero-error``.
    commands : dict
        Command output -> (value at ``t = 0`` with zero initial errors, the trim's
        input) after the solve; with ``e_V0`` or ``e_h0`` the laws answer those errors
        on top of it.
    unmatched : tuple of str
        Commands no move could set (left as the law gives them).
    residual : float
        Largest ``|command - trim input|`` over the matched commands.
    initial : dict
        The user's state values the start was solved from (``initial=`` of
        :func:`run_start`), so another engine solves the same start.
    """

    mode: str
    x0: np.ndarray
    offsets: dict
    commands: dict
    unmatched: tuple = ()
    residual: float = 0.0
    initial: dict = dataclasses.field(default_factory=dict)


def plant_trim(scenario, plant_set, *, choking="rayleigh"):
    """The trim of the plant a run flies: ``find_trim`` on ``plant_set``.

    At ``(V0, h0, gamma0)`` holding ``alpha0`` (``Phi``, ``delta_c``, ``delta_e``
    solved); :class:`~ahv_analysis.analysis.trim.TrimError` when the drawn plant has no
    trim there.
    """
    from ahv_analysis.analysis.trim import find_trim
    from ahv_analysis.model.plant import plant_params

    s = scenario
    return find_trim(s.V0, s.h0, math.radians(s.gamma0_deg),
                     alpha=math.radians(s.alpha0_deg),
                     params=plant_params(plant_set, choking=choking))


def initial_values(scenario, trim, theta_phi0=None) -> dict[str, float]:
    """The closed-loop state values of a trim start, by state label.

    The plant at ``trim``; the actuators at its deflections and FER, at rest; the
    command filters at the scenario's references (``V_des(0) = V0 - e_V0``, ``h_ref(0)
    = h0 - e_h0``) and at rest; ``V_adj(0) = 0``; the estimates as the scenario says
    (``Theta_hat(0)``, ``Theta_Phi_hat(0) = theta_phi0``; left out when
    ``theta_phi0`` is None).  A state not named here starts at 0.
    """
    from ahv_analysis.controllers.blocks import VELOCITY_STATES
    from ahv_analysis.controllers.scenario import initial_references
    from ahv_analysis.model.dynamics import STATES

    values = {f"plant_{name}": float(v) for name, v in zip(STATES, trim.states)}
    values["canard_actuator_delta_c"] = float(trim.inputs[1])
    values["elevator_actuator_delta_e"] = float(trim.inputs[2])
    values["fer_lag_Phi_lag"] = float(trim.inputs[0])
    V_des0, h_ref0 = initial_references(scenario)
    values.update({"vfilter_V_des": V_des0, "vfilter_V_des_dot": 0.0,
                   "hfilter_h_ref": h_ref0, "hfilter_h_ref_dot": 0.0,
                   "vgovernor_V_adj": 0.0, "velocity_theta_hat": scenario.theta_hat0})
    for label, v in zip(VELOCITY_STATES[1:], theta_phi0 or ()):
        values[f"velocity_{label}"] = float(v)
    return values


def trim_targets(trim) -> dict[str, float]:
    """The commands a consistent start matches: the trim's inputs [rad, FER]."""
    return {"Phi_com": float(trim.inputs[0]), "delta_c": float(trim.inputs[1]),
            "delta_e": float(trim.inputs[2])}


def run_start(scenario, state_labels: Sequence[str], output_labels: Sequence[str],
              evaluate: Callable[[np.ndarray], np.ndarray], *, trim, theta_phi0=None,
              initial: Mapping[str, float] | None = None,
              template: np.ndarray | None = None) -> Start:
    """The initial state of a run of ``scenario`` (both engines, every controller).

    Parameters
    ----------
    scenario : Scenario
        Its ``start`` chooses the rule.
    state_labels, output_labels : sequence of str
        The closed loop's labels.
    evaluate : callable
        ``evaluate(x) -> y`` at ``t = 0`` (python-control's ``system.output`` or the
        compiled ``outputs`` with the run's parameters).
    trim : TrimResult
        The trim the plant starts at (:func:`plant_trim` for ``"consistent"``).
    theta_phi0 : sequence of 4 float, optional
        ``Theta_Phi_hat(0)`` (None: from ``template``).
    initial : mapping, optional
        State values by label set by the user, over the trim start; the consistent
        start's moves are then solved from there.
    template : ndarray, optional
        Values of the states :func:`initial_values` does not name (default 0): a
        study's start of its base scenario, whose controller states every run shares.

    Returns
    -------
    Start
    """
    labels = list(state_labels)
    values = initial_values(scenario, trim, theta_phi0)
    values.update({k: float(v) for k, v in (initial or {}).items()})
    base = np.zeros(len(labels)) if template is None else np.asarray(template, dtype=float)
    x0 = np.array([values.get(label, base[i]) for i, label in enumerate(labels)],
                  dtype=float)
    user = {k: float(v) for k, v in (initial or {}).items()}
    if scenario.start != "consistent":
        return Start(scenario.start, x0, {}, {}, (), 0.0, user)
    # Solved at zero initial errors; the references are then offset by e_V0 and e_h0
    # (Sect. 3.1: measurement errors), which the laws answer on top of the trim.
    shift = np.zeros(len(labels))
    for label, error in (("vfilter_V_des", scenario.e_V0), ("hfilter_h_ref", scenario.e_h0)):
        if label in labels and label not in user:
            shift[labels.index(label)] = -float(error)
    start = solve_start(labels, output_labels, x0 - shift, evaluate, trim_targets(trim))
    return dataclasses.replace(start, x0=start.x0 + shift, initial=user)


def compiled_start(scenario: Scenario, fast: CompiledOutputs, params: np.ndarray,
                   plant_set: ParameterSet, *, template: np.ndarray,
                   choking: ChokingLike = "rayleigh",
                   initial: Mapping[str, float] | None = None) -> Start:
    """The start of a compiled run on ``plant_set`` (a Monte Carlo draw, a search corner).

    As :func:`run_start` with ``evaluate`` the compiled outputs at ``params`` (the
    run's parameter vector) and, for ``"consistent"``, the trim of ``plant_set``: the
    fast path solves its start on its own outputs, so a worker's run and
    :func:`~ahv_analysis.simulation.fast.simulate_fast` of the same draw start from the
    same bits.  ``"zero-error"`` returns ``template`` (the nominal trim start)
    unchanged.
    """
    if scenario.start != "consistent":
        return Start(scenario.start, np.array(template, dtype=float), {}, {}, (), 0.0,
                     dict(initial or {}))
    trim = plant_trim(scenario, plant_set, choking=choking)
    return run_start(scenario, fast.state_labels, fast.output_labels,
                     lambda x: fast.outputs(0.0, x, params), trim=trim, template=template,
                     initial=initial)


def solve_start(state_labels: Sequence[str], output_labels: Sequence[str],
                x0: np.ndarray, evaluate: Callable[[np.ndarray], np.ndarray],
                targets: Mapping[str, float], *, max_iterations: int = 40) -> Start:
    """The consistent start: ``x0`` moved until the commands equal ``targets``.

    Parameters
    ----------
    state_labels, output_labels : sequence of str
        The closed loop's state and output labels.
    x0 : ndarray
        The trim start (plant at its trim, filters and estimates as the scenario says).
    evaluate : callable
        ``evaluate(x) -> y``: every output at ``t = 0`` (the python-control system's
        ``output`` or the compiled ``outputs``).
    targets : mapping
        The trim's inputs by command family: ``{"delta_c": .., "delta_e": ..,
        "Phi_com": ..}`` [rad, FER].
    max_iterations : int, optional
        Newton iterations before giving up.

    Returns
    -------
    Start

    Raises
    ------
    ScenarioError
        No state near the trim makes the commands equal the trim's inputs with every
        normalized error below the stop threshold.
    """
    states = list(state_labels)
    outputs = list(output_labels)
    x0 = np.array(x0, dtype=float)
    moves = []          # (name, direction, output index, convert, target family)
    unmatched = []
    y_base = np.asarray(evaluate(x0), dtype=float)
    for name, direction, commands, convert in _MOVES:
        command = next((c for c in commands if c in outputs), None)
        if command is None:
            continue
        family = command.removesuffix("_cmd")
        if family not in targets:
            continue
        vec = _direction(states, direction)
        j = outputs.index(command)
        if vec is not None and _sensitive(evaluate, x0, vec, j, y_base):
            moves.append((name, vec, j, convert, family))
            continue
        fallback = _FALLBACK.get(command)
        vec = _direction(states, ((fallback[0], 1.0),)) if fallback else None
        if vec is not None and _sensitive(evaluate, x0, vec, j, y_base):
            moves.append((fallback[1], vec, j, fallback[2], family))
        else:
            unmatched.append(command)
    if not moves:
        return Start("consistent", x0, {}, {}, tuple(unmatched), 0.0)
    nor = [outputs.index(w[1]) for w in NORMALIZED_ERRORS if w[1] in outputs]
    D = np.stack([m[1] for m in moves], axis=1)
    rows = [m[2] for m in moves]
    goal = np.array([targets[m[4]] for m in moves])

    def residual(z):
        y = np.asarray(evaluate(x0 + D @ z), dtype=float)
        if not np.all(np.isfinite(y[rows])) or \
                (nor and np.max(np.abs(y[nor])) >= BOUND_THRESHOLD):
            return None, y
        return y[rows] - goal, y

    z = np.zeros(len(moves))
    r, y = residual(z)
    if r is None:
        # An error is at its bound at the trim itself: no move is made, and the run's
        # initial-error check refuses it with the loop, the error and the bound.
        return Start("consistent", x0, {}, {}, tuple(unmatched), math.nan)
    for _ in range(max_iterations):
        if np.max(np.abs(r)) <= START_TOLERANCE:
            break
        J = _jacobian(residual, z, r)
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        size = 1.0
        while size > 1e-6:
            r_new, y_new = residual(z + size * step)
            if r_new is not None and np.max(np.abs(r_new)) < np.max(np.abs(r)):
                break
            size *= 0.5
        else:
            break
        z, r, y = z + size * step, r_new, y_new
    worst = float(np.max(np.abs(r)))
    if not worst <= START_TOLERANCE:
        detail = ", ".join(f"{outputs[m[2]]} = {y[m[2]]:.6g} (trim {g:.6g})"
                           for m, g in zip(moves, goal))
        raise ScenarioError(
            "start = 'consistent': no initial state near the trim makes the laws command "
            f"the trim's inputs with every normalized error below {BOUND_THRESHOLD} "
            f"(best found: {detail}; moves {', '.join(m[0] for m in moves)}); the trim's "
            "deflections need errors beyond their bounds: widen the bounds, change the "
            "gains or the initial condition, or use start = 'zero-error'")
    offsets = {m[0]: float(m[3](v)) for m, v in zip(moves, z)}
    commands = {outputs[m[2]]: (float(y[m[2]]), float(g)) for m, g in zip(moves, goal)}
    return Start("consistent", x0 + D @ z, offsets, commands, tuple(unmatched), worst)


def _direction(states, direction):
    vec = np.zeros(len(states))
    for label, sign in direction:
        if label not in states:
            return None
        vec[states.index(label)] = sign
    return vec


def _sensitive(evaluate, x0, vec, j, y_base, h=1e-6):
    """Whether output ``j`` moves when the state moves along ``vec``."""
    y = np.asarray(evaluate(x0 + h * vec), dtype=float)
    return bool(np.isfinite(y[j]) and abs(y[j] - y_base[j]) > 1e-14 * max(1.0, abs(y_base[j])))


def _jacobian(residual, z, r, h=1e-8):
    """Forward-difference Jacobian of the residual (one evaluation per move)."""
    J = np.empty((r.size, z.size))
    for k in range(z.size):
        dz = np.zeros_like(z)
        dz[k] = h * max(1.0, abs(z[k]))
        r_k, _ = residual(z + dz)
        if r_k is None:
            dz[k] = -dz[k]
            r_k, _ = residual(z + dz)
            if r_k is None:
                raise ScenarioError("start = 'consistent': the commands are not defined "
                                    "next to the start (an error at its bound)")
        J[:, k] = (r_k - r) / dz[k]
    return J
