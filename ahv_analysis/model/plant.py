"""The flexible AHV as a python-control ``NonlinearIOSystem``.

Signals of the block (native units):

===========  =====  ==========================================  ==============
signal       kind   meaning                                     unit
===========  =====  ==========================================  ==============
V            state  velocity                                    ft/s
h            state  altitude                                    ft
gamma        state  flight-path angle                           rad
alpha        state  angle of attack                             rad
Q            state  pitch rate                                  rad/s
eta1         state  first elastic coordinate                    ft*slug^0.5/ft
eta1_dot     state  its rate                                    ft*slug^0.5/ft/s
eta2         state  second elastic coordinate                   ft*slug^0.5/ft
eta2_dot     state  its rate                                    ft*slug^0.5/ft/s
Phi_com      input  commanded FER (saturated inside, eq. (13))  -
delta_c      input  canard deflection                           rad
delta_e      input  elevator deflection                         rad
thrust_dist  input  relative thrust disturbance                 -
(states)     out    the nine states                             as above
Phi          out    applied FER                                 -
Phi_choke    out    thermal-choking FER limit                   -
Mach         out    free-stream Mach number                     -
qbar         out    dynamic pressure                            lbf/ft^2
T            out    thrust (disturbance included)               lbf/ft
L            out    lift                                        lbf/ft
D            out    drag                                        lbf/ft
M            out    pitching moment (thrust and aerodynamic)    lbf*ft/ft
===========  =====  ==========================================  ==============

The block's parameters are the coefficient names of the parameter set (``mass``,
``CL_alpha``, ...), their time-variation entries (``<name>_tv_amp``, ``_tv_freq``,
``_tv_phase``), ``choking`` (the thermal-choking model object,
:class:`~ahv_analysis.model.propulsion.ChokingModel`) and ``choke_const`` (the limit of a
constant model).  Controller blocks use prefixed names, so the merge done by
``control.interconnect`` never mixes them.

The block carries its formulation as ``block.form`` (:mod:`ahv_analysis.forms`):
:func:`plant_evaluate` with the block's choking model, which the compiled fast path
evaluates on symbols.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any
import functools
import numbers

import numpy as np
from numpy.typing import ArrayLike

from ahv_analysis.forms import ControllerForm, attach_form
from ahv_analysis.model.dynamics import INPUTS, OUTPUTS, STATES, flight_condition, plant_equations
from ahv_analysis.model.parameters import ParameterSet, load_parameters
from ahv_analysis.model.propulsion import CONSTANT, RAYLEIGH, ChokingModel
from ahv_analysis.ops import NUMERIC

from ahv_analysis._types import PathLike
from ahv_analysis.model.aliases import ChokingLike

if TYPE_CHECKING:
    import control as ct

__all__ = ["ahv_plant", "plant_params", "plant_rhs", "plant_output", "plant_evaluate"]


def plant_params(params: ParameterSet | PathLike | None = None, *,
                 choking: ChokingLike = "rayleigh") -> dict[str, Any]:
    """Parameter dictionary of the plant block.

    Parameters
    ----------
    params : ParameterSet, str, path-like or None
        A parameter set, or a name or file for :func:`load_parameters` (default set
        when ``None``).
    choking : {"rayleigh"} or float or ChokingModel, optional
        The thermal-choking limit: the assumed Rayleigh / oblique-shock model, a
        constant FER, or a :class:`~ahv_analysis.model.propulsion.ChokingModel` (a
        user ``ChokingTable`` ``Phi_choke(M, alpha)``, say).  It becomes the entries
        ``choking`` (the model) and ``choke_const`` (the constant's value, else 0).

    Returns
    -------
    dict of str to object
        The coefficients (:meth:`ParameterSet.to_params`) with ``choking`` and
        ``choke_const``.
    """
    pset = _as_parameter_set(params)
    out: dict[str, Any] = dict(pset.to_params())
    if isinstance(choking, str):
        if choking != "rayleigh":
            raise ValueError(f"choking = {choking!r}: use 'rayleigh', a number or a "
                             "ChokingModel such as a ChokingTable")
        out.update(choking=RAYLEIGH, choke_const=0.0)
    elif isinstance(choking, ChokingModel):
        out.update(choking=choking, choke_const=0.0)
    elif isinstance(choking, numbers.Real) and not isinstance(choking, bool):
        if not (np.isfinite(choking) and choking > out["Phi_cool"]):
            raise ValueError(f"choking = {choking!r}: a constant limit must be finite "
                             f"and above Phi_cool = {out['Phi_cool']}")
        out.update(choking=CONSTANT, choke_const=float(choking))
    else:
        raise TypeError(f"choking must be 'rayleigh', a number or a ChokingModel, "
                        f"got {type(choking).__name__}")
    return out


def plant_evaluate(t: Any, x: Sequence[Any], u: Sequence[Any], p: Mapping[str, Any],
                   ops: Any = NUMERIC, *, choking: Any = None
                   ) -> tuple[Any, dict[str, Any]]:
    """The plant on its block signals: ``(state rates, outputs by name)``.

    ``choking`` defaults to ``p["choking"]``; the block's form fixes it, so that the
    parameters ``p`` may be symbols.
    """
    xdot, sig = plant_equations(t, x, u, p, ops, choking=choking)
    outputs = dict(zip(STATES, x))
    outputs.update((k, sig[k]) for k in OUTPUTS[len(STATES):])
    return xdot, outputs


def plant_rhs(t: float, x: ArrayLike, u: ArrayLike, params: Mapping[str, Any],
              *, condition: Any = None) -> np.ndarray:
    """State derivative of the plant block, ``f(t, x, u, params)``."""
    xdot, _ = plant_equations(t, x, u, params, condition=condition)
    return np.array(xdot, dtype=float)


def plant_output(t: float, x: ArrayLike, u: ArrayLike,
                 params: Mapping[str, Any], *, condition: Any = None) -> np.ndarray:
    """Outputs of the plant block (:data:`OUTPUTS`), ``g(t, x, u, params)``."""
    _, sig = plant_equations(t, x, u, params, condition=condition)
    return np.concatenate([np.asarray(x, dtype=float),
                           [sig[k] for k in OUTPUTS[len(STATES):]]])


class _ConditionCache:
    """Remembers the last :func:`flight_condition` by ``(t, x)`` and parameter object.

    python-control evaluates the plant's output function several times per
    right-hand side with the same state while the interconnection's signals settle;
    the state-only part (atmosphere, choking limit, coefficients) is computed once.
    The cache holds the parameter dictionary itself (not its ``id``), so a new
    dictionary can never be mistaken for the old one.
    """

    def __init__(self) -> None:
        self.key: tuple[float, bytes] | None = None
        self.params: object = None
        self.value: Any = None

    def __call__(self, t: float, x: ArrayLike, params: Mapping[str, Any]) -> Any:
        key = (float(t), np.asarray(x, dtype=float).tobytes())
        if key != self.key or params is not self.params:
            self.value = flight_condition(t, x, params)
            self.key = key
            self.params = params
        return self.value


def ahv_plant(params: ParameterSet | PathLike | None = None, *, choking: ChokingLike = "rayleigh",
              name: str = "plant",
              observer: Callable[[float], object] | None = None) -> ct.NonlinearIOSystem:
    """Build the flexible AHV plant block.

    Parameters
    ----------
    params : ParameterSet, str, path-like or None
        Parameter set (default ``an2020-substitute``).
    choking : {"rayleigh"} or float or ChokingModel, optional
        Thermal-choking limit (see :func:`plant_params`).
    name : str, optional
        System name.
    observer : callable, optional
        Called as ``observer(t)`` at every right-hand-side evaluation (progress bars,
        evaluation counts); it must not change anything.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs :data:`INPUTS`, states :data:`STATES`, outputs :data:`OUTPUTS`.

    Examples
    --------
    >>> from ahv_analysis import ahv_plant
    >>> plant = ahv_plant()
    >>> plant.nstates, plant.ninputs, plant.noutputs
    (9, 4, 17)
    >>> plant.input_labels
    ['Phi_com', 'delta_c', 'delta_e', 'thrust_dist']
    """
    import control as ct

    cache = _ConditionCache()

    def update(t: float, x: np.ndarray, u: np.ndarray, params: dict[str, Any]) -> np.ndarray:
        if observer is not None:
            observer(t)
        return plant_rhs(t, x, u, params, condition=cache(t, x, params))

    def output(t: float, x: np.ndarray, u: np.ndarray, params: dict[str, Any]) -> np.ndarray:
        return plant_output(t, x, u, params, condition=cache(t, x, params))

    p = plant_params(params, choking=choking)
    block = ct.nlsys(update, output, inputs=list(INPUTS), outputs=list(OUTPUTS),
                     states=list(STATES), params=p, name=name)
    form = ControllerForm(
        name=name, inputs=INPUTS, states=STATES, outputs=OUTPUTS, control_outputs=(),
        evaluate=functools.partial(plant_evaluate, choking=p["choking"]), params=p)
    return attach_form(block, form)


def _as_parameter_set(params: ParameterSet | PathLike | None) -> ParameterSet:
    if params is None:
        return load_parameters()
    if isinstance(params, ParameterSet):
        return params
    return load_parameters(params)
