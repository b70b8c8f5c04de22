"""Sympy expressions of the proofs, derived from the one formulation of model and laws.

:func:`~ahv_analysis.symbolic.expressions.derive_expressions` gives ``f_x``, ``g_x``
(eqs. (40), (47), (55)), ``v_Q_dot`` (49) and the velocity loop's ``Psi_V``,
``Psi_Phi``, ``Upsilon_V`` (20)-(26) for a scenario.
"""

from ahv_analysis.symbolic.expressions import BoundExpressions, derive_expressions

__all__ = ["BoundExpressions", "derive_expressions"]
