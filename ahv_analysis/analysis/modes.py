"""Poles by mode and transmission zeros of the AHV's linear model.

:func:`identify_modes` reads the poles of a state matrix by the mode each belongs to,
:func:`transmission_zeros` the zeros of a channel or a square input/output choice;
:func:`ahv_analysis.analysis.linearize.linearize_at_trim` calls both on the model
linearised at a trim (and that module re-exports the names here).

Modes: each pole is assigned to a group of states by its participation factors
``p_kj = |w_kj v_kj|`` (left and right eigenvectors of the state matrix scaled by
:data:`SCALES`; participation factors do not depend on the scaling, which only
conditions the eigenproblem), so that the total participation is largest with each
group receiving as many poles as it has states (see :func:`identify_modes`):

============  =====================
mode          states
============  =====================
short_period  alpha, Q
phugoid       V, gamma
altitude      h
elastic_1     eta1, eta1_dot
elastic_2     eta2, eta2_dot
============  =====================

The altitude pole is the integrator ``h_dot = V sin gamma``: at ``gamma = 0`` it is
exactly 0 (a change of ``V`` and ``h`` at constant dynamic pressure changes no force),
otherwise small.

Zeros (:func:`transmission_zeros`, :class:`ZeroSet`) are computed on the scaled
realisation (zeros do not depend on state, input or output scaling, but the
generalized eigenproblem behind them is better conditioned).  Decoupling zeros (a pole
that the channel cannot move or see, such as the altitude pole seen from ``gamma``)
are set apart, not reported as transmission zeros.  Zeros at infinity show up
numerically as finite but huge values: every zero with ``|z| > ZERO_MAGNITUDE_LIMIT``
(1e6 rad/s, far beyond the elastic modes) is dropped and counted in
:attr:`ZeroSet.infinite`.  A right-half-plane zero is one with
``Re z > RHP_TOL * max(1, |z|)``.

Without slycot, only square channels have zeros (python-control's QZ fallback);
with slycot (optional) non-square choices work too.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from typing import Any, cast

import control as ct
import numpy as np
from scipy.optimize import linear_sum_assignment

from ahv_analysis.model.dynamics import STATES

__all__ = ["DECOUPLING_TOL", "MODE_GROUPS", "RHP_TOL", "SCALES", "ZERO_MAGNITUDE_LIMIT",
           "Mode", "ZeroSet", "has_slycot", "identify_modes", "transmission_zeros"]

MODE_GROUPS = {
    "short_period": ("alpha", "Q"),
    "phugoid": ("V", "gamma"),
    "altitude": ("h",),
    "elastic_1": ("eta1", "eta1_dot"),
    "elastic_2": ("eta2", "eta2_dot"),
}
#: Characteristic magnitude of every state, input and output [native units]: the floor
#: of the finite-difference step scale and the scaling of the realisation.
SCALES = {
    "V": 100.0, "h": 1000.0, "gamma": 0.01, "alpha": 0.01, "Q": 0.01,
    "eta1": 0.01, "eta1_dot": 0.1, "eta2": 0.01, "eta2_dot": 0.1,
    "Phi_com": 0.1, "delta_c": 0.01, "delta_e": 0.01, "thrust_dist": 0.01,
    "Phi": 0.1, "Phi_choke": 0.1, "Mach": 0.1, "qbar": 100.0,
    "T": 1000.0, "L": 1000.0, "D": 1000.0, "M": 1000.0,
}
ZERO_MAGNITUDE_LIMIT = 1e6
RHP_TOL = 1e-6
DECOUPLING_TOL = 1e-8


@dataclasses.dataclass(frozen=True)
class Mode:
    """One pole and the mode it belongs to.

    Attributes
    ----------
    pole : complex
        The eigenvalue [1/s].
    name : str
        One of the keys of :data:`MODE_GROUPS`.
    participation : dict of str to float
        Participation of each mode group (sums to 1).
    natural_frequency : float
        ``|pole|`` [rad/s].
    damping : float
        ``-Re(pole)/|pole|`` (negative for an unstable pole; 1 for a pole at 0).
    """

    pole: complex
    name: str
    participation: dict[str, float]
    natural_frequency: float
    damping: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (``pole`` as ``[re, im]``).

        Returns
        -------
        dict
            ``pole``, ``mode``, ``participation``, ``natural_frequency``, ``damping``.
        """
        return {"pole": _pair(self.pole), "mode": self.name,
                "participation": {k: float(v) for k, v in self.participation.items()},
                "natural_frequency": float(self.natural_frequency),
                "damping": float(self.damping)}


@dataclasses.dataclass(frozen=True)
class ZeroSet:
    """Transmission zeros of one channel or MIMO choice.

    Attributes
    ----------
    inputs, outputs : tuple of str
        The sub-system.
    zeros : ndarray of complex
        Finite transmission zeros, ``|z| <= ZERO_MAGNITUDE_LIMIT``, sorted by real part,
        largest first [1/s].
    infinite : int
        Numerically infinite zeros (``|z| > ZERO_MAGNITUDE_LIMIT``) that were dropped.
    decoupling : ndarray of complex
        Invariant zeros removed because they are decoupling zeros (poles the channel
        cannot move or cannot see) [1/s].
    degenerate : bool
        The transfer matrix is rank-deficient at every ``s`` (e.g. an input with no
        effect, such as the canard of ``parker2007-rigid``): zeros are undefined and
        ``zeros`` is empty.
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    zeros: np.ndarray
    infinite: int
    decoupling: np.ndarray
    degenerate: bool

    @property
    def rhp(self) -> np.ndarray:
        """The right-half-plane zeros."""
        return cast(np.ndarray, self.zeros[_is_rhp(self.zeros)])


def identify_modes(A: np.ndarray) -> tuple[Mode, ...]:
    """Poles of ``A`` with the mode each belongs to.

    Each pole goes to a mode group of :data:`MODE_GROUPS` so that the total
    participation is largest, with every group receiving as many poles as it has
    states and a complex-conjugate pair kept in one group.  (Reading each pole's
    largest participation alone is ambiguous here: at ``gamma = 0`` the altitude pole
    is exactly 0 with the eigenvector ``(dV, dh)`` at constant dynamic pressure, and
    the phugoid pair is strongly coupled to the altitude through the density.)

    Parameters
    ----------
    A : (9, 9) array_like
        State matrix in the state order of :data:`STATES` [native units].

    Returns
    -------
    tuple of Mode
        One per eigenvalue, sorted by real part, largest first, conjugates adjacent.
    """
    A = np.asarray(A, dtype=float)
    if A.shape != (len(STATES), len(STATES)):
        raise ValueError(f"A has shape {A.shape}; expected {(len(STATES),) * 2}")
    scale = np.array([SCALES[s] for s in STATES])
    lam, right = np.linalg.eig(A * scale[None, :] / scale[:, None])
    left = np.linalg.inv(right).T            # columns: left eigenvectors, w_k^T v_k = 1
    order = np.lexsort((-lam.imag, -np.round(lam.real, 9)))
    lam, right, left = lam[order], right[:, order], left[:, order]
    groups = list(MODE_GROUPS)
    share = np.empty((lam.size, len(groups)))
    for k in range(lam.size):
        p = np.abs(left[:, k] * right[:, k])
        p = p / p.sum()
        share[k] = [sum(p[STATES.index(s)] for s in MODE_GROUPS[g]) for g in groups]
    assigned = _assign_modes(lam, share, [len(MODE_GROUPS[g]) for g in groups])
    modes = []
    for k, g in enumerate(assigned):
        wn = float(abs(lam[k]))
        modes.append(Mode(pole=complex(lam[k]), name=groups[g],
                          participation=dict(zip(groups, map(float, share[k]))),
                          natural_frequency=wn,
                          damping=float(-lam[k].real / wn) if wn > 0 else 1.0))
    return tuple(modes)


def transmission_zeros(sys: ct.StateSpace, inputs: Sequence[str],
                       outputs: Sequence[str]) -> ZeroSet:
    """Transmission zeros of the sub-system ``inputs -> outputs``.

    The invariant zeros of the system pencil are computed (python-control's
    ``zeros()``: QZ without slycot, ``ab08nd`` with it); those that are input- or
    output-decoupling zeros (``[A - zI, B]`` or ``[A - zI; C]`` loses rank) are not
    transmission zeros and are set apart.  A pencil that is singular at every ``s``
    (a transfer matrix of deficient normal rank, such as an input with no effect)
    has no defined zeros: the result is flagged ``degenerate``.

    Parameters
    ----------
    sys : control.StateSpace
        A named state-space system, best in scaled variables.
    inputs, outputs : sequence of str
        Signal names of ``sys``.  A non-square choice needs slycot.

    Returns
    -------
    ZeroSet
    """
    inputs, outputs = tuple(inputs), tuple(outputs)
    if len(inputs) != len(outputs) and not has_slycot():
        raise ValueError(f"inputs {list(inputs)} -> outputs {list(outputs)} is not "
                         "square; non-square zeros need slycot (pip install slycot)")
    for label, names, known in (("inputs", inputs, sys.input_labels),
                                ("outputs", outputs, sys.output_labels)):
        unknown = [s for s in names if s not in known]
        if unknown or not names:
            raise ValueError(f"{label} = {list(names)}: unknown or empty; known: "
                             f"{', '.join(known)}")
    rows = [sys.output_labels.index(o) for o in outputs]
    cols = [sys.input_labels.index(i) for i in inputs]
    a, b = sys.A, sys.B[:, cols]
    c, d = sys.C[rows, :], sys.D[np.ix_(rows, cols)]
    empty = np.array([], dtype=complex)
    if _pencil_is_singular(a, b, c, d):
        return ZeroSet(inputs, outputs, empty, 0, empty, True)
    z = np.asarray(ct.ss(a, b, c, d).zeros(), dtype=complex)
    finite = np.isfinite(z) & (np.abs(z) <= ZERO_MAGNITUDE_LIMIT)
    z = z[finite]
    decoupled = np.array([_rank_drops(np.hstack([a - zk * np.eye(len(a)), b]))
                          or _rank_drops(np.vstack([a - zk * np.eye(len(a)), c]))
                          for zk in z], dtype=bool)
    return ZeroSet(inputs, outputs, _sorted(z[~decoupled]), int((~finite).sum()),
                   _sorted(z[decoupled]), False)


def has_slycot() -> bool:
    """True when the optional slycot package (non-square zeros) is importable."""
    try:
        import slycot  # noqa: F401
    except ImportError:
        return False
    return True


def _assign_modes(lam: np.ndarray, share: np.ndarray, capacity: Sequence[int]
                  ) -> list[int]:
    """Group index per pole: largest total participation under the capacities.

    Complex pairs (at most four, each needing a whole group of capacity 2) are
    placed by enumeration; the real poles then fill the remaining slots by a linear
    sum assignment.
    """
    tol = 1e-9 * max(1.0, float(np.max(np.abs(lam))))
    pairs = [k for k in range(lam.size) if lam[k].imag > tol]
    mates = {k: int(np.argmin(np.abs(lam - lam[k].conjugate()))) for k in pairs}
    reals = [k for k in range(lam.size) if abs(lam[k].imag) <= tol]
    roomy = [g for g, cap in enumerate(capacity) if cap >= 2]
    best: dict[int, int] = {}
    best_score = -np.inf
    for homes in itertools.permutations(roomy, len(pairs)):
        left_cap = list(capacity)
        choice = {}
        score = 0.0
        for k, g in zip(pairs, homes):
            left_cap[g] -= 2
            choice[k] = choice[mates[k]] = g
            score += 2.0 * share[k, g]
        # 9 poles, 9 slots: the remaining slots are exactly as many as the real poles.
        slots = [g for g, cap in enumerate(left_cap) for _ in range(cap)]
        if reals:
            rows, cols = linear_sum_assignment(-share[np.ix_(reals, slots)])
            for r, col in zip(rows, cols):
                choice[reals[r]] = slots[col]
                score += share[reals[r], slots[col]]
        if score > best_score:
            best, best_score = choice, score
    return [best[k] for k in range(lam.size)]


def _rank_drops(matrix: np.ndarray) -> bool:
    """True when ``matrix`` (wide or tall) has lost full rank, relative to its norm."""
    sv = np.linalg.svd(matrix, compute_uv=False)
    return bool(sv[-1] <= DECOUPLING_TOL * max(1.0, sv[0]))


def _pencil_is_singular(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray
                        ) -> bool:
    """True when the system pencil has deficient normal rank.

    Tested at three fixed complex points spread over the frequencies of the model
    (a genuine zero at all three has probability zero).
    """
    n = len(a)
    for s in (0.37 + 1.91j, -2.3 + 0.61j, 7.9 - 13.7j):
        pencil = np.block([[a - s * np.eye(n), b], [c, d]])
        if not _rank_drops(pencil):
            return False
    return True


def _sorted(values: Any) -> np.ndarray:
    values = np.asarray(values, dtype=complex)
    return cast(np.ndarray, values[np.lexsort((-values.imag, -np.round(values.real, 9)))])


def _is_rhp(values: Any) -> np.ndarray:
    values = np.asarray(values, dtype=complex)
    return cast(np.ndarray, values.real > RHP_TOL * np.maximum(1.0, np.abs(values)))


def _pair(value: Any) -> list[float]:
    value = complex(value)
    return [float(value.real), float(value.imag)]

