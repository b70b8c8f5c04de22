"""A block in its ops-generic form, and the python-control block built from it.

A :class:`ControllerForm` names a block's signals and holds its one
``evaluate(t, x, u, p, ops)`` function written against :mod:`ahv_analysis.ops`.  The
same function runs in the python-control block (:func:`block_from_form`, with
:data:`~ahv_analysis.ops.NUMERIC`), in sympy for the complexity measures
(:mod:`ahv_analysis.comparison.complexity`) and in the generated fast path
(:mod:`ahv_analysis.simulation.fast`), which reads it from the block's ``form``
attribute: every block of the toolkit carries its form, the plant included, so a
closed loop assembled by ``control.interconnect`` compiles block by block with the
connections ``interconnect`` made.

The name is historical: a form describes any block (a filter, a governor, the plant),
not only a controller; for a block that is not a controller, ``control_outputs`` are
simply its outputs.
"""

import dataclasses
import functools
from typing import TYPE_CHECKING
from collections.abc import Mapping

import numpy as np

from ahv_analysis.ops import NUMERIC

if TYPE_CHECKING:
    import control as ct

__all__ = ["ControllerForm", "block_from_form", "attach_form", "relabel"]


@dataclasses.dataclass(frozen=True)
class ControllerForm:
    """One controller block in its ops-generic form.

    Parameters
    ----------
    name : str
        Block name (``"velocity"``, ``"altitude"``).
    inputs, states, outputs : tuple of str
        Signal names of the block; ``outputs`` are all outputs in block order.
    control_outputs : tuple of str
        The commands among ``outputs`` (``Phi_com``, ``delta_c``, ``delta_e``, and any
        output another block needs to act, e.g. ``thetaphi_psi`` for the governor).
    evaluate : callable
        ``evaluate(t, x, u, p, ops) -> (rates, outputs)`` with ``x``, ``u`` sequences in
        the order of ``states``, ``inputs``, a parameter mapping ``p`` and an ``ops``
        namespace; ``rates`` is a sequence of ``len(states)``, ``outputs`` a mapping
        holding every name of ``outputs``.
    params : mapping
        Parameter values of the block (prefixed names, see
        :mod:`ahv_analysis.controllers.blocks`).
    estimates : tuple of str, optional
        States that are parameter estimates (each is one update law).
    derivatives_needed : tuple of str, optional
        Inputs that are time derivatives of a signal.
    model_knowledge : tuple of str, optional
        Model coefficients or relations the law uses (free text, one per item).
    positive_inputs : tuple of str, optional
        Inputs that are > 0 in any real evaluation (``qbar``, ``V``).  The first,
        unresolved pass of ``control.interconnect`` evaluates every block with all
        inputs zero, and the next passes may still carry zeros for signals not yet
        resolved; the block returns zeros when one of these is not positive instead of
        dividing by zero (such a state is outside the model's domain, where the plant
        itself is not defined).  Nothing else is guarded: a block evaluated with all
        inputs zero computes its law there, as the fast path does, and the values of
        an unresolved pass are discarded once the signals are resolved.
    sample_point : mapping of str to float, optional
        A valid evaluation point (``t`` and every state and input) for timing.
    """

    name: str
    inputs: tuple
    states: tuple
    outputs: tuple
    control_outputs: tuple
    evaluate: object
    params: Mapping
    estimates: tuple = ()
    derivatives_needed: tuple = ()
    model_knowledge: tuple = ()
    positive_inputs: tuple = ()
    sample_point: Mapping | None = None

    def __post_init__(self):
        for label in ("inputs", "states", "outputs", "control_outputs", "estimates",
                      "derivatives_needed", "positive_inputs"):
            value = getattr(self, label)
            if not isinstance(value, tuple) or not all(isinstance(v, str) for v in value):
                raise TypeError(f"ControllerForm {label} = {value!r} must be a tuple of str")
        for label, within, pool in (("control_outputs", "outputs", self.outputs),
                                    ("estimates", "states", self.states),
                                    ("derivatives_needed", "inputs", self.inputs),
                                    ("positive_inputs", "inputs", self.inputs)):
            missing = [v for v in getattr(self, label) if v not in pool]
            if missing:
                raise ValueError(f"ControllerForm {self.name!r}: {label} {missing} are not "
                                 f"among its {within} {pool}")
        if not callable(self.evaluate):
            raise TypeError(f"ControllerForm evaluate = {self.evaluate!r} must be callable")

    def evaluate_numeric(self, t, x, u, p=None):
        """``(rates, outputs)`` in floats; zeros when a positive input is not positive.

        Any other input values, all zeros included, are evaluated as they are, so the
        python-control block gives what the compiled fast path gives at every state
        (an initial error the closed loop starts with is seen by both initial-error
        checks alike).
        """
        p = self.params if p is None else p
        if any(not u[self.inputs.index(k)] > 0.0 for k in self.positive_inputs):
            return (0.0,) * len(self.states), dict.fromkeys(self.outputs, 0.0)
        return self.evaluate(t, x, u, p, NUMERIC)



def block_from_form(form, *, name=None):
    """A python-control block that runs ``form.evaluate`` with numeric ops.

    Parameters
    ----------
    form : ControllerForm
    name : str, optional
        Block name (default ``form.name``).

    Returns
    -------
    control.NonlinearIOSystem
        Inputs, states and outputs named as in ``form``; parameters ``form.params``.
    """
    import control as ct

    if not isinstance(form, ControllerForm):
        raise TypeError(f"form must be a ControllerForm, got {type(form).__name__}")
    names = form.outputs

    def update(t, x, u, p):
        rates, _ = form.evaluate_numeric(t, x, u, p)
        return np.array(rates, dtype=float)

    def output(t, x, u, p):
        _, outs = form.evaluate_numeric(t, x, u, p)
        return np.array([outs[k] for k in names], dtype=float)

    block = ct.nlsys(update if form.states else None, output, inputs=list(form.inputs),
                     outputs=list(names), states=list(form.states) or None,
                     name=form.name if name is None else name, params=dict(form.params))
    return attach_form(block, form)


def attach_form(block: "ct.NonlinearIOSystem", form: ControllerForm) -> "ct.NonlinearIOSystem":
    """``block`` with ``form`` as its ``form`` attribute (what the fast path compiles).

    The form's signals must be the block's, in the block's order.

    Raises
    ------
    ValueError
        The inputs, states or outputs of ``form`` differ from ``block``'s.
    """
    for label, have, want in (("inputs", block.input_labels, form.inputs),
                              ("states", block.state_labels, form.states),
                              ("outputs", block.output_labels, form.outputs)):
        if tuple(have) != tuple(want):
            raise ValueError(f"block {block.name!r}: its {label} {list(have)} differ from "
                             f"its form's {list(want)}")
    block.form = form
    return block


def relabel(block, *, inputs=None, outputs=None):
    """A copy of ``block`` with some input and output signals renamed.

    ``control.interconnect`` joins signals by name, so renaming is how a block is put
    behind another (a controller's ``delta_e`` becomes ``delta_e_cmd``, which an
    actuator reads and turns into the surface position ``delta_e``).  The copy runs
    the same functions; its form (when the block has one) is the same formulation with
    its output mapping renamed, so the fast path compiles it as before.

    Parameters
    ----------
    block : control.NonlinearIOSystem
    inputs, outputs : mapping of str to str, optional
        Old name to new name; every old name must be a signal of ``block``.

    Returns
    -------
    control.NonlinearIOSystem
        Same name, parameters, states and functions as ``block``.

    Raises
    ------
    ValueError
        A name to rename that the block does not have.
    """
    inputs, outputs = dict(inputs or {}), dict(outputs or {})
    for label, mapping, have in (("inputs", inputs, block.input_labels),
                                 ("outputs", outputs, block.output_labels)):
        missing = sorted(set(mapping) - set(have))
        if missing:
            raise ValueError(f"relabel: block {block.name!r} has no {label} {missing}; its "
                             f"{label} are {list(have)}")
    new_inputs = [inputs.get(k, k) for k in block.input_labels]
    new_outputs = [outputs.get(k, k) for k in block.output_labels]
    copy = block.copy(name=block.name)
    copy.update_names(inputs=new_inputs, outputs=new_outputs)
    form = getattr(block, "form", None)
    if form is None:
        return copy

    def rename(names, mapping):
        return tuple(mapping.get(k, k) for k in names)

    evaluate = form.evaluate if not outputs else functools.partial(
        _renamed_evaluate, evaluate=form.evaluate, renames=tuple(sorted(outputs.items())))
    renamed = dataclasses.replace(
        form, inputs=rename(form.inputs, inputs), outputs=rename(form.outputs, outputs),
        control_outputs=rename(form.control_outputs, outputs), evaluate=evaluate,
        derivatives_needed=rename(form.derivatives_needed, inputs),
        positive_inputs=rename(form.positive_inputs, inputs))
    return attach_form(copy, renamed)


def _renamed_evaluate(t, x, u, p, ops=NUMERIC, *, evaluate, renames):
    """``evaluate`` with some of its named outputs renamed (see :func:`relabel`)."""
    rates, named = evaluate(t, x, u, p, ops)
    named = dict(named)
    for old, new in renames:
        named[new] = named.pop(old)
    return rates, named
