"""Parameter sets of the AHV model: data with provenance, validation and perturbation.

A parameter set is a table of coefficients, each with a value, a unit, a provenance tag
(``published``, ``assumed``, ``derived``, ``calibrated``), a source and a perturbation
group.  The package ships two sets (``ahv_analysis/model/data/*.toml``):

``an2020-substitute`` (default)
    The published Parker et al. (2007) rigid model with the assumed canard, two elastic
    modes and the Rayleigh / oblique-shock choking model; the model page of the
    documentation (``docs/model.md``) gives every coefficient with its provenance.
``parker2007-rigid``
    The published rigid model alone: canard and elastic coupling are zero.

A user file has the same layout (``[meta]`` with an optional ``extends`` naming a set
or another file, and ``[coefficients.<name>]`` tables); a file that extends a set only
lists what it changes.  Anything else (another section, a ``[meta]`` key other than
``name``, ``description``, ``extends``, a coefficient field other than ``value``,
``unit``, ``provenance``, ``source``, ``group``) is refused, naming the file and key.

Perturbation (Assumption 1 of the paper): a coefficient ``c`` of a perturbed group
becomes ``c_nom * (1 + d)`` (constant draw) or, for the aerodynamic groups when
``time_varying=True``, ``c_nom * (1 + d + a sin(w t + phi))``.  The draws are
``d ~ U(-x, x)`` (constant) or ``d ~ U(-x/2, x/2)``, ``a ~ U(0, x/2)``,
``w ~ U(0.05, 0.5)`` rad/s, ``phi ~ U(0, 2 pi)`` (time-varying), so that
``|c/c_nom - 1| <= x`` at every time.  The draws are taken for every perturbable
coefficient in table order whatever the groups asked for, so one seed gives the same
numbers for a coefficient whichever groups are perturbed.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
import types
from importlib import resources
from pathlib import Path

import numpy as np
from collections.abc import KeysView, Mapping
from typing import Any

from ahv_analysis._types import PathLike

__all__ = [
    "Coefficient",
    "ParameterSet",
    "ParameterError",
    "AERO_GROUPS",
    "PERTURBABLE_GROUPS",
    "available_parameter_sets",
    "load_parameters",
    "perturb_parameters",
]

PROVENANCE_TAGS = ("published", "assumed", "derived", "calibrated")
AERO_GROUPS = ("lift", "drag", "moment")
PERTURBABLE_GROUPS = AERO_GROUPS + ("thrust", "generalized_force")
GROUPS = PERTURBABLE_GROUPS + ("fixed",)
DEFAULT_SET = "an2020-substitute"

# Coefficients that physics fixes to be strictly positive (or non-negative).
_POSITIVE = (
    "mass", "Iyy", "S", "cbar", "g0", "rho0", "hs", "omega1", "omega2",
    "cp_burn", "f_st", "H_f", "eta_c", "choke_scale",
)
_NON_NEGATIVE = ("xi1", "xi2", "Phi_cool", "zT")
_ABOVE_ONE = ("gamma_inlet", "gamma_burn")

# The sections of a parameter file, and the keys of its [meta] table (all strings).
_SECTIONS = ("meta", "coefficients")
_META_KEYS = ("name", "description", "extends")


class ParameterError(ValueError):
    """A parameter set that is missing, malformed or physically impossible."""


@dataclasses.dataclass(frozen=True)
class Coefficient:
    """One model coefficient and where its value comes from.

    Attributes
    ----------
    value : float
        Value in the model's native units (``unit``).
    unit : str
        Unit of ``value`` (ft, slug, lbf, s, rad).
    provenance : str
        One of ``published``, ``assumed``, ``derived``, ``calibrated``.
    source : str
        Where the value comes from.
    group : str
        Perturbation group (``lift``, ``drag``, ``moment``, ``thrust``,
        ``generalized_force``) or ``fixed``.
    """

    value: float
    unit: str
    provenance: str
    source: str
    group: str


@dataclasses.dataclass(frozen=True)
class ParameterSet:
    """A validated table of model coefficients.

    Attributes
    ----------
    name : str
        Name of the set (or of the file it came from).
    coefficients : mapping of str to Coefficient
        The table, read-only.
    variation : mapping of str to tuple of float
        Time variation ``(a, w, phi)`` per aerodynamic coefficient, so that the
        coefficient at time ``t`` is ``value * (1 + a sin(w t + phi))`` with ``value``
        the (possibly perturbed) constant part.  Empty for a nominal set.
    nominal : ParameterSet or None
        The set this one was perturbed from (``None`` for a nominal set).
    perturbation : mapping of str to float
        The relative constant deviation ``d`` drawn per coefficient (empty if nominal).
    """

    name: str
    coefficients: types.MappingProxyType[str, Coefficient]
    variation: types.MappingProxyType[str, tuple[float, float, float]] = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({}))
    nominal: ParameterSet | None = None
    perturbation: types.MappingProxyType[str, float] = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({}))

    def __getitem__(self, key: str) -> float:
        return self.coefficients[key].value

    def __contains__(self, key: object) -> bool:
        return key in self.coefficients

    def keys(self) -> KeysView[str]:
        """Names of the coefficients of the table.

        Returns
        -------
        KeysView of str
            The coefficient names, in table order.
        """
        return self.coefficients.keys()

    @property
    def values(self) -> dict[str, float]:
        """Dictionary of name to value [native units]."""
        return {k: c.value for k, c in self.coefficients.items()}

    def provenance(self, key: str) -> str:
        """Provenance tag of coefficient ``key``.

        Parameters
        ----------
        key : str
            Name of a coefficient of the table (``KeyError`` otherwise).

        Returns
        -------
        str
            Its provenance tag (``assumed`` for a user override).
        """
        return self.coefficients[key].provenance

    def with_overrides(self, overrides: Mapping[str, float], *, source: str = "user override",
                       name: str | None = None) -> ParameterSet:
        """Return a copy with some values replaced (and validated).

        Parameters
        ----------
        overrides : mapping of str to float
            New values [native units].  Unknown names are refused.
        source : str, optional
            Source recorded for the new values; their provenance becomes ``assumed``.
        name : str, optional
            Name of the new set (default: this name with ``+overrides``).

        Returns
        -------
        ParameterSet
            The new, validated set; this one is unchanged.

        Raises
        ------
        ParameterError
            An unknown name or a value that fails validation.
        """
        table = dict(self.coefficients)
        for key, value in overrides.items():
            if key not in table:
                raise ParameterError(
                    f"override key {key!r} is not a coefficient of set {self.name!r}; "
                    f"known keys: {', '.join(sorted(table))}")
            old = table[key]
            table[key] = Coefficient(_as_float(value, key, origin="overrides"),
                                     old.unit, "assumed", source, old.group)
        new = dataclasses.replace(
            self, name=name or f"{self.name}+overrides",
            coefficients=types.MappingProxyType(table))
        _validate(new.coefficients, origin=f"overrides of {self.name!r}")
        return new

    def to_params(self) -> dict[str, float]:
        """Flat dictionary for the python-control plant block.

        Each aerodynamic coefficient ``k`` brings ``k`` and its time variation
        ``k_tv_amp``, ``k_tv_freq``, ``k_tv_phase`` (zero for a constant set).

        Returns
        -------
        dict of str to float
            Coefficient name to value [native units], with the variation keys.
        """
        params = self.values
        for key, coef in self.coefficients.items():
            if coef.group in AERO_GROUPS:
                amp, freq, phase = self.variation.get(key, (0.0, 0.0, 0.0))
                params[f"{key}_tv_amp"] = float(amp)
                params[f"{key}_tv_freq"] = float(freq)
                params[f"{key}_tv_phase"] = float(phase)
        return params

    def to_table(self) -> list[dict[str, Any]]:
        """The table as a list of dictionaries (for reports and ``pandas``).

        Returns
        -------
        list of dict
            One row per coefficient: ``name``, ``value``, ``unit``, ``provenance``,
            ``source``, ``group`` and, for a perturbed set, ``nominal``.
        """
        rows = []
        for key, coef in self.coefficients.items():
            row = {"name": key, **dataclasses.asdict(coef)}
            if self.nominal is not None:
                row["nominal"] = self.nominal[key]
            rows.append(row)
        return rows


def available_parameter_sets() -> list[str]:
    """Names of the parameter sets shipped with the package.

    Returns
    -------
    list of str
        The names :func:`load_parameters` accepts besides a file path
        (see ``docs/model.md``).

    Examples
    --------
    >>> from ahv_analysis import available_parameter_sets
    >>> available_parameter_sets()
    ['an2020-substitute', 'parker2007-rigid']
    """
    return list(_shipped_names())


@functools.lru_cache(maxsize=None)
def _shipped_names() -> tuple[str, ...]:
    # package data: listed once per process
    folder = resources.files("ahv_analysis.model") / "data"
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))


def load_parameters(name_or_path: PathLike = DEFAULT_SET, *,
                    overrides: Mapping[str, float] | None = None) -> ParameterSet:
    """Load a parameter set by name or from a TOML file.

    Parameters
    ----------
    name_or_path : str or path-like, optional
        A shipped set (see :func:`available_parameter_sets`) or a TOML file.
    overrides : mapping of str to float, optional
        Values that replace those of the set [native units].

    Returns
    -------
    ParameterSet

    Raises
    ------
    ParameterError
        Unknown set, unreadable file, missing or unknown key, non-numeric or
        non-finite value, unknown provenance or group, or a sign that physics fixes.

    Examples
    --------
    >>> from ahv_analysis import load_parameters
    >>> pset = load_parameters("an2020-substitute")
    >>> pset.name, pset["mass"], pset.provenance("mass")
    ('an2020-substitute', 300.0, 'published')
    >>> load_parameters(overrides={"mass": 310.0})["mass"]
    310.0
    """
    text = str(name_or_path)
    if Path(text).suffix != ".toml" and text in available_parameter_sets() \
            and not Path(text).exists():
        # package data does not change while the process runs, and a ParameterSet is
        # immutable: a shipped set is read once per process (Monte Carlo workers load
        # it for every run)
        pset = _shipped(text)
    else:
        pset = _load(name_or_path, seen=())
    if overrides:
        pset = pset.with_overrides(overrides)
    return pset


def perturb_parameters(pset: ParameterSet, *,
                       uncertainty: float | Mapping[str, float] = 0.2,
                       seed: int | None = 0, time_varying: bool = False) -> ParameterSet:
    """Draw a perturbed copy of a parameter set (Assumption 1).

    Parameters
    ----------
    pset : ParameterSet
        The nominal set; kept as ``result.nominal``.
    uncertainty : float or mapping of str to float, optional
        Largest relative deviation ``x`` (0.2 = ±20 %).  A float applies to the
        aerodynamic groups ``lift``, ``drag``, ``moment`` (the paper's "up to 20 %
        variations of the aerodynamic coefficients"); a mapping gives ``x`` per group
        (any of ``lift drag moment thrust generalized_force``).
    seed : int, optional
        Seed of ``numpy.random.default_rng``.
    time_varying : bool, optional
        Make the aerodynamic coefficients vary in time (thrust and generalized-force
        coefficients stay constant, as Assumption 1 says).

    Returns
    -------
    ParameterSet

    Examples
    --------
    >>> from ahv_analysis import load_parameters, perturb_parameters
    >>> nominal = load_parameters()
    >>> perturbed = perturb_parameters(nominal, uncertainty=0.2, seed=1)
    >>> perturbed.name, perturbed.nominal is nominal
    ('an2020-substitute~seed1', True)
    >>> all(abs(d) <= 0.2 for d in perturbed.perturbation.values())
    True
    """
    if isinstance(uncertainty, (int, float)) and not isinstance(uncertainty, bool):
        fractions = {g: float(uncertainty) for g in AERO_GROUPS}
    elif isinstance(uncertainty, dict):
        fractions = dict(uncertainty)
    else:
        raise TypeError(f"uncertainty must be a number or a dict of group to number, "
                        f"got {type(uncertainty).__name__}")
    for group, frac in fractions.items():
        if group not in PERTURBABLE_GROUPS:
            raise ParameterError(f"uncertainty group {group!r} is not one of "
                                 f"{', '.join(PERTURBABLE_GROUPS)}")
        if not (isinstance(frac, (int, float)) and 0.0 <= frac < 1.0):
            raise ParameterError(f"uncertainty for group {group!r} is {frac!r}; "
                                 "it must be a fraction in [0, 1)")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
    base = pset.nominal if pset.nominal is not None else pset
    rng = np.random.default_rng(int(seed))
    table = dict(base.coefficients)
    deviation, variation = {}, {}
    for key, coef in base.coefficients.items():
        if coef.group not in PERTURBABLE_GROUPS:
            continue
        u = rng.uniform(-1.0, 1.0, size=4)  # always four draws: seed-stable layout
        x = fractions.get(coef.group, 0.0)
        if time_varying and coef.group in AERO_GROUPS:
            d = 0.5 * x * u[0]
            variation[key] = (0.25 * x * (u[1] + 1.0),
                              0.05 + 0.225 * (u[2] + 1.0),
                              math.pi * (u[3] + 1.0))
        else:
            d = x * u[0]
        deviation[key] = d
        table[key] = dataclasses.replace(coef, value=coef.value * (1.0 + d))
    return ParameterSet(
        name=f"{base.name}~seed{seed}",
        coefficients=types.MappingProxyType(table),
        variation=types.MappingProxyType(variation),
        nominal=base,
        perturbation=types.MappingProxyType(deviation),
    )


@functools.lru_cache(maxsize=None)
def _shipped(name: str) -> ParameterSet:
    """A shipped set, read and validated once per process (see :func:`load_parameters`)."""
    return _load(name, seen=())


def _load(name_or_path: PathLike, *, seen: tuple[str, ...]) -> ParameterSet:
    text_name = str(name_or_path)
    path = Path(text_name)
    if path.suffix == ".toml" or path.exists():
        if path.is_dir():
            raise ParameterError(f"parameter file {text_name!r} is a folder; give a .toml "
                                 "file or the name of a shipped set")
        if not path.is_file():
            raise ParameterError(f"parameter file {text_name!r} does not exist")
        origin = str(path)
        # A cycle is found by the file itself (its resolved path), not by the spelling
        # of ``extends``: a file extending itself through ``../`` is still itself.
        ident = str(path.resolve())
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise ParameterError(f"cannot read parameter file {origin!r}: {exc}") from exc
    else:
        names = available_parameter_sets()
        if text_name not in names:
            raise ParameterError(f"unknown parameter set {text_name!r}; shipped sets: "
                                 f"{', '.join(names)} (or give a .toml file)")
        origin = ident = f"{text_name}.toml (package data)"
        resource = resources.files("ahv_analysis.model") / "data" / f"{text_name}.toml"
        data = tomllib.loads(resource.read_text())
    if ident in seen:
        chain = " -> ".join(Path(k).name for k in seen[seen.index(ident):] + (ident,))
        raise ParameterError(f"parameter file {ident!r} extends itself ({chain})")
    unknown = sorted(set(data) - set(_SECTIONS))
    if unknown:
        raise ParameterError(f"{origin}: unknown section(s) {', '.join(unknown)}; a "
                             f"parameter file has only {', '.join(_SECTIONS)}")
    meta = data.get("meta", {})
    if not isinstance(meta, dict):
        raise ParameterError(f"{origin}: meta = {meta!r} must be a table ([meta])")
    for key, value in meta.items():
        if key not in _META_KEYS:
            raise ParameterError(f"{origin}: unknown key meta.{key}; known: "
                                 f"{', '.join(_META_KEYS)}")
        if not isinstance(value, str):
            raise ParameterError(f"{origin}: meta.{key} = {value!r} must be a string")
    raw = data.get("coefficients")
    if not isinstance(raw, dict):
        raise ParameterError(f"{origin}: no [coefficients.<name>] tables")
    extends = meta.get("extends")
    table = {}
    if extends is not None:
        parent_ref = extends
        if path.suffix == ".toml" and not Path(extends).is_absolute() \
                and (path.parent / extends).exists():
            parent_ref = path.parent / extends
        table = dict(_load(parent_ref, seen=seen + (ident,)).coefficients)
    for key, entry in raw.items():
        table[key] = _parse_entry(key, entry, origin=origin, defaults=table.get(key))
    _validate(table, origin=origin)
    reference = _reference_keys()
    if reference is not None:
        missing = sorted(set(reference) - set(table))
        unknown = sorted(set(table) - set(reference))
        if missing:
            raise ParameterError(f"{origin}: missing coefficient(s) {', '.join(missing)}")
        if unknown:
            raise ParameterError(f"{origin}: unknown coefficient(s) {', '.join(unknown)}")
    return ParameterSet(name=meta.get("name", path.stem if path.suffix else text_name),
                        coefficients=types.MappingProxyType(table))


@functools.cache
def _reference_keys() -> tuple[str, ...]:
    """Keys of the default set, the schema every set must match (read once)."""
    resource = resources.files("ahv_analysis.model") / "data" / f"{DEFAULT_SET}.toml"
    return tuple(tomllib.loads(resource.read_text())["coefficients"])


def _parse_entry(key: str, entry: Any, *, origin: str,
                 defaults: Coefficient | None) -> Coefficient:
    if not isinstance(entry, dict):
        entry = {"value": entry}
    if "value" not in entry:
        raise ParameterError(f"{origin}: coefficient {key!r} has no value")
    unknown = set(entry) - {"value", "unit", "provenance", "source", "group"}
    if unknown:
        raise ParameterError(f"{origin}: coefficient {key!r} has unknown field(s) "
                             f"{', '.join(sorted(unknown))}")
    value = _as_float(entry["value"], key, origin=origin)
    for field in ("unit", "provenance", "source", "group"):
        if field in entry and not isinstance(entry[field], str):
            raise ParameterError(f"{origin}: coefficient {key!r} has {field} = "
                                 f"{entry[field]!r}; it must be a string")
    fallback = defaults or Coefficient(value, "", "assumed", origin, "fixed")
    coef = Coefficient(
        value=value,
        unit=str(entry.get("unit", fallback.unit)),
        provenance=str(entry.get("provenance", "assumed" if defaults else fallback.provenance)),
        source=str(entry.get("source", origin)),
        group=str(entry.get("group", fallback.group)),
    )
    if coef.provenance not in PROVENANCE_TAGS:
        raise ParameterError(f"{origin}: coefficient {key!r} has provenance "
                             f"{coef.provenance!r}; allowed: {', '.join(PROVENANCE_TAGS)}")
    if coef.group not in GROUPS:
        raise ParameterError(f"{origin}: coefficient {key!r} has group {coef.group!r}; "
                             f"allowed: {', '.join(GROUPS)}")
    return coef


def _as_float(value: object, key: str, *, origin: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(f"{origin}: coefficient {key!r} = {value!r} is not a number")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{origin}: coefficient {key!r} = {value!r} is not finite")
    return value


def _validate(table: Mapping[str, Coefficient], *, origin: str) -> None:
    for key in _POSITIVE:
        if key in table and not table[key].value > 0.0:
            raise ParameterError(f"{origin}: coefficient {key!r} = {table[key].value!r} "
                                 "must be > 0")
    for key in _NON_NEGATIVE:
        if key in table and table[key].value < 0.0:
            raise ParameterError(f"{origin}: coefficient {key!r} = {table[key].value!r} "
                                 "must be >= 0")
    for key in _ABOVE_ONE:
        if key in table and not table[key].value > 1.0:
            raise ParameterError(f"{origin}: coefficient {key!r} = {table[key].value!r} "
                                 "must be > 1 (ratio of specific heats)")
    if all(k in table for k in ("Iyy", "psi1", "psi2", "psi1p", "psi2p")):
        coupling = (table["psi1"].value * table["psi1p"].value
                    + table["psi2"].value * table["psi2p"].value)
        if not table["Iyy"].value - coupling > 0.0:
            raise ParameterError(
                f"{origin}: Iyy - (psi1*psi1p + psi2*psi2p) = "
                f"{table['Iyy'].value - coupling!r} must be > 0, or the coupled "
                "pitch/elastic equations (5)-(6) have no solution")
