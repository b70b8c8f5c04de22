"""The rule a scenario field's value must satisfy, and the check of one value against it.

A field is checked against its annotation (type, and finiteness for numbers) by
:func:`check_value`, then against its :class:`Rule` (a range or a set of choices).
The rules themselves sit beside the fields they bound, one table per group of
settings (:mod:`ahv_analysis.controllers.scenario_settings`); the cross-field
conditions are the groups' and the scenario's (:mod:`ahv_analysis.controllers.scenario`).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any

import numpy as np

__all__ = ["ScenarioError", "Rule", "check_value", "DURATION_MAX_S", "N_POINTS_MAX",
           "POSITIVE", "FRACTION", "NON_NEGATIVE", "ALTITUDE", "ANGLE_OF_ATTACK",
           "DURATION"]


class ScenarioError(ValueError):
    """A scenario that is inconsistent or outside what the laws allow."""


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
    choices: tuple[Any, ...] = ()
    text: str = ""

    def holds(self, value: Any) -> bool:
        """Whether ``value`` satisfies the rule.

        Parameters
        ----------
        value : float, int or str
            A value already of the field's type.

        Returns
        -------
        bool
            True when it lies in the range (or among the choices).
        """
        if self.choices:
            return value in self.choices
        if self.low is not None and not (value > self.low if self.open_low
                                         else value >= self.low):
            return False
        return self.high is None or bool(value < self.high if self.open_high
                                         else value <= self.high)

    def describe(self) -> str:
        """The rule in words, as a refusal message says it.

        Returns
        -------
        str
            ``text`` when given, else built from the bounds or the choices.
        """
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


POSITIVE = Rule(low=0.0, open_low=True)
FRACTION = Rule(low=0.0, high=1.0, open_high=True, text="a fraction in [0, 1)")
NON_NEGATIVE = Rule(low=0.0)
ALTITUDE = Rule(low=0.0, high=282152.0, text="an altitude in [0, 282152] ft (the "
                "standard atmosphere's range)")
ANGLE_OF_ATTACK = Rule(low=-30.0, high=30.0, text="an angle of attack in [-30, 30] deg "
                       "(the model's validity)")
DURATION = Rule(low=0.0, high=DURATION_MAX_S, open_low=True,
                text=f"a finite number > 0 and <= {DURATION_MAX_S:g} s")


def check_value(name: str, value: Any, annotation: Any, rule: Rule | None = None) -> Any:
    """``value`` converted to the type ``annotation`` says, or :class:`ScenarioError`.

    Numbers (``float``) accept an integer and must be finite; ``int`` needs an integer
    (not a bool); ``bool`` needs ``True``/``False`` (not ``"false"`` or ``0``);
    ``X | None`` accepts ``None``; other annotations are taken as they are.  The range
    of ``rule`` is not checked here, only its words used in the message.

    Parameters
    ----------
    name : str
        The field's name (for the message).
    value : object
        The value given.
    annotation : type
        The field's annotation (``float``, ``int | None``, ...).
    rule : Rule, optional
        The field's rule (for the message).

    Returns
    -------
    object
        The value as the field's type.

    Raises
    ------
    ScenarioError
        A value not of the field's type, or a number that is not finite.
    """
    options = typing.get_args(annotation) if isinstance(annotation, types.UnionType) \
        else (annotation,)
    if value is None:
        if type(None) in options:
            return None
        raise ScenarioError(f"{name} = None: a value is needed")
    kinds = [k for k in options if k is not type(None)]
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
