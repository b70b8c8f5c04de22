"""``ahv-analysis linearize``: linearise at a trim and read the linear model.

The flight-condition flags are those of ``ahv-analysis trim`` (``--velocity``,
``--altitude``, ``--gamma-deg``, ``--alpha-deg`` | ``--delta-c-deg``, ``--params``),
plus ``--method central|symbolic`` and ``--json``; with ``--outside-envelope`` a trim
beyond the validated envelope is linearised, with a warning on stderr.

``--json`` prints exactly the keys ``states inputs outputs A B C D poles modes zeros
rhp_zeros nonminimum_phase`` (:meth:`Linearization.to_dict`): poles and zeros as
``[re, im]`` lists, ``zeros`` and ``rhp_zeros`` dicts keyed ``"delta_e->h"``,
``"delta_e->gamma"``, ``"delta_c->gamma"``, ``"Phi->V"``, and ``nonminimum_phase`` the
list of channels with a right-half-plane zero.
"""

import json

from ahv_analysis.commands.trim import (add_condition_arguments, trim_from_args,
                                        warn_outside_envelope)

# The linearisation (python-control, sympy) is imported by run(): --help stays light.

__all__ = ["add_arguments", "run"]


def add_arguments(parser):
    """Flags of ``ahv-analysis linearize``."""
    add_condition_arguments(parser)
    parser.add_argument("--method", choices=("central", "symbolic"), default="central",
                        help="Jacobian: scaled central difference (default) or exact "
                             "sympy")
    parser.add_argument("--json", action="store_true",
                        help="print the linear model as JSON (stable keys)")


def run(args):
    """Trim, linearise and print poles, modes, zeros and the NMP report."""
    trim, pset = trim_from_args(args)       # a refused input is said before the import
    warn_outside_envelope(trim, "linearize")
    from ahv_analysis.analysis.linearize import linearize_at_trim

    lin = linearize_at_trim(trim, method=args.method)
    if args.json:
        print(json.dumps(lin.to_dict(), indent=2))
        return 0
    summary = trim.to_dict()
    print(f"Linearisation ({lin.method}) at V = {trim.V:g} ft/s, h = {trim.h:g} ft, "
          f"gamma = {summary['gamma_deg']:g} deg, alpha = {summary['alpha_deg']:.4f} deg "
          f"[parameter set {pset.name}]")
    print("Poles:")
    print(f"  {'pole [1/s]':>26s}  {'mode':12s} {'wn [rad/s]':>10s} {'damping':>8s}")
    for mode in lin.modes:
        print(f"  {_complex(mode.pole):>26s}  {mode.name:12s} "
              f"{mode.natural_frequency:10.4f} {mode.damping:8.4f}")
    print("Transmission zeros [1/s]:")
    for name, zs in lin.channels.items():
        text = "undefined (the input has no effect)" if zs.degenerate else \
            ", ".join(_complex(z) for z in zs.zeros) or "none"
        print(f"  {name:15s} {text}")
    mimo = lin.mimo
    print(f"  MIMO {', '.join(mimo.inputs)} -> {', '.join(mimo.outputs)}: "
          + ("degenerate" if mimo.degenerate
             else ", ".join(_complex(z) for z in mimo.zeros) or "none"))
    nmp = lin.nonminimum_phase
    print("Non-minimum phase: " + (", ".join(
        f"{name} (RHP zeros {', '.join(_complex(z) for z in lin.rhp_zeros[name])})"
        for name in nmp) if nmp else "none"))
    return 0


def _complex(value):
    value = complex(value)
    if abs(value.imag) < 1e-12:
        return f"{value.real:.5g}"
    return f"{value.real:.5g} {'+' if value.imag >= 0 else '-'} {abs(value.imag):.5g}j"
