"""Search off Remark 5 (``rho_V1 >> kappa_V1``) for a setting that reproduces the paper.

Remark 5 asks for ``rho_V1`` much smaller than ``kappa_V1``; under that rule the estimate
``Theta_hat`` follows its steady value within a tenth of a second and the robust term of
(29) acts as one proportional gain, which sets both the time to precision and the final
``|e_V|`` (the ``paper-calibrated`` preset's trade-off).  Off the rule the estimate
adapts slowly.  This study grids ``e_V0``, ``choke_scale``, ``kappa_V1`` and ``rho_V1``
on the consistent start of the seed-2020 draw (fast path), keeps the settings that hold
every bound, complete the mission and keep both surfaces within 30 deg, and prints them
by the preset objective (:func:`ahv_analysis.simulation.calibration.objective_terms`);
a setting with all three reported numbers within 20 % is the ``paper-slow-adaptation``
candidate::

    python studies/slow_adaptation_search.py            # about 2 minutes on 2 cores
    python studies/slow_adaptation_search.py --write    # write the preset file
"""

import argparse
import itertools
import json

from ahv_analysis.controllers.scenario import paper_scenario
from ahv_analysis.simulation.calibration import objective_terms
from ahv_analysis.simulation.sensitivity import headline_numbers

GRID = {
    "e_V0": (-45.0, -40.0, -30.0),
    "choke_scale": (1.15, 1.2, 1.25),
    "kappa_V1": (0.5, 5.0, 20.0),
    "rho_V1": (50.0, 500.0, 5000.0),
}


def within_20(summary):
    t, f, s = (summary.get(k) for k in ("t_precision_V_s", "final_abs_eV_ftps",
                                         "fer_saturation_end_s"))
    return (t is not None and abs(t - 0.71) <= 0.2 * 0.71
            and f is not None and f < 0.15 * 1.2
            and s is not None and abs(s - 113.0) <= 0.2 * 113.0)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--write", action="store_true",
                        help="write the package's paper-slow-adaptation preset file "
                             "(the setting of calibration.SLOW_ADAPTATION)")
    args = parser.parse_args(argv)
    if args.write:
        from ahv_analysis.simulation.calibration import (
            SLOW_ADAPTATION_TEXT, evaluate_draws, preset_path, slow_adaptation_fit,
            write_preset)

        fit = slow_adaptation_fit()
        draws = evaluate_draws(paper_scenario(**fit["scenario_changes"]))
        path = write_preset(fit, draws, preset_path("paper-slow-adaptation"),
                            description=SLOW_ADAPTATION_TEXT)
        print(f"wrote {path}")
        return
    base = paper_scenario()
    rows = []
    for values in itertools.product(*GRID.values()):
        changes = dict(zip(GRID, values))
        summary = headline_numbers(base.replace(**changes))
        terms = objective_terms(summary)
        rows.append({**changes, "J": terms["J"], "within_20pct": within_20(summary),
                     **{k: summary.get(k) for k in (
                         "t_precision_V_s", "final_abs_eV_ftps", "fer_saturation_end_s",
                         "max_abs_delta_e_deg", "all_bounds_held", "mission_completed")}})
    rows.sort(key=lambda r: r["J"])
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        for r in rows[:15]:
            print(r)
        print(f"{sum(r['within_20pct'] and r['J'] < 100 for r in rows)} of {len(rows)} "
              "settings bring all three numbers within 20 % with every bound held")


if __name__ == "__main__":
    main()
