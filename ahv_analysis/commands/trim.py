"""``ahv-analysis trim``: trim the vehicle at a flight condition.

Flags (native units, degrees only in ``*-deg`` flags): ``--velocity`` [ft/s],
``--altitude`` [ft], ``--gamma-deg``, one of ``--alpha-deg`` (solve ``Phi, delta_c,
delta_e``) or ``--delta-c-deg`` (solve ``alpha, Phi, delta_e``; default
``delta_c = 0`` when neither is given), ``--params NAME|FILE``, ``--json``,
``--outside-envelope`` (trim beyond the model's validated envelope, with a warning on
stderr; refused without it, see :data:`~ahv_analysis.analysis.trim.VALIDATED_ENVELOPE`).

``--json`` prints exactly the keys of :data:`JSON_KEYS`:
``alpha_deg Phi delta_c_deg delta_e_deg eta1 eta2 Mach qbar Phi_choke residual_norm``.
The helpers :func:`add_condition_arguments` and :func:`trim_from_args` are shared with
``ahv-analysis linearize`` and ``ahv-analysis envelope``.
"""

import json
import math
import sys

from ahv_analysis.analysis.trim import VALIDATED_ENVELOPE, find_trim
from ahv_analysis.model.parameters import DEFAULT_SET, load_parameters

__all__ = ["JSON_KEYS", "add_arguments", "add_condition_arguments", "run",
           "trim_from_args", "trim_rule_from_args", "warn_outside_envelope"]

JSON_KEYS = ("alpha_deg", "Phi", "delta_c_deg", "delta_e_deg", "eta1", "eta2", "Mach",
             "qbar", "Phi_choke", "residual_norm")
DEFAULT_VELOCITY = 6000.0
DEFAULT_ALTITUDE = 80000.0


def add_arguments(parser):
    """Flags of ``ahv-analysis trim``."""
    add_condition_arguments(parser)
    parser.add_argument("--json", action="store_true",
                        help="print the trim as JSON (stable keys)")


def add_condition_arguments(parser, *, point=True):
    """Flags of a flight condition; ``point=False`` leaves out velocity and altitude."""
    group = parser.add_argument_group("flight condition")
    if point:
        group.add_argument("--velocity", type=float, default=DEFAULT_VELOCITY,
                           metavar="FT_S",
                           help=f"velocity [ft/s] (default {DEFAULT_VELOCITY:g})")
        group.add_argument("--altitude", type=float, default=DEFAULT_ALTITUDE,
                           metavar="FT",
                           help=f"altitude [ft] (default {DEFAULT_ALTITUDE:g})")
    group.add_argument("--gamma-deg", type=float, default=0.0, metavar="DEG",
                       help="flight-path angle [deg] (default 0)")
    free = group.add_mutually_exclusive_group()
    free.add_argument("--alpha-deg", type=float, metavar="DEG",
                      help="hold the angle of attack [deg]; solve Phi, delta_c, delta_e")
    free.add_argument("--delta-c-deg", type=float, metavar="DEG",
                      help="hold the canard [deg]; solve alpha, Phi, delta_e "
                           "(default: delta_c = 0 when --alpha-deg is not given)")
    group.add_argument("--params", default=DEFAULT_SET, metavar="NAME|FILE",
                       help=f"parameter set name or TOML file (default {DEFAULT_SET})")
    low_v, high_v, _ = VALIDATED_ENVELOPE["V"]
    low_h, high_h, _ = VALIDATED_ENVELOPE["h"]
    group.add_argument("--outside-envelope", action="store_true",
                       help=f"trim beyond the model's validated envelope ({low_v:g}-"
                            f"{high_v:g} ft/s, {low_h:g}-{high_h:g} ft), flagged; refused "
                            "otherwise")


def trim_rule_from_args(args):
    """``find_trim`` keyword (``alpha`` or ``delta_c`` [rad]) chosen by the flags."""
    if args.alpha_deg is not None:
        return {"alpha": math.radians(args.alpha_deg)}
    return {"delta_c": math.radians(args.delta_c_deg or 0.0)}


def trim_from_args(args):
    """Trim at the condition of the flags; returns ``(TrimResult, ParameterSet)``."""
    pset = load_parameters(args.params)
    trim = find_trim(args.velocity, args.altitude, math.radians(args.gamma_deg),
                     params=pset, outside_envelope=args.outside_envelope,
                     **trim_rule_from_args(args))
    return trim, pset


def warn_outside_envelope(trim, command):
    """The warning on stderr of a trim made beyond the validated envelope (if it was)."""
    if trim.outside_envelope:
        print(f"ahv-analysis {command}: warning: {', '.join(trim.outside_envelope)} beyond "
              "the model's validated envelope (--outside-envelope)", file=sys.stderr)


def run(args):
    """Trim and print the result (human-readable or JSON)."""
    trim, pset = trim_from_args(args)
    summary = trim.to_dict()
    warn_outside_envelope(trim, "trim")
    if args.json:
        print(json.dumps({k: summary[k] for k in JSON_KEYS}, indent=2))
        return 0
    print(f"Trim at V = {trim.V:g} ft/s, h = {trim.h:g} ft, gamma = "
          f"{summary['gamma_deg']:g} deg  [parameter set {pset.name}; solved for "
          f"{', '.join(trim.solved_for)}]")
    print(f"  alpha          {summary['alpha_deg']:10.4f} deg")
    print(f"  Phi            {summary['Phi']:10.4f}     (limits {trim.params['Phi_cool']:g}"
          f" .. Phi_choke {summary['Phi_choke']:.4f})")
    print(f"  delta_c        {summary['delta_c_deg']:10.4f} deg")
    print(f"  delta_e        {summary['delta_e_deg']:10.4f} deg")
    print(f"  eta1, eta2     {summary['eta1']:10.4f} {summary['eta2']:10.4f}")
    print(f"  Mach           {summary['Mach']:10.4f}")
    print(f"  qbar           {summary['qbar']:10.2f} lbf/ft^2")
    print(f"  residual norm  {summary['residual_norm']:10.2e}")
    return 0
