"""``ahv-analysis certify``: certified ``|f|max``, ``|g|min`` and the lambda chain.

JSON output (``--json``), stable keys (issue 4, item 6; nothing else):

``lambda_gamma``, ``lambda_alpha``, ``lambda_Q``, ``lambda_V``
    Certified lambdas of (44), (52), (59), (33).
``f_max``, ``g_min``
    Per loop (``gamma``, ``alpha``, ``Q``): ``{"found": x, "certified": y}``.
``bound_e_nor``
    Per loop (and ``V``): the guaranteed ``max |e_x_nor| = 2 arctan(lambda_x) / pi``.
``observed_e_nor``, ``dominates_observed`` (only with ``--from-run``)
    ``max |e_x_nor|`` of the run (or of every run of a Monte Carlo study), and whether
    the certified bound is at or above it.
``assumptions``
    Conditions of validity and self-consistency checks; with ``--from-run`` also
    ``run``: ``{"respected": bool, "broken": [...], "ratio": {...}, "first_exit":
    {...}, "choked": {...}}`` (which envelope assumptions the run broke, earliest
    first, bound / observed per loop, the earliest leaving of the hypothesis:
    ``time_s``, ``box``, ``value``, ``limit``, located on the run's trajectory, and
    whether and from when the FER saturated, ``saturated`` and ``first_s``:
    informational, the governor (14) keeps (33) through it); of a Monte Carlo study
    also ``fraction_hypothesis_held`` (runs that stayed inside at every time, as their
    workers checked them), ``fraction_boxes_held`` (the same fraction; it excluded the
    FER condition when there was one), ``fraction_choked``, ``runs_checked``,
    ``fraction_held_by_condition``, ``first_exit_boxes`` and
    ``hypothesis_matches_certificate``.
``wall_time_s``
    Wall time of the command [s].

With ``--close`` (issue 15) the envelope is iterated to the one the bounds imply
(:mod:`ahv_analysis.certify.closure`); ``--json`` then prints the keys above (of the
last iteration's certificate) and adds ``closed`` (bool), ``invariant_envelope`` (the
envelope in file units when closed, else ``null``), ``broken_by`` (``quantity``,
``term``, ``iteration``, ``box``, ``limit``, ``also``; ``null`` when closed),
``stated`` and ``conditional`` (what the closure does not imply, and the implied
boxes that rest on a stated condition), ``iterations`` (their count) and
``surface_bound_deg`` (per surface: ``ratio``, the certified ``sup |f/g|`` bound of
(43) at one point, beside ``quotient``, the chain's ``k lambda``; see
``docs/certificate-tube.md``).

With ``--close --tube`` (issue 24) the flight is cut into time slices, each closed on
its own (:mod:`ahv_analysis.certify.tube`): ``--json`` prints ``slices`` (per slice
``t0``, ``t1``, ``closed``, ``broken_by``, ``closed_loops``, ``canard_within_limit``,
``delta_c_implied_deg``, ``hands_off``, ``wall_time_s``), ``closed_loops_all``,
``canard_closes``, ``uncertainty`` (the lift, drag and moment fractions certified),
``windows_source`` (where the stated ``delta_e``, ``Phi``, ``V_adj`` windows come
from: ``kind`` ``stored``, ``flights`` with ``runs``, ``seeds``, ``margin``, or
``file``), ``windows_check`` (``runs``, ``held``, ``fraction_held``,
``envelope_held``, ``fraction_envelope_held`` of the other flights, or ``null``) and
``wall_time_s``; ``--out DIR`` writes ``tube.json`` (also ``windows``, the rows, and
the check's ``exits``) and one certificate per slice (``slice-<k>.json``).
``--windows-from N`` states the windows from N flights of the envelope's own box,
``--uncertainty PCT`` sets that box (``docs/certificate-tube.md``, "Windows from
flights").

Exit status: 0 certified (and, with ``--from-run``, every bound dominates the run);
1 a bound does not dominate what the run observed; 2 refused input (a bad envelope,
option, run folder or certificate file, named in the message, before any work);
3 (``RECHECK_FAILED``) ``--recheck`` found a certificate whose saved numbers, flags or
witnesses it does not reproduce (the first differing field is named).

Everything else (witnesses, boxes, gaps, split trees, ``|v_Q_dot|`` bound, implied
``|e_x|`` bounds, the velocity loop's ``Theta``, ``a_V``, ``b_V``) is in the full
certificate that ``--out FILE`` writes.
"""

import json
import math
import os
import time
from pathlib import Path

from ahv_analysis.commands import status
from ahv_analysis.commands.flags import add_engine_argument
from ahv_analysis.outputs import add_force_argument, atomic_savefig, owned_file

__all__ = ["add_arguments", "run", "NOT_DOMINATED", "RECHECK_FAILED"]

# the command's own statuses, from the one rule of commands/status.py
NOT_DOMINATED = status.NOT_DOMINATED
RECHECK_FAILED = status.RECHECK_FAILED

_CERTIFICATE_KEYS = ("envelope", "brackets", "chain", "assumptions", "method")
# the coefficient groups --uncertainty sets (the paper's draw: aerodynamics only)
_AERO_GROUPS = ("lift", "drag", "moment")


def add_arguments(parser):
    parser.add_argument("--envelope", metavar="FILE",
                        help="envelope TOML/JSON file (default: the paper's scenario)")
    parser.add_argument("--from-run", metavar="DIR",
                        help="a `reproduce` output folder to hold the bounds against")
    parser.add_argument("--tolerance", type=float, default=0.01,
                        help="relative gap at which refinement stops (default 0.01)")
    parser.add_argument("--max-boxes", type=int, default=20000, metavar="N",
                        help="ball evaluations per bracket at most (default 20000)")
    parser.add_argument("--bounding", choices=("interval", "relaxation", "both"),
                        default="interval",
                        help="bounding function of the branch-and-bound: arb intervals "
                             "(default), the verified cvxpy LP relaxation, or the smaller")
    parser.add_argument("--out", metavar="FILE",
                        help="write the full certificate (JSON) to FILE (atomically; a "
                             "previous certificate there is replaced)")
    add_force_argument(parser, what="file")
    parser.add_argument("--recheck", metavar="FILE",
                        help="re-check a saved certificate instead of computing one "
                             f"(exit {RECHECK_FAILED} when it does not re-check)")
    parser.add_argument("--close", action="store_true",
                        help="iterate the envelope to the boxes the bounds imply (fixed "
                             "point); report closed / broken_by")
    parser.add_argument("--search", action="store_true",
                        help="with --close: search k_alpha, the performance functions' "
                             "scale and the uncertainty level for settings that close; "
                             "--out FILE gets the search (JSON) and FILE's .png figure")
    parser.add_argument("--tube", action="store_true",
                        help="with --close: close time slices of the flight one by one "
                             "(envelopes from the command filters' range over each slice "
                             "and the governors); --out DIR gets tube.json and one "
                             "certificate per slice")
    parser.add_argument("--uncertainty", type=float, default=None, metavar="PCT",
                        help="set the envelope's lift, drag and moment groups to +-PCT "
                             "percent (default: the envelope's own)")
    parser.add_argument("--windows-from", type=int, default=0, metavar="N",
                        help="with --tube: state the delta_e, Phi and V_adj windows from N "
                             "flights of the envelope's coefficient box (seeds 1..N, fast "
                             "path) widened by --windows-margin (default 0: the stored "
                             "windows, made at +-20 %%)")
    parser.add_argument("--windows", metavar="FILE",
                        help="with --tube: the stated windows from FILE (the `windows` "
                             "rows of a previous tube.json)")
    parser.add_argument("--windows-margin", type=float, default=0.2, metavar="F",
                        help="with --windows-from: relative widening of each window on "
                             "each side (default 0.2)")
    parser.add_argument("--windows-check", type=int, default=None, metavar="M",
                        help="with --tube: fly M other draws (seeds 1001..1000+M) and "
                             "report how many stay inside the windows and the envelope "
                             "(default 50 with --windows-from, else 0)")
    parser.add_argument("--fly-runs", type=int, default=4, metavar="N",
                        help="with --search: Monte Carlo runs (fast path) of the best "
                             "setting at the largest uncertainty level, held against its "
                             "certified bounds (default 4; 0: none)")
    add_engine_argument(parser, default="fast", what="with --search: simulator of the "
                        "--fly-runs")
    parser.add_argument("--surface-limit-deg", type=float, default=30.0, metavar="DEG",
                        help="with --close: the surfaces' limit (default 30)")
    parser.add_argument("--max-iterations", type=int, default=8, metavar="N",
                        help="with --close: fixed-point iterations at most (default 8)")
    parser.add_argument("--json", action="store_true", help="print the JSON summary")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args):
    from ahv_analysis.certify.compute import certify
    from ahv_analysis.certify.flight_check import compare_with_run, validate_run_source
    from ahv_analysis.certify.hypothesis import default_envelope, load_envelope
    from ahv_analysis.certify.recheck import recheck_certificate

    start = time.perf_counter()
    if args.recheck:
        given = [f for f, v in (("--uncertainty", args.uncertainty is not None),
                                ("--envelope", args.envelope), ("--close", args.close))
                 if v]
        if given:
            raise ValueError(f"--recheck does not combine with {given[0]}: a certificate "
                             "is re-checked on the envelope and settings it holds")
        result = recheck_certificate(args.recheck)
        if args.json:
            print(json.dumps({"ok": result.ok, "first_difference": result.first_difference,
                              "checks": result.checks}, indent=2))
        else:
            for name, check in result.checks.items():
                print(f"{'ok  ' if check['ok'] else 'FAIL'} {name:14s} {check['detail']}")
            if result.first_difference:
                print(f"first field that differs: {result.first_difference}")
        return status.OK if result.ok else status.RECHECK_FAILED
    if not 0.0 < args.tolerance < 1.0:
        raise ValueError(f"--tolerance {args.tolerance!r}: must be in (0, 1)")
    if args.max_boxes < 1:
        raise ValueError(f"--max-boxes {args.max_boxes!r}: must be a positive integer")
    if args.from_run:
        # read and check the run before any certificate work
        validate_run_source(args.from_run)
    if args.close:
        if not 0.0 < args.surface_limit_deg < 90.0:
            raise ValueError(f"--surface-limit-deg {args.surface_limit_deg!r}: must be in "
                             "(0, 90)")
        if args.max_iterations < 1:
            raise ValueError(f"--max-iterations {args.max_iterations!r}: must be >= 1")
    if args.search:
        if not args.close:
            raise ValueError("--search needs --close")
        if not args.out:
            raise ValueError("--search needs --out FILE (the search and its figure)")
        if args.fly_runs < 0:
            raise ValueError(f"--fly-runs {args.fly_runs!r}: must be >= 0")
        if args.from_run or args.recheck:
            raise ValueError("--search does not combine with --from-run or --recheck")
    if args.tube:
        if not args.close:
            raise ValueError("--tube needs --close")
        if args.search or args.from_run:
            raise ValueError("--tube does not combine with --search or --from-run")
    windows = _windows_arguments(args)
    if args.uncertainty is not None and not (math.isfinite(args.uncertainty)
                                             and 0.0 <= args.uncertainty < 100.0):
        raise ValueError(f"--uncertainty {args.uncertainty!r}: must be a percentage in "
                         "[0, 100)")
    envelope = load_envelope(args.envelope) if args.envelope else default_envelope()
    if args.uncertainty is not None:
        envelope = envelope.replace(uncertainty={g: args.uncertainty / 100.0
                                                 for g in _AERO_GROUPS})
    if args.tube:
        return _tube(args, envelope, start, windows)
    if args.search:
        return _search(args, envelope, start)

    def compute():
        if args.close:
            from ahv_analysis.certify.closure import close

            return close(envelope, surface_limit_deg=args.surface_limit_deg,
                         max_iterations=args.max_iterations, tolerance=args.tolerance,
                         max_boxes=args.max_boxes, progress=not args.no_progress,
                         bounding=args.bounding)
        return certify(envelope, tolerance=args.tolerance, max_boxes=args.max_boxes,
                       progress=not args.no_progress, bounding=args.bounding)

    if args.out:
        # --out is checked, locked and written atomically; the lock is held while the
        # certificate is computed, so a second writer is refused before its work.
        with owned_file(args.out, "certify", force=args.force,
                        owned=_is_certificate) as staging:
            cert = compute()
            cert.to_json(staging)
    else:
        cert = compute()
    summary = cert.summary()
    code = status.OK
    if args.from_run:
        comparison = compare_with_run(cert, args.from_run)
        summary["observed_e_nor"] = comparison["observed_e_nor"]
        summary["dominates_observed"] = comparison["dominates_observed"]
        summary["assumptions"]["run"] = {"respected": comparison["assumptions_respected"],
                                         "broken": comparison["broken"],
                                         "ratio": comparison["ratio"],
                                         "first_exit": comparison.get("first_exit"),
                                         "choked": comparison.get("choked")}
        if "fraction_hypothesis_held" in comparison:
            summary["assumptions"]["run"].update(
                {k: comparison.get(k) for k in (
                    "fraction_hypothesis_held", "fraction_boxes_held", "fraction_choked",
                    "runs_checked",
                    "fraction_held_by_condition",
                    "first_exit_boxes", "hypothesis_matches_certificate")})
        if not all(comparison["dominates_observed"].values()):
            code = status.NOT_DOMINATED
    if args.close:
        closure = cert.closure
        summary.update({key: closure[key] for key in ("closed", "invariant_envelope",
                                                      "broken_by", "stated", "conditional")})
        summary["iterations"] = len(closure["iterations"])
        summary["surface_bound_deg"] = {
            name: {"ratio": r["surface_bound_deg"], "quotient": r["quotient_bound_deg"]}
            for name, r in (closure.get("surface_ratio") or {}).items()}
    summary["wall_time_s"] = time.perf_counter() - start
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_human(summary, cert, args.out)
    return code


def _is_search(path):
    """True when ``path`` is an earlier ``--close --search`` output."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and all(k in data for k in ("settings", "best", "grid"))


def _check_figure(out, figure, *, force):
    """The search's figure beside ``--out``: replaced only if that search wrote it.

    Checked before the search (the rule of :mod:`ahv_analysis.outputs`): a file there
    that the search at ``--out`` does not name as its figure needs ``--force``.
    """
    if force or not os.path.lexists(figure):
        return
    try:
        named = json.loads(Path(out).read_text()).get("figure") if _is_search(out) else None
    except (OSError, ValueError, AttributeError):
        named = None
    if figure.is_symlink() or named is None or \
            os.path.abspath(named) != os.path.abspath(figure):
        raise ValueError(f"--out {str(out)!r}: its figure {str(figure)!r} exists and is "
                         "not the figure of a search written there; pass --force to "
                         "replace it")


def _is_certificate(path):
    """True when ``path`` is a certificate (so that ``--out`` may replace it)."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and all(k in data for k in _CERTIFICATE_KEYS)


def _windows_arguments(args):
    """Check the --windows* flags before any work; the rows of ``--windows FILE``."""
    from ahv_analysis.certify.tube_windows import windows_from_json

    used = [f for f, v in (("--windows-from", args.windows_from), ("--windows", args.windows),
                           ("--windows-check", args.windows_check)) if v]
    if used and not args.tube:
        raise ValueError(f"{used[0]} needs --close --tube")
    if args.windows_from < 0 or args.windows_from > 1000:
        raise ValueError(f"--windows-from {args.windows_from!r}: must be in [0, 1000] (the "
                         "check flies seeds from 1001)")
    if args.windows_from and args.windows:
        raise ValueError("--windows-from and --windows exclude each other")
    if not (math.isfinite(args.windows_margin) and args.windows_margin >= 0.0):
        raise ValueError(f"--windows-margin {args.windows_margin!r}: must be a finite "
                         "number >= 0")
    if args.windows_check is not None and args.windows_check < 0:
        raise ValueError(f"--windows-check {args.windows_check!r}: must be >= 0")
    if not args.windows:
        return None
    path = Path(args.windows)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"--windows {args.windows!r}: not a readable JSON file ({exc})") \
            from exc
    if isinstance(data, dict) and "windows" in data:
        data = data["windows"]
    return windows_from_json(data, origin=f"--windows {args.windows!r}")


def _aero_fractions(envelope):
    """The envelope's lift, drag and moment fractions (what ``--uncertainty`` sets)."""
    return {g: float(envelope.uncertainty.get(g, 0.0)) for g in _AERO_GROUPS}


def _tube_windows(args, envelope, windows):
    """The stated windows, their source and their check on other flights."""
    from ahv_analysis.certify.tube import STATED_WINDOWS
    from ahv_analysis.certify.tube_windows import (
        fly_windows,
        windows_from_flights,
        windows_held,
        windows_to_json,
    )
    from ahv_analysis.progress import progress_bar

    uncertainty = _aero_fractions(envelope)

    def flights(seeds, desc, trace):
        with progress_bar(total=len(seeds), desc=desc, unit="run",
                          enabled=not args.no_progress) as bar:
            return fly_windows(envelope, seeds, trace=trace,
                               progress=lambda done, total: bar.update(1))

    if args.windows_from:
        seeds = list(range(1, args.windows_from + 1))
        rows = windows_from_flights(flights(seeds, "flights for the windows", False),
                                    margin=args.windows_margin)
        source = {"kind": "flights", "runs": len(seeds), "seeds": [seeds[0], seeds[-1]],
                  "margin": args.windows_margin, "uncertainty": uncertainty,
                  "engine": "fast"}
    elif windows is not None:
        rows = windows
        source = {"kind": "file", "file": str(args.windows)}
    else:
        rows = STATED_WINDOWS
        source = {"kind": "stored", "uncertainty": {"lift": 0.2, "drag": 0.2,
                                                    "moment": 0.2}}
    count = args.windows_check if args.windows_check is not None else \
        (50 if args.windows_from else 0)
    check = None
    if count:
        seeds = list(range(1001, 1001 + count))
        seen = flights(seeds, "flights checking the windows", True)
        held = windows_held(rows, seen)
        env_held = sum(f["envelope"]["respected"] for f in seen)
        check = {"runs": count, "seeds": [seeds[0], seeds[-1]], "held": held["held"],
                 "fraction_held": held["fraction_held"],
                 "exits": [{"seed": f["seed"], **r["first_exit"]}
                           for f, r in zip(seen, held["runs"]) if not r["held"]],
                 "envelope_held": env_held, "fraction_envelope_held": env_held / count,
                 "envelope_exits": [{"seed": f["seed"], **f["envelope"]["first_exit"]}
                                    for f in seen if not f["envelope"]["respected"]]}
    return rows, {"windows": windows_to_json(rows), "windows_source": source,
                  "windows_check": check}


def _tube(args, envelope, start, windows=None):
    """``--close --tube``: :func:`ahv_analysis.certify.tube.tube`, per slice verdicts.

    ``--out DIR`` (a folder, written atomically) gets ``tube.json`` (the summary below
    with every slice's attempts, envelope and surface ratios) and ``slice-<k>.json``,
    each slice's certificate (``--recheck`` replays it).  ``--json`` prints
    ``slices`` (per slice ``t0``, ``t1``, ``closed``, ``broken_by``, ``closed_loops``,
    ``canard_within_limit``, ``delta_c_implied_deg``, ``hands_off``, ``wall_time_s``),
    ``closed_loops_all``, ``canard_closes`` and ``wall_time_s``.
    """
    from ahv_analysis.certify.certificate import _jsonable
    from ahv_analysis.certify.tube import tube
    from ahv_analysis.outputs import owned_output

    def compute():
        rows, about = _tube_windows(args, envelope, windows)
        result = tube(envelope, tolerance=args.tolerance, max_boxes=args.max_boxes,
                      max_iterations=args.max_iterations,
                      surface_limit_deg=args.surface_limit_deg, bounding=args.bounding,
                      progress=not args.no_progress, windows=rows)
        return {**result, **about}

    keys = ("t0", "t1", "closed", "broken_by", "closed_loops", "canard_within_limit",
            "delta_c_implied_deg", "hands_off", "wall_time_s")
    if args.out:
        with owned_output(args.out, "certify", force=args.force) as staging:
            result = compute()
            for index, cert in result["certificates"].items():
                cert.to_json(staging / f"slice-{index}.json")
            result["wall_time_s"] = time.perf_counter() - start
            body = {k: v for k, v in result.items() if k != "certificates"}
            (staging / "tube.json").write_text(json.dumps(_jsonable(body), indent=1))
    else:
        result = compute()
        result["wall_time_s"] = time.perf_counter() - start
    summary = {"slices": [{k: s[k] for k in keys} for s in result["slices"]],
               "closed_loops_all": result["closed_loops_all"],
               "canard_closes": result["canard_closes"],
               "uncertainty": _aero_fractions(envelope),
               "windows_source": result["windows_source"],
               "windows_check": None if result["windows_check"] is None else {
                   k: result["windows_check"][k] for k in (
                       "runs", "held", "fraction_held", "envelope_held",
                       "fraction_envelope_held")},
               "wall_time_s": result["wall_time_s"]}
    if args.json:
        print(json.dumps(_jsonable(summary), indent=2))
    else:
        for s in summary["slices"]:
            b = s["broken_by"]
            print(f"[{s['t0']:g}, {s['t1']:g}] s: "
                  + ("closed" if s["closed"] else f"broken by {b['quantity']}")
                  + f"; loops that close: {', '.join(s['closed_loops']) or 'none'}; "
                  f"delta_c implied +-{max(map(abs, s['delta_c_implied_deg'] or [0])):.1f} deg")
        check = summary["windows_check"]
        if check is not None:
            print(f"windows ({result['windows_source']['kind']}) held by {check['held']} of "
                  f"{check['runs']} other flights, the envelope by {check['envelope_held']}")
        print(f"closed in every slice: {', '.join(summary['closed_loops_all']) or 'none'}; "
              f"canard within its limit everywhere: {summary['canard_closes']}; "
              f"{summary['wall_time_s']:.0f} s")
    return status.OK


def _search(args, envelope, start):
    import tempfile

    from ahv_analysis.certify.certificate import _jsonable
    from ahv_analysis.certify.search import closure_search, fly_settings, plot_closure

    out = Path(args.out)
    figure = out.with_suffix(".png")
    with owned_file(out, "certify", force=args.force, owned=_is_search) as staging:
        _check_figure(out, figure, force=args.force)
        result = closure_search(envelope, surface_limit_deg=args.surface_limit_deg,
                                max_iterations=args.max_iterations,
                                tolerance=args.tolerance, max_boxes=args.max_boxes,
                                progress=not args.no_progress)
        result.pop("_best_certificate")
        flown = result.pop("_flown_certificate")
        if args.fly_runs and result["flown"]["uncertainty"] > 0.0:
            with tempfile.TemporaryDirectory() as tmp:
                fly = fly_settings(flown, Path(tmp) / "study", runs=args.fly_runs,
                                   engine=args.engine)
            result["fly"] = {k: fly[k] for k in ("observed_e_nor", "bound_e_nor",
                                                 "dominates_observed",
                                                 "assumptions_respected", "broken", "runs")}
        result["figure"] = str(figure)
        result["wall_time_s"] = time.perf_counter() - start
        staging.write_text(json.dumps(_jsonable(result), indent=1))
        atomic_savefig(plot_closure(result), figure, dpi=120, format="png")
    if args.json:
        keys = ("closed_any", "best", "by_uncertainty", "invariant_envelope", "figure",
                "flown", "fly")
        print(json.dumps(_jsonable({k: result[k] for k in keys if k in result}), indent=2))
    else:
        best = result["best"]
        print(f"{len(result['settings'])} settings: "
              + ("closure found" if result["closed_any"] else "none closes")
              + f"; best k_alpha {best['k_alpha']:g}, beta x{best['beta_scale']:g}, "
              f"uncertainty {best['uncertainty']:g}: surfaces <= "
              f"{best['surface_bound_deg']:.4g} deg (limit {args.surface_limit_deg:g})")
        if "fly" in result:
            fl = result["flown"]
            print(f"flown (k_alpha {fl['k_alpha']:g}, beta x{fl['beta_scale']:g}, uncertainty "
                  f"{fl['uncertainty']:g}, {result['fly']['runs']} runs): " + ", ".join(
                f"{k} observed {v:.3g} <= bound {result['fly']['bound_e_nor'][k]:.3g}: "
                f"{result['fly']['dominates_observed'][k]}"
                for k, v in result["fly"]["observed_e_nor"].items()))
        print(f"search written to {out}, figure {figure}")
    return status.OK


def _print_human(summary, cert, out):
    print(f"{'loop':6s} {'|f|max found':>14s} {'certified':>12s} {'|g|min found':>14s} "
          f"{'certified':>12s} {'lambda':>10s} {'|e_nor| <=':>10s}")
    for loop in ("gamma", "alpha", "Q"):
        f, g = summary["f_max"][loop], summary["g_min"][loop]
        print(f"{loop:6s} {f['found']:14.6g} {f['certified']:12.6g} {g['found']:14.6g} "
              f"{g['certified']:12.6g} {summary[f'lambda_{loop}']:10.4g} "
              f"{summary['bound_e_nor'][loop]:10.6f}")
    print(f"{'V':6s} {'':14s} {'':12s} {'':14s} {'':12s} {summary['lambda_V']:10.4g} "
          f"{summary['bound_e_nor']['V']:10.6f}")
    if "observed_e_nor" in summary:
        print("observed max |e_nor| (run):  " + ", ".join(
            f"{k} {v:.4g} ({'dominated' if summary['dominates_observed'][k] else 'NOT dominated'})"
            for k, v in summary["observed_e_nor"].items()))
        run_ok = summary["assumptions"]["run"]
        print(f"run inside the envelope: {run_ok['respected']}"
              + (f" (broken: {', '.join(run_ok['broken'])})" if run_ok["broken"] else ""))
        if run_ok.get("first_exit"):
            e = run_ok["first_exit"]
            print(f"first exit: {e['box']} at t = {e['time_s']:.6g} s ({e['value']:.6g} "
                  f"against {e['limit']:.6g})")
        if run_ok.get("fraction_hypothesis_held") is not None:
            print(f"hypothesis held in {run_ok['fraction_hypothesis_held']:.1%} of "
                  f"{run_ok['runs_checked']} runs (FER saturated in "
                  f"{run_ok['fraction_choked']:.1%}, informational)")
        elif (run_ok.get("choked") or {}).get("saturated"):
            print(f"FER saturated from t = {run_ok['choked']['first_s']:.6g} s "
                  "(informational: the governor (14) keeps the velocity bound)")
    if "closed" in summary:
        if summary["closed"]:
            print(f"closed after {summary['iterations']} iteration(s): the envelope is "
                  "invariant" + (f" (conditional on: {'; '.join(summary['conditional'])})"
                                 if summary["conditional"] else ""))
        else:
            b = summary["broken_by"]
            print(f"not closed: {b['quantity']} broke the closure at iteration "
                  f"{b['iteration']} through {b['term']}"
                  + (f" (implied box {b['box']}, limit {b['limit']})" if b["box"] else ""))
    print(f"{cert.boxes} boxes, largest gap {cert.max_gap:.2%}, {summary['wall_time_s']:.2f} s"
          + (f"; certificate written to {out}" if out else ""))
