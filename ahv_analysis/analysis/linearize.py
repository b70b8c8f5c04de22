"""Linearisation of the flexible AHV at a trim, and its reading.

:func:`linearize_at_trim` differentiates the model's one formulation
(:func:`ahv_analysis.model.dynamics.plant_equations`) at a :class:`TrimResult` and
returns a :class:`Linearization`: a named ``control.StateSpace``, its poles with the
mode each belongs to, the transmission zeros of the channels a designer asks about,
the MIMO zeros of a square input/output choice, and a non-minimum-phase report.

Two Jacobians are offered:

``method="central"`` (default)
    A central difference whose step is relative to each variable's scale
    (``rel_step * max(|z_j|, floor_j)``, floors in :data:`SCALES`).
    ``control.linearize`` is not used: its one-sided difference with one absolute
    step for every variable is poor on a model whose states span ``gamma ~ 1e-2`` to
    ``h ~ 1e5`` (python-control 0.10.2 uses ``eps = 1e-6`` for every variable).
``method="symbolic"``
    The exact Jacobian: ``plant_equations`` evaluated with sympy symbols for ``x`` and
    ``u`` (numeric coefficients), ``sympy.Matrix.jacobian`` and ``lambdify``.  The
    branch operations of :data:`ahv_analysis.ops.SYMBOLIC` (``where``, ``clip``) are
    resolved to the branch active at the trim while the expressions are built; this is
    exact at any point that is not on a branch boundary (an atmosphere layer boundary,
    or an FER exactly at a limit), and keeps the expressions small enough to
    differentiate in well under a second.  It serves to validate the central
    difference (the test suite holds the two together).

Poles are read by mode and zeros by channel in :mod:`ahv_analysis.analysis.modes`
(:func:`~ahv_analysis.analysis.modes.identify_modes`,
:func:`~ahv_analysis.analysis.modes.transmission_zeros`), whose names this module
re-exports.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, cast
import dataclasses

import control as ct
import matplotlib.figure
import numpy as np
import sympy as sp

from ahv_analysis.analysis.modes import (
    MODE_GROUPS,
    RHP_TOL,
    SCALES,
    ZERO_MAGNITUDE_LIMIT,
    Mode,
    ZeroSet,
    _is_rhp,
    _pair,
    has_slycot,
    identify_modes,
    transmission_zeros,
)
from ahv_analysis.analysis.trim import TrimResult
from ahv_analysis.model.dynamics import INPUTS, OUTPUTS, STATES, plant_equations
from ahv_analysis.ops import NUMERIC, LocalSymbolicOps

if TYPE_CHECKING:
    from ahv_analysis.analysis.trim import TrimResult

__all__ = [
    "CHANNELS",
    "MIMO_INPUTS",
    "MIMO_OUTPUTS",
    "MODE_GROUPS",
    "RHP_TOL",
    "SCALES",
    "ZERO_MAGNITUDE_LIMIT",
    "Linearization",
    "Mode",
    "ZeroSet",
    "has_slycot",
    "identify_modes",
    "linearize_at_trim",
    "plot_pole_zero_map",
    "transmission_zeros",
]

#: Channels whose transmission zeros are reported: name -> (input, output).
CHANNELS = {
    "delta_e->h": ("delta_e", "h"),
    "delta_e->gamma": ("delta_e", "gamma"),
    "delta_c->gamma": ("delta_c", "gamma"),
    "Phi->V": ("Phi_com", "V"),
}
#: The square MIMO choice whose zeros are reported (the regulated V and h, and the
#: constrained alpha; V, h, gamma is rank-deficient since h_dot = V sin gamma).
MIMO_INPUTS = ("Phi_com", "delta_c", "delta_e")
MIMO_OUTPUTS = ("V", "h", "alpha")
_METHODS = ("central", "symbolic")


@dataclasses.dataclass(frozen=True)
class Linearization:
    """The linear model at a trim and what it says.

    Attributes
    ----------
    sys : control.StateSpace
        Named linear system: states :data:`STATES`, inputs :data:`INPUTS`, the chosen
        outputs; deviations from the trim in native units.
    trim : TrimResult
        The operating point.
    method : str
        ``"central"`` or ``"symbolic"``.
    modes : tuple of Mode
        One entry per pole, sorted by real part, largest first, conjugates adjacent.
    channels : dict of str to ZeroSet
        Zeros of each requested channel (default keys of :data:`CHANNELS`).
    mimo : ZeroSet
        Zeros of the MIMO choice (default ``Phi_com, delta_c, delta_e -> V, h,
        alpha``).
    full_scaled : control.StateSpace
        The realisation in scaled variables (:data:`SCALES`) with every output the
        analysis needed; used for further zero computations
        (:meth:`blended_zeros`).
    """

    sys: ct.StateSpace
    trim: TrimResult
    method: str
    modes: tuple[Mode, ...]
    channels: dict[str, ZeroSet]
    mimo: ZeroSet
    full_scaled: ct.StateSpace = dataclasses.field(repr=False)

    @property
    def A(self) -> np.ndarray:
        """State matrix."""
        return cast(np.ndarray, self.sys.A)

    @property
    def B(self) -> np.ndarray:
        """Input matrix."""
        return cast(np.ndarray, self.sys.B)

    @property
    def C(self) -> np.ndarray:
        """Output matrix."""
        return cast(np.ndarray, self.sys.C)

    @property
    def D(self) -> np.ndarray:
        """Feedthrough matrix."""
        return cast(np.ndarray, self.sys.D)

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` in the order of :attr:`modes` [1/s]."""
        return np.array([m.pole for m in self.modes], dtype=complex)

    @property
    def unstable_poles(self) -> np.ndarray:
        """Poles in the right half-plane [1/s]."""
        return cast(np.ndarray, self.poles[_is_rhp(self.poles)])

    @property
    def zeros(self) -> dict[str, np.ndarray]:
        """Transmission zeros of each channel (dict of str to ndarray) [1/s]."""
        return {name: zs.zeros for name, zs in self.channels.items()}

    @property
    def rhp_zeros(self) -> dict[str, np.ndarray]:
        """Right-half-plane zeros of each channel (dict of str to ndarray) [1/s]."""
        return {name: zs.rhp for name, zs in self.channels.items()}

    @property
    def nonminimum_phase(self) -> list[str]:
        """Names of the channels with a right-half-plane zero."""
        return [name for name, zs in self.channels.items() if zs.rhp.size]

    def blended_zeros(self, weights: dict[str, float], output: str) -> ZeroSet:
        """Zeros from a blended input ``sum_i w_i u_i`` to one output.

        Parameters
        ----------
        weights : dict of str to float
            Input name (of :data:`INPUTS`) -> weight; e.g. ``{"delta_e": 1.0,
            "delta_c": -0.5}`` moves the canard by -0.5 rad per rad of elevator.
        output : str
            An output of :attr:`full_scaled` (the states, at least).

        Returns
        -------
        ZeroSet
            The zeros of the blended channel.
        """
        if not isinstance(weights, dict) or not weights:
            raise TypeError(f"weights must be a non-empty dict of input -> weight, "
                            f"got {weights!r}")
        unknown = [k for k in weights if k not in INPUTS]
        if unknown:
            raise ValueError(f"weights has unknown input(s) {unknown}; known: "
                             f"{', '.join(INPUTS)}")
        full = self.full_scaled
        scale = np.array([SCALES[i] for i in INPUTS])
        w = np.array([float(weights.get(i, 0.0)) for i in INPUTS]) / scale
        blend = ct.ss(full.A, full.B @ w[:, None], full.C, full.D @ w[:, None],
                      states=full.state_labels, inputs=["blend"],
                      outputs=full.output_labels)
        return transmission_zeros(blend, ["blend"], [output])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary with the stable keys of ``ahv-analysis linearize --json``.

        Keys: ``states inputs outputs A B C D poles modes zeros rhp_zeros
        nonminimum_phase``; poles and zeros are lists of ``[re, im]``.

        Returns
        -------
        dict
            The summary described above.
        """
        return {
            "states": list(self.sys.state_labels),
            "inputs": list(self.sys.input_labels),
            "outputs": list(self.sys.output_labels),
            "A": self.A.tolist(), "B": self.B.tolist(),
            "C": self.C.tolist(), "D": self.D.tolist(),
            "poles": [_pair(p) for p in self.poles],
            "modes": [m.to_dict() for m in self.modes],
            "zeros": {k: [_pair(z) for z in v] for k, v in self.zeros.items()},
            "rhp_zeros": {k: [_pair(z) for z in v] for k, v in self.rhp_zeros.items()},
            "nonminimum_phase": self.nonminimum_phase,
        }


def linearize_at_trim(trim: TrimResult, *, method: str = "central",
                      outputs: Sequence[str] | None = None,
                      channels: Mapping[str, tuple[str, str]] | None = None,
                      mimo_inputs: Sequence[str] = MIMO_INPUTS,
                      mimo_outputs: Sequence[str] = MIMO_OUTPUTS,
                      rel_step: float = 1e-5, name: str = "ahv_lin") -> Linearization:
    """Linearise the plant at a trim point.

    Parameters
    ----------
    trim : TrimResult
        Operating point from :func:`ahv_analysis.analysis.trim.find_trim`.
    method : {"central", "symbolic"}, optional
        Scaled central difference (default) or the exact sympy Jacobian.
    outputs : sequence of str, optional
        Outputs of the linear system, any of :data:`OUTPUTS` (default: the nine
        states, ``C = I``, ``D = 0``).
    channels : dict of str to (str, str), optional
        Channels whose zeros are reported, name -> ``(input, output)`` with the input
        in :data:`INPUTS` and the output in :data:`OUTPUTS` (default :data:`CHANNELS`).
    mimo_inputs, mimo_outputs : sequence of str, optional
        The MIMO choice whose zeros are reported (default ``Phi_com, delta_c,
        delta_e`` -> ``V, h, alpha``; ``V, h, gamma`` would be degenerate, since
        ``h_dot = V sin gamma`` ties the ``h`` row to the ``V`` and ``gamma`` rows).
        A non-square choice needs slycot.
    rel_step : float, optional
        Relative step of the central difference (ignored by ``"symbolic"``); the
        default ~ eps^(1/3) balances truncation against round-off.
    name : str, optional
        Name of the ``StateSpace``.

    Returns
    -------
    Linearization

    Raises
    ------
    TypeError
        ``trim`` is not a :class:`TrimResult`.
    ValueError
        Unknown method, output, channel signal or step; ``"symbolic"`` with a
        choking table; a non-square MIMO choice without slycot.

    Examples
    --------
    >>> from ahv_analysis import find_trim, linearize_at_trim
    >>> lin = linearize_at_trim(find_trim(6000.0, 80000.0))
    >>> lin.A.shape
    (9, 9)
    >>> lin.nonminimum_phase
    ['delta_e->h', 'delta_e->gamma', 'delta_c->gamma', 'Phi->V']
    """
    if not isinstance(trim, TrimResult):
        raise TypeError(f"trim must be a TrimResult (from find_trim), got "
                        f"{type(trim).__name__}")
    if method not in _METHODS:
        raise ValueError(f"method = {method!r} is not one of {', '.join(_METHODS)}")
    outputs = tuple(STATES) if outputs is None else _check_names(outputs, OUTPUTS, "outputs")
    channels = dict(CHANNELS if channels is None else _check_channels(channels))
    mimo_inputs = _check_names(mimo_inputs, INPUTS, "mimo_inputs")
    mimo_outputs = _check_names(mimo_outputs, OUTPUTS, "mimo_outputs")
    if len(mimo_inputs) != len(mimo_outputs) and not has_slycot():
        raise ValueError(
            f"mimo_inputs = {list(mimo_inputs)} and mimo_outputs = {list(mimo_outputs)} "
            "are not square; non-square zeros need slycot (pip install slycot)")
    if not (isinstance(rel_step, float) and 1e-12 < rel_step < 1e-2):
        raise ValueError(f"rel_step = {rel_step!r} must be a float in (1e-12, 1e-2)")

    # One Jacobian of every output the analysis needs (the states for the channels
    # and the MIMO choice, plus the requested outputs).
    needed = tuple(dict.fromkeys(STATES + outputs + tuple(mimo_outputs)
                                 + tuple(o for _, o in channels.values())))
    if method == "central":
        jac = _central_jacobian(trim, needed, rel_step)
    else:
        jac = _symbolic_jacobian(trim, needed)
    n = len(STATES)
    for k, label in enumerate(needed):
        if label in STATES:            # a state output: exactly a unit row
            jac[n + k] = 0.0
            jac[n + k, STATES.index(label)] = 1.0
    A, B = jac[:n, :n], jac[:n, n:]
    rows = [n + needed.index(o) for o in outputs]
    C, D = jac[rows, :n], jac[rows, n:]
    sys = ct.ss(A, B, C, D, states=list(STATES), inputs=list(INPUTS),
                outputs=list(outputs), name=name)

    full = _scaled_system(A, B, jac[n:, :n], jac[n:, n:], needed)
    zero_sets = {label: transmission_zeros(full, [inp], [out])
                 for label, (inp, out) in channels.items()}
    return Linearization(sys=sys, trim=trim, method=method, modes=identify_modes(A),
                         channels=zero_sets,
                         mimo=transmission_zeros(full, mimo_inputs, mimo_outputs),
                         full_scaled=full)


def plot_pole_zero_map(lin: Linearization, *, channels: Sequence[str] | None = None,
                       blends: Mapping[str, ZeroSet] | None = None,
                       xlim: tuple[float, float] | None = None,
                       ylim: tuple[float, float] | None = None) -> matplotlib.figure.Figure:
    """Pole-zero map of a linearisation.

    Parameters
    ----------
    lin : Linearization
        Result of :func:`linearize_at_trim`.
    channels : sequence of str, optional
        Channels of ``lin.channels`` whose zeros are drawn (default: all).
    blends : dict of str to ZeroSet, optional
        Further zero sets to draw (e.g. from :meth:`Linearization.blended_zeros`),
        label -> zeros.
    xlim, ylim : (float, float), optional
        Axis limits [1/s] (e.g. a zoom on the rigid-body region).

    Returns
    -------
    matplotlib.figure.Figure
        Poles as crosses, each channel's transmission zeros as open circles.
    """
    if not isinstance(lin, Linearization):
        raise TypeError(f"lin must be a Linearization, got {type(lin).__name__}")
    channels = list(lin.channels) if channels is None else list(channels)
    unknown = [c for c in channels if c not in lin.channels]
    if unknown:
        raise ValueError(f"channels {unknown} are not in the linearisation; known: "
                         f"{', '.join(lin.channels)}")
    sets = {name: lin.channels[name] for name in channels}
    sets.update(blends or {})
    fig = matplotlib.figure.Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.add_subplot()
    ax.axhline(0.0, color="0.7", lw=0.8)
    ax.axvline(0.0, color="0.7", lw=0.8)
    poles = lin.poles
    ax.plot(poles.real, poles.imag, "x", color="k", ms=9, mew=2, label="poles")
    for k, (name, zs) in enumerate(sets.items()):
        ax.plot(zs.zeros.real, zs.zeros.imag, "o", mfc="none", ms=7 + 3 * k, mew=1.5,
                label=f"zeros {name}" + (" (degenerate)" if zs.degenerate else ""))
    if xlim is not None:
        ax.set_xlim(xlim)
    if ylim is not None:
        ax.set_ylim(ylim)
    ax.set_xlabel("real part [1/s]")
    ax.set_ylabel("imaginary part [rad/s]")
    ax.legend(fontsize="small")
    return fig


def _model_outputs(trim: TrimResult, x: Any, u: Any,
                   needed: Sequence[str], ops: Any) -> list[Any]:
    c = trim.params
    xdot, sig = plant_equations(0.0, x, u, c, ops)
    named = dict(zip(STATES, x))
    named.update(sig)
    return list(xdot) + [named[o] for o in needed]


def _central_jacobian(trim: TrimResult, needed: Sequence[str], rel_step: float
                      ) -> np.ndarray:
    z0 = np.concatenate([trim.states, trim.inputs])
    names = STATES + INPUTS
    n = len(STATES)
    jac = np.empty((n + len(needed), z0.size))
    for j, label in enumerate(names):
        step = rel_step * max(abs(z0[j]), SCALES[label])
        hi, lo = z0.copy(), z0.copy()
        hi[j] += step
        lo[j] -= step
        f_hi = _model_outputs(trim, hi[:n], hi[n:], needed, NUMERIC)
        f_lo = _model_outputs(trim, lo[:n], lo[n:], needed, NUMERIC)
        jac[:, j] = (np.array(f_hi, dtype=float) - np.array(f_lo, dtype=float)) / (2 * step)
    return jac


def _symbolic_jacobian(trim: TrimResult, needed: Sequence[str]) -> np.ndarray:
    if not trim.params["choking"].symbolic:
        raise ValueError("method = 'symbolic' needs an analytic choking limit "
                         "('rayleigh' or a constant); a ChokingTable is numeric only")
    symbols = sp.symbols(STATES + INPUTS)
    n = len(STATES)
    z0 = [float(v) for v in np.concatenate([trim.states, trim.inputs])]
    ops = LocalSymbolicOps(dict(zip(symbols, z0)))
    exprs = _model_outputs(trim, symbols[:n], symbols[n:], needed, ops)
    jac = sp.Matrix([sp.sympify(e) for e in exprs]).jacobian(sp.Matrix(symbols))
    return np.array(sp.lambdify([symbols], jac, modules="numpy")(z0), dtype=float)


def _scaled_system(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                   outputs: Sequence[str]) -> ct.StateSpace:
    """The realisation in scaled variables (``x = Sx xs``, ``u = Su us``, ``y = Sy ys``)."""
    sx = np.array([SCALES[s] for s in STATES])
    su = np.array([SCALES[s] for s in INPUTS])
    sy = np.array([SCALES[s] for s in outputs])
    return ct.ss(A * sx[None, :] / sx[:, None], B * su[None, :] / sx[:, None],
                 C * sx[None, :] / sy[:, None], D * su[None, :] / sy[:, None],
                 states=list(STATES), inputs=list(INPUTS), outputs=list(outputs))


def _check_names(names: Any, known: Sequence[str], label: str) -> tuple[str, ...]:
    if isinstance(names, str) or not all(isinstance(s, str) for s in names):
        raise TypeError(f"{label} must be a sequence of signal names, got {names!r}")
    names = tuple(names)
    unknown = [s for s in names if s not in known]
    if unknown or not names:
        raise ValueError(f"{label} = {list(names)}: unknown or empty (unknown: {unknown}); "
                         f"known: {', '.join(known)}")
    if len(set(names)) != len(names):
        raise ValueError(f"{label} = {list(names)} repeats a signal")
    return cast(tuple[str, ...], names)


def _check_channels(channels: Any) -> dict[str, tuple[str, str]]:
    if not isinstance(channels, dict):
        raise TypeError(f"channels must be a dict of name -> (input, output), got "
                        f"{type(channels).__name__}")
    for label, pair in channels.items():
        if not (isinstance(pair, (tuple, list)) and len(pair) == 2
                and pair[0] in INPUTS and pair[1] in OUTPUTS):
            raise ValueError(f"channels[{label!r}] = {pair!r} must be (input, output) "
                             f"with input in {INPUTS} and output in {OUTPUTS}")
    return {label: tuple(pair) for label, pair in channels.items()}
