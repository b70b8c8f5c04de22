"""The certificate's hypothesis: the box of conditions it assumes (an :class:`Envelope`), as data.

The paper proves its bounds from quantities it only says exist (``|f_x|max``,
``|g_x|min``, ``Theta``).  They exist only over a stated set of conditions; an
:class:`Envelope` states that set:

* boxes for the states, the inputs, the elastic accelerations, the normalized errors
  (the paper's ``(-1, 1)`` or tighter) and the FPA reference rate ``gamma_ref_dot``;
* a box for the velocity governor's state ``V_adj`` of (14).  The FER may saturate
  (choke): the governor moves the reference to ``V_ref = V_des + V_adj`` and the
  velocity error ``e_V = V - V_ref`` keeps the dynamics of the unsaturated loop, so
  the bound (33) does not depend on it (``docs/guide-certify.md``, "Saturation and the
  governor"); what depends on it is where ``V`` can be, ``V_des + V_adj + e_V``.
  ``[0, 0]`` (the default when a file gives none) states a run that never chokes;
* the relative uncertainty of each coefficient group (``+-20 %`` of the aerodynamic
  groups by default, as the paper's Sect. 4 and the scenario's draw);
* the time interval (``t >= 0``), which bounds the time-varying terms ``beta_x(t)``,
  ``beta_x_dot(t)``, ``alpha_nom(t)``, ``alpha_nom_dot(t)`` through ``exp(-tau t)``;
* the initial normalized errors, which enter every ``lambda`` through ``e_tan(0)``;
* optionally a bound on ``|v_Q_dot|`` that replaces the one derived through (54).

Everything outside the envelope is outside the certificate.
:func:`ahv_analysis.certify.flight_check.check_run` says whether and when a flight
leaves it.  (Not the flight envelope of :mod:`ahv_analysis.analysis.flight_envelope`: this is
the set of conditions a certificate is conditional on.)

File format (TOML), every box ``[lower, upper]`` in the unit its key names::

    [envelope]
    name = "paper-default"
    description = "..."
    time_s = [0.0, inf]

    [envelope.scenario]          # Scenario fields that differ from paper_scenario()
    [envelope.uncertainty]       # group = fraction, e.g. lift = 0.2
    [envelope.boxes]             # V = [5800, 8200], alpha_deg = [1.1, 3.9], ...
    [envelope.initial]           # e_gamma_nor = 0.0, ... (initial normalized errors)
"""


from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any
import json
import math
import tomllib
import types
from importlib import resources
from pathlib import Path

import numpy as np

from ahv_analysis.model.parameters import PERTURBABLE_GROUPS
from ahv_analysis.controllers.scenario import Scenario, paper_scenario

from ahv_analysis._types import PathLike

__all__ = ["Envelope", "EnvelopeError", "VARIABLES", "NORMALIZED", "default_envelope",
           "load_envelope"]

_DEG = math.pi / 180.0
# native name: (file key, factor file -> native, native unit, meaning)
VARIABLES = {
    "V": ("V", 1.0, "ft/s", "velocity"),
    "h": ("h", 1.0, "ft", "altitude"),
    "gamma": ("gamma_deg", _DEG, "rad", "flight-path angle"),
    "alpha": ("alpha_deg", _DEG, "rad", "angle of attack"),
    "Q": ("Q_deg_s", _DEG, "rad/s", "pitch rate"),
    "eta1": ("eta1", 1.0, "ft*slug^0.5/ft", "first elastic coordinate"),
    "eta1_dot": ("eta1_dot", 1.0, "ft*slug^0.5/ft/s", "its rate"),
    "eta1_ddot": ("eta1_ddot", 1.0, "ft*slug^0.5/ft/s^2", "its acceleration (Fact 5)"),
    "eta2": ("eta2", 1.0, "ft*slug^0.5/ft", "second elastic coordinate"),
    "eta2_dot": ("eta2_dot", 1.0, "ft*slug^0.5/ft/s", "its rate"),
    "eta2_ddot": ("eta2_ddot", 1.0, "ft*slug^0.5/ft/s^2", "its acceleration (Fact 5)"),
    "Phi": ("Phi", 1.0, "-", "applied FER Sat(Phi_com), eq. (13)"),
    "V_adj": ("V_adj", 1.0, "ft/s", "velocity governor state (14), V_ref = V_des + V_adj"),
    "delta_c": ("delta_c_deg", _DEG, "rad", "canard deflection"),
    "delta_e": ("delta_e_deg", _DEG, "rad", "elevator deflection"),
    "thrust_dist": ("thrust_dist", 1.0, "-", "relative thrust disturbance"),
    "gamma_ref_dot": ("gamma_ref_dot_deg_s", _DEG, "rad/s", "rate of the FPA reference (15)"),
    "e_V_nor": ("e_V_nor", 1.0, "-", "normalized velocity error (18)"),
    "e_gamma_nor": ("e_gamma_nor", 1.0, "-", "normalized FPA error (38)"),
    "e_alpha_nor": ("e_alpha_nor", 1.0, "-", "normalized AoA error (38)"),
    "e_Q_nor": ("e_Q_nor", 1.0, "-", "normalized pitch-rate error (38)"),
}
NORMALIZED = ("e_V_nor", "e_gamma_nor", "e_alpha_nor", "e_Q_nor")
# the governor state's box when an envelope does not state one: the FER never saturated
_UNSATURATED = (0.0, 0.0)
_DEFAULT_FILE = "paper-default.toml"


class EnvelopeError(ValueError):
    """An envelope that is empty, inconsistent, non-finite or unreadable."""



@dataclasses.dataclass(frozen=True)
class Envelope:
    """The assumptions of a certificate.

    Attributes
    ----------
    name, description : str
    boxes : mapping of str to (float, float)
        ``[lower, upper]`` per variable of :data:`VARIABLES`, in native units (rad,
        rad/s, ft, ft/s).  Every variable must be given, but ``V_adj``: without it the
        box is ``[0, 0]`` (the FER never saturated), the only case files written
        before it existed describe.
    uncertainty : mapping of str to float
        Relative half-width of the coefficient box per group (``lift``, ``drag``,
        ``moment``, ``thrust``, ``generalized_force``), in ``[0, 1)``.  A coefficient
        ``c`` lies in ``c_nom [1 - x, 1 + x]`` at every time (Assumption 1).
    time : (float, float)
        ``[t0, t1]`` [s], ``0 <= t0 < t1``; ``t1`` may be ``inf``.
    initial : mapping of str to float
        Initial normalized errors ``e_x_nor(0)`` for ``x`` in V, gamma, alpha, Q.
    scenario : mapping
        Fields of :class:`Scenario` that differ from :func:`paper_scenario`.
    v_Q_dot_max : float or None
        Optional assumed bound on ``|v_Q_dot|`` [rad/s^2]; ``None`` derives it from
        (49), (54).
    """

    name: str
    description: str
    boxes: Mapping[str, tuple[float, float]]
    uncertainty: Mapping[str, float]
    time: tuple[float, float]
    initial: Mapping[str, float]
    scenario: Mapping[str, Any] = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({}))
    v_Q_dot_max: float | None = None

    def __post_init__(self) -> None:
        boxes = {k: _box(k, v) for k, v in dict(self.boxes).items()}
        boxes.setdefault("V_adj", _UNSATURATED)
        object.__setattr__(self, "boxes", types.MappingProxyType(boxes))
        object.__setattr__(self, "uncertainty", types.MappingProxyType(
            dict(self.uncertainty)))
        object.__setattr__(self, "initial", types.MappingProxyType(dict(self.initial)))
        object.__setattr__(self, "scenario", types.MappingProxyType(dict(self.scenario)))
        _validate(self)

    def to_scenario(self) -> Scenario:
        """The :class:`Scenario` (gains, bounds) this envelope certifies.

        Returns
        -------
        Scenario
            The paper's scenario with the envelope's ``scenario`` fields applied.
        """
        try:
            return paper_scenario(**dict(self.scenario))
        except ValueError as exc:
            raise EnvelopeError(f"envelope {self.name!r}: scenario: {exc}") from exc

    def box(self, name: str) -> tuple[float, float]:
        """``(lower, upper)`` of variable ``name`` [native units].

        Parameters
        ----------
        name : str
            A variable the envelope bounds (``EnvelopeError`` otherwise).

        Returns
        -------
        tuple of float
            ``(lower, upper)``.
        """
        if name not in self.boxes:
            raise EnvelopeError(f"envelope {self.name!r} has no box for {name!r}")
        return self.boxes[name]

    def decay_box(self, tau: float) -> tuple[float, float]:
        """Range of ``exp(-tau t)`` over the time interval, rounded outward.

        Parameters
        ----------
        tau : float
            Decay rate [1/s].

        Returns
        -------
        tuple of float
            ``(lower, upper)``, within ``[0, 1]``.
        """
        from flint import arb

        from ahv_analysis.certify.interval import lower_float, upper_float

        t0, t1 = self.time
        upper = upper_float((-arb(float(tau)) * arb(t0)).exp())
        lower = 0.0 if math.isinf(t1) else max(0.0, lower_float(
            (-arb(float(tau)) * arb(t1)).exp()))
        return lower, min(upper, 1.0)

    def replace(self, **changes: Any) -> Envelope:
        """A validated copy with some fields changed; ``boxes`` are merged by name.

        Returns
        -------
        Envelope
            The new envelope; ``uncertainty`` is merged by group as ``boxes``.
        """
        if "boxes" in changes:
            changes["boxes"] = {**self.boxes, **changes["boxes"]}
        if "uncertainty" in changes:
            changes["uncertainty"] = {**self.uncertainty, **changes["uncertainty"]}
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary in the file's units (inverse of :meth:`from_dict`).

        Returns
        -------
        dict
            ``name``, ``description``, ``time_s``, ``scenario``, ``uncertainty``,
            ``boxes``, ``initial`` and ``v_Q_dot_max``.
        """
        boxes = {}
        for name, (lo, hi) in self.boxes.items():
            key, factor = VARIABLES[name][0], VARIABLES[name][1]
            boxes[key] = [_file_value(lo, factor), _file_value(hi, factor)]
        return {"name": self.name, "description": self.description,
                "time_s": [self.time[0], _json_float(self.time[1])],
                "scenario": dict(self.scenario), "uncertainty": dict(self.uncertainty),
                "boxes": boxes, "initial": dict(self.initial),
                "v_Q_dot_max": self.v_Q_dot_max}

    def to_toml(self) -> str:
        """The envelope as the text of an envelope file (inverse of :func:`load_envelope`).

        Returns
        -------
        str
            An ``[envelope]`` table with its ``scenario``, ``uncertainty``, ``boxes``
            and ``initial`` tables; every float as its shortest round-trip form, so
            the file loads back to exactly these boxes.

        Examples
        --------
        >>> import tomllib
        >>> from ahv_analysis import default_envelope
        >>> from ahv_analysis.certify.hypothesis import Envelope
        >>> env = default_envelope()
        >>> Envelope.from_dict(tomllib.loads(env.to_toml())["envelope"]) == env
        True
        """
        d = self.to_dict()

        def value(v: Any) -> str:
            if isinstance(v, bool):
                return "true" if v else "false"
            if isinstance(v, (int, float)):
                return "inf" if v == math.inf else repr(float(v)) if isinstance(v, float) \
                    else str(v)
            if isinstance(v, (list, tuple)):
                return "[" + ", ".join(value(x) for x in v) + "]"
            return json.dumps(str(v))
        lines = ["[envelope]", f"name = {value(d['name'])}",
                 f"description = {value(d['description'])}",
                 f"time_s = {value([self.time[0], self.time[1]])}"]
        if d["v_Q_dot_max"] is not None:
            lines.append(f"v_Q_dot_max = {value(d['v_Q_dot_max'])}")
        for table in ("scenario", "uncertainty", "boxes", "initial"):
            lines += ["", f"[envelope.{table}]"]
            lines += [f"{k} = {value(v)}" for k, v in d[table].items()]
        return "\n".join(lines) + "\n"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, origin: str = "envelope") -> Envelope:
        """Build from the dictionary of a file's ``[envelope]`` table or :meth:`to_dict`.

        Parameters
        ----------
        data : mapping
            The table (box values in the file's units).
        origin : str, optional
            Where it came from, named in error messages.

        Returns
        -------
        Envelope
            The envelope, boxes in native units.
        """
        data = dict(data)
        known = {"name", "description", "time_s", "scenario", "uncertainty", "boxes",
                 "initial", "v_Q_dot_max"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise EnvelopeError(f"{origin}: unknown key(s) {', '.join(unknown)}; known: "
                                f"{', '.join(sorted(known))}")
        keys = {v[0]: (k, v[1]) for k, v in VARIABLES.items()}
        boxes = {}
        for key, value in dict(data.get("boxes", {})).items():
            if key not in keys:
                raise EnvelopeError(f"{origin}: unknown box {key!r}; known: "
                                    f"{', '.join(keys)}")
            name, factor = keys[key]
            lo, hi = _box(key, value)
            boxes[name] = (lo * factor, hi * factor)
        time = _box("time_s", [_from_json_float(v) for v in data.get("time_s", [0.0, math.inf])],
                    allow_inf=True)
        return cls(name=str(data.get("name", origin)),
                   description=str(data.get("description", "")), boxes=boxes,
                   uncertainty=dict(data.get("uncertainty", {})), time=time,
                   initial=dict(data.get("initial", {})),
                   scenario=dict(data.get("scenario", {})),
                   v_Q_dot_max=data.get("v_Q_dot_max"))


def default_envelope() -> Envelope:
    """The envelope of the paper's scenario (``ahv_analysis/certify/data/paper-default.toml``).

    Returns
    -------
    Envelope
        The shipped default envelope (see ``docs/guide-certify.md``).

    Examples
    --------
    >>> from ahv_analysis import default_envelope
    >>> env = default_envelope()
    >>> env.name
    'paper-default'
    >>> list(env.boxes)[:5]
    ['V', 'h', 'gamma', 'alpha', 'Q']
    """
    text = (resources.files("ahv_analysis.certify") / "data" / _DEFAULT_FILE).read_text()
    return _from_text(text, origin=_DEFAULT_FILE)


def load_envelope(path: PathLike) -> Envelope:
    """Read an envelope from a TOML file (``[envelope]`` table) or a JSON file.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.json`` file, or a TOML file (any other suffix).

    Returns
    -------
    Envelope
        The envelope of the file.

    Raises
    ------
    EnvelopeError
        Missing or unreadable file, unknown key, or an invalid envelope.

    Examples
    --------
    >>> import json, pathlib, tempfile
    >>> from ahv_analysis import default_envelope, load_envelope
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "envelope.json"
    >>> _ = path.write_text(json.dumps(default_envelope().to_dict()))
    >>> env = load_envelope(path)
    >>> env.name, env.boxes == default_envelope().boxes
    ('paper-default', True)
    >>> import shutil; shutil.rmtree(path.parent)
    """
    path = Path(path)
    if not path.is_file():
        raise EnvelopeError(f"envelope file {str(path)!r} does not exist")
    try:
        text = path.read_text()
    except OSError as exc:
        raise EnvelopeError(f"cannot read envelope file {str(path)!r}: {exc}") from exc
    if path.suffix == ".json":
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise EnvelopeError(f"cannot read envelope file {str(path)!r}: {exc}") from exc
        return Envelope.from_dict(data.get("envelope", data), origin=str(path))
    return _from_text(text, origin=str(path))


def _from_text(text: str, *, origin: str) -> Envelope:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise EnvelopeError(f"cannot read envelope file {origin!r}: {exc}") from exc
    if "envelope" not in data:
        raise EnvelopeError(f"envelope file {origin!r} has no [envelope] table")
    return Envelope.from_dict(data["envelope"], origin=origin)


def _box(name: str, value: Any, *, allow_inf: bool = False) -> tuple[float, float]:
    if isinstance(value, (list, tuple)) and len(value) == 0:
        raise EnvelopeError(f"box {name} = [] is empty: give it as [lower, upper]")
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise EnvelopeError(f"box {name} = {value!r} must be a pair [lower, upper]") from None
    for label, v in (("lower", lo), ("upper", hi)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)):
            raise EnvelopeError(f"box {name} = {list(value)!r}: {label} bound {v!r} is not "
                                "a number")
        if math.isnan(v) or (math.isinf(v) and not (allow_inf and label == "upper")):
            raise EnvelopeError(f"box {name} = {list(value)!r}: {label} bound {v!r} must be "
                                "finite")
    if lo > hi:
        raise EnvelopeError(f"box {name} = [{lo!r}, {hi!r}] is empty: the lower bound is "
                            "above the upper bound")
    return float(lo), float(hi)


def _validate(env: Envelope) -> None:
    missing = sorted(set(VARIABLES) - set(env.boxes))
    if missing:
        raise EnvelopeError(f"envelope {env.name!r}: no box for {', '.join(missing)} "
                            "(every variable of VARIABLES needs one)")
    for name in NORMALIZED:
        lo, hi = env.boxes[name]
        if lo < -1.0 or hi > 1.0:
            raise EnvelopeError(f"envelope {env.name!r}: box {name} = [{lo}, {hi}] leaves "
                                "[-1, 1]; the tangent errors (18), (39) exist only inside it")
    for name in ("V",):
        if env.boxes[name][0] <= 0.0:
            raise EnvelopeError(f"envelope {env.name!r}: box V = {list(env.boxes['V'])} must "
                                "be > 0 ft/s (the laws divide by V)")
    for group, frac in env.uncertainty.items():
        if group not in PERTURBABLE_GROUPS:
            raise EnvelopeError(f"envelope {env.name!r}: uncertainty group {group!r} is not "
                                f"one of {', '.join(PERTURBABLE_GROUPS)}")
        if isinstance(frac, bool) or not isinstance(frac, (int, float)) \
                or not math.isfinite(frac) or not 0.0 <= frac < 1.0:
            raise EnvelopeError(f"envelope {env.name!r}: uncertainty {group} = {frac!r} "
                                "must be a finite fraction in [0, 1)")
    t0, t1 = _box("time_s", env.time, allow_inf=True)
    if t0 < 0.0 or not t1 > t0:
        raise EnvelopeError(f"envelope {env.name!r}: time_s = [{t0}, {t1}] must satisfy "
                            "0 <= t0 < t1")
    object.__setattr__(env, "time", (t0, t1))
    for key, value in env.initial.items():
        if key not in NORMALIZED:
            raise EnvelopeError(f"envelope {env.name!r}: initial {key!r} is not one of "
                                f"{', '.join(NORMALIZED)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or not -1.0 < value < 1.0:
            raise EnvelopeError(f"envelope {env.name!r}: initial {key} = {value!r} must be "
                                "a finite number in (-1, 1)")
        lo, hi = env.boxes[key]
        if not lo <= value <= hi:
            raise EnvelopeError(f"envelope {env.name!r}: initial {key} = {value!r} is outside "
                                f"its box [{lo}, {hi}]")
    if env.v_Q_dot_max is not None:
        v = env.v_Q_dot_max
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or not v > 0.0:
            raise EnvelopeError(f"envelope {env.name!r}: v_Q_dot_max = {v!r} must be a "
                                "finite number > 0 rad/s^2 (or absent)")
    env.to_scenario()


def _file_value(native: float, factor: float) -> float:
    """The file-unit float that :meth:`Envelope.from_dict` turns back into ``native``.

    ``native / factor`` can come back one unit in the last place off; the nearest
    floats around it are tried so that a saved envelope (a certificate's) states
    exactly the boxes that were certified.
    """
    value = native / factor
    candidates = [value]
    up = down = value
    for _ in range(4):
        up, down = math.nextafter(up, math.inf), math.nextafter(down, -math.inf)
        candidates += [up, down]
    for v in candidates:
        if v * factor == native:
            return v
    return value


def _json_float(value: float) -> float | str:
    return "inf" if math.isinf(value) else value


def _from_json_float(value: Any) -> Any:
    return math.inf if value in ("inf", "Infinity") else value

