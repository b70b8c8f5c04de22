"""The certificate as a record: its fields, their JSON form, and the exact comparison.

A :class:`Certificate` holds what :func:`ahv_analysis.certify.compute.certify` computed
(:mod:`ahv_analysis.certify.compute`); :mod:`ahv_analysis.certify.recheck` re-derives it.
The fields are described in ``docs/guide-certify.md``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, cast

import numpy as np

from ahv_analysis._types import PathLike

__all__ = ["Certificate", "LOOPS"]

LOOPS = ("gamma", "alpha", "Q")

@dataclasses.dataclass(frozen=True)
class Certificate:
    """A JSON-serialisable certificate (see the module docstring).

    Attributes
    ----------
    envelope : dict
        :meth:`Envelope.to_dict` of the assumptions.
    brackets : dict
        ``brackets[loop][quantity]`` = :meth:`Bracket.to_dict` for ``f_max``,
        ``g_min`` (and ``g_max`` for ``alpha``).
    chain : dict
        ``lambda``, ``bound_e_nor`` (both ``{"found", "certified"}``), ``bound_e``
        per loop, ``v_Q_dot_max``, and the velocity loop's ``Theta``,
        ``Theta_Phi_norm``, ``a_V``, ``b_V``, ``L_V0``.
    assumptions : dict
        Conditions of validity and self-consistency checks.
    method : str
    solver : dict
        LP solver name and per-bracket status.
    tolerance : float
    max_boxes : int
    wall_time_s : float
    """

    envelope: dict[str, Any]
    brackets: dict[str, Any]
    chain: dict[str, Any]
    assumptions: dict[str, Any]
    method: str
    solver: dict[str, Any]
    tolerance: float
    max_boxes: int
    wall_time_s: float
    closure: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """Every field of the certificate as a dictionary.

        Returns
        -------
        dict
            Field name to value (see ``docs/guide-certify.md``).
        """
        return dataclasses.asdict(self)

    def to_json(self, path: PathLike | None = None, *, indent: int = 1) -> str:
        """The certificate as JSON text; written to ``path`` when given.

        Parameters
        ----------
        path : str or os.PathLike, optional
            File to write the text to.
        indent : int, optional
            JSON indentation.

        Returns
        -------
        str
            The JSON text.
        """
        text = json.dumps(_jsonable(self.to_dict()), indent=indent)
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Certificate:
        """Build a certificate from :meth:`to_dict` or its JSON.

        Parameters
        ----------
        data : mapping
            Field name to value; ``closure`` may be missing.

        Returns
        -------
        Certificate
            The certificate.

        Raises
        ------
        ValueError
            A field is missing.
        """
        fields = {f.name for f in dataclasses.fields(cls)}
        missing = sorted(fields - set(data) - {"closure"})
        if missing:
            raise ValueError(f"certificate: missing key(s) {', '.join(missing)}")
        return cls(**{k: data[k] for k in fields if k in data})

    @classmethod
    def load(cls, path: PathLike) -> Certificate:
        """Read a certificate written by :meth:`to_json` (errors name the file).

        Parameters
        ----------
        path : str or os.PathLike
            The JSON file.

        Returns
        -------
        Certificate
            The certificate of the file.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"certificate file {str(path)!r} does not exist")
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise ValueError(f"certificate file {str(path)!r} is not readable JSON: "
                             f"{_short(exc)}") from None
        if not isinstance(data, dict):
            raise ValueError(f"certificate file {str(path)!r}: top level must be an object, "
                             f"got {type(data).__name__}")
        try:
            return cls.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"certificate file {str(path)!r}: {_short(exc)}") from None

    def summary(self) -> dict[str, Any]:
        """The keys of ``ahv-analysis certify --json`` (issue 4, item 6), no others.

        ``lambda_gamma``, ``lambda_alpha``, ``lambda_Q``, ``lambda_V`` (certified);
        ``f_max`` and ``g_min`` per loop as ``{"found", "certified"}``; ``bound_e_nor``
        per loop and ``V``; ``assumptions``; ``wall_time_s``.  The command adds
        ``observed_e_nor`` and ``dominates_observed`` when it is given a run.

        Returns
        -------
        dict
            The summary described above, JSON-ready.
        """
        ch = self.chain
        out = {f"lambda_{x}": ch["lambda"][x]["certified"] for x in LOOPS + ("V",)}
        out["f_max"] = {x: _pair(self.brackets[x]["f_max"]) for x in LOOPS}
        out["g_min"] = {x: _pair(self.brackets[x]["g_min"]) for x in LOOPS}
        out["bound_e_nor"] = {x: ch["bound_e_nor"][x]["certified"] for x in LOOPS + ("V",)}
        out["assumptions"] = self.assumptions
        out["wall_time_s"] = self.wall_time_s
        return cast(dict[str, Any], _jsonable(out))

    @property
    def boxes(self) -> int:
        """Boxes evaluated in ball arithmetic over every bracket."""
        return sum(b["boxes"] for loop in self.brackets.values() for b in loop.values())

    @property
    def max_gap(self) -> float:
        """The largest relative gap of the ``f_max`` and ``g_min`` brackets."""
        return cast(float, max(self.brackets[x][q]["gap"] for x in LOOPS
                               for q in ("f_max", "g_min")))


def _first_difference(saved: Any, derived: Any, path: str) -> str | None:
    """Dotted path of the first leaf where ``saved`` differs from ``derived``, or None.

    Numbers are compared exactly: the re-check repeats the same deterministic ball
    computations, so a difference of one unit in the last place is a difference.
    """
    if isinstance(derived, dict):
        if not isinstance(saved, dict):
            return path
        for key in derived:
            diff = _first_difference(saved.get(key, _MISSING), derived[key], f"{path}.{key}")
            if diff:
                return diff
        extra = sorted(set(saved) - set(derived))
        return f"{path}.{extra[0]}" if extra else None
    if isinstance(derived, (list, tuple)):
        if not isinstance(saved, (list, tuple)) or len(saved) != len(derived):
            return path
        for i, (a, b) in enumerate(zip(saved, derived)):
            diff = _first_difference(a, b, f"{path}[{i}]")
            if diff:
                return diff
        return None
    if isinstance(derived, bool) or isinstance(saved, bool):
        return None if saved is derived else path
    if isinstance(derived, (int, float)) and isinstance(saved, (int, float)):
        if math.isnan(derived) and math.isnan(saved):
            return None
        return None if saved == derived else path
    return None if saved == derived else path


_MISSING = object()


def _short(exc: object, limit: int = 300) -> str:
    """The message of ``exc``, cut to ``limit`` characters (no giant error texts)."""
    text = str(exc)
    return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"


def _pair(b: Mapping[str, Any]) -> dict[str, Any]:
    return {"found": b["found"], "certified": b["certified"]}


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else "nan")
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value

