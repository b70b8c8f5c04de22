"""Study: the adaptive constants of the velocity loop against Remark 5 (fast path).

Remark 5 of An et al. (2020) asks for small ``eps``, ``kappa_V1``, ``kappa_V2`` (a
small ``b_V`` in (33)) and for ``rho_V1``, ``rho_V2`` much smaller than ``kappa_V1``,
``kappa_V2`` with a large ``k_V`` (a large ``a_V = min{2 k_V, kappa_V1/rho_V1,
kappa_V2/rho_V2}``).  The rule the scenario's defaults follow is

    rho_Vi = kappa_Vi / (2 k_V)        (i = 1, 2)

so that neither leakage limits ``a_V`` (``a_V = 2 k_V``) and every ``rho`` is
``2 k_V = 10`` times smaller than its ``kappa``; ``kappa_V1`` and ``eps`` are then
chosen from the runs below (final ``|e_V|`` and peak FER command), ``kappa_V2`` is
kept at 0.5.

Rows (all on the seed-2020 draw with the thrust coefficients also drawn within
+-20 %, so that ``Theta_Phi_hat`` has a truth different from its start):

* ``kappa_V1`` swept with the rule, ``kappa_V2 = 0.5``, ``eps = 0.1``;
* ``kappa_V2`` swept with the rule, and the same ``kappa_V2`` with the slow update
  ``rho_V2 = 50`` (which breaks the rule);
* ``eps`` swept;
* the former defaults (``rho_V1 = 1``, ``kappa_V1 = 200``, ``rho_V2 = 50``,
  ``kappa_V2 = 0.5``), which break the rule for ``i = 2``.

Writes ``runs.csv`` (one row per run: the constants, ``a_V``, final ``|e_V|``, peak
``Phi_com``, the end values of ``Theta_hat`` and of ``Theta_Phi_hat`` over its truth),
``final_eV.png`` (final ``|e_V|`` and peak FER command against the constants) and
``estimates.png`` (``Theta_hat`` and ``Theta_Phi_hat`` / truth against time)::

    python studies/velocity_adaptation.py --out out/velocity_adaptation
    python studies/velocity_adaptation.py --out out/velocity_adaptation --quick
"""

import argparse
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ahv_analysis.controllers.scenario import paper_scenario, parameter_sets  # noqa: E402
from ahv_analysis.outputs import OutputError, add_force_argument, owned_output  # noqa: E402
from ahv_analysis.reporting.summary import signal, summarize_run  # noqa: E402

THETA_PHI = ("CTPhi_3", "CTPhi_2", "CTPhi_1", "CTPhi_0")


def rule(kappa, k_V=5.0):
    """``rho = kappa / (2 k_V)``: the Remark-5 rule of the scenario's defaults."""
    return kappa / (2.0 * k_V)


def cases(quick=False):
    """The runs of the study as ``(group, label, scenario overrides)``."""
    kappa1 = (200.0, 20.0, 5.0) if quick else (200.0, 50.0, 20.0, 5.0, 2.0, 1.0)
    kappa2 = (0.5, 0.005) if quick else (0.5, 0.05, 0.005, 0.0005)
    eps = (1.0, 0.01) if quick else (1.0, 0.1, 0.01, 0.001)
    out = [("former defaults", "former",
            dict(rho_V1=1.0, kappa_V1=200.0, rho_V2=50.0, kappa_V2=0.5, eps=0.1))]
    out += [("kappa_V1 (rule)", f"{k:g}",
             dict(kappa_V1=k, rho_V1=rule(k), kappa_V2=0.5, rho_V2=rule(0.5)))
            for k in kappa1]
    for k in kappa2:
        out.append(("kappa_V2 (rule)", f"{k:g}",
                    dict(kappa_V1=5.0, rho_V1=rule(5.0), kappa_V2=k, rho_V2=rule(k))))
        out.append(("kappa_V2 (rho_V2 = 50)", f"{k:g}",
                    dict(kappa_V1=5.0, rho_V1=rule(5.0), kappa_V2=k, rho_V2=50.0)))
    out += [("eps (rule)", f"{e:g}", dict(kappa_V1=5.0, rho_V1=rule(5.0), kappa_V2=0.5,
                                          rho_V2=rule(0.5), eps=e)) for e in eps]
    return out


def run_study(*, quick=False, duration=250.0):
    """Run every case on the fast path; returns ``(table, histories)``."""
    from ahv_analysis.simulation.fast import simulate_fast

    rows, histories = [], {}
    base = paper_scenario(uncertainty_thrust=0.2, duration=duration,
                          n_points=int(duration * 10) + 1)
    for group, label, changes in cases(quick):
        scenario = base.replace(**changes)
        result = simulate_fast(scenario)
        summary = summarize_run(result)
        resp = result.response
        truth = np.array([parameter_sets(scenario)[1][k] for k in THETA_PHI])
        states = list(resp.state_labels)
        est = np.array([resp.states[states.index(f"velocity_ThetaPhi_hat_{k[-1]}")]
                        for k in THETA_PHI])
        phi_com = signal(resp, "Phi_com")
        a_V = min(2 * scenario.k_V, scenario.kappa_V1 / scenario.rho_V1,
                  scenario.kappa_V2 / scenario.rho_V2)
        row = {"group": group, "label": label, **{k: getattr(scenario, k) for k in (
            "rho_V1", "kappa_V1", "rho_V2", "kappa_V2", "eps")},
            "a_V": a_V, "completed": summary["completed"],
            "all_bounds_held": summary["all_bounds_held"],
            "final_abs_eV_ftps": summary["final_abs_eV_ftps"],
            "max_ratio_eV_betaV": summary["max_ratio_eV_betaV"],
            "fer_saturation_end_s": summary["fer_saturation_end_s"],
            "peak_Phi_com": float(np.max(phi_com)),
            "peak_Phi_com_first_5s": float(np.max(phi_com[resp.time <= 5.0])),
            "final_theta_hat": float(signal(resp, "theta_hat")[-1])}
        for name, e, tr in zip(THETA_PHI, est[:, -1], truth):
            row[f"final_{name}_hat_over_truth"] = float(e / tr)
        rows.append(row)
        histories[(group, label)] = (resp.time, signal(resp, "theta_hat"),
                                     est / truth[:, None])
    return pd.DataFrame(rows), histories


def plot_final(table):
    """Final ``|e_V|`` and peak FER command against each swept constant."""
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), constrained_layout=True)
    for col, (group, key) in enumerate((("kappa_V1 (rule)", "kappa_V1"),
                                        ("kappa_V2 (rule)", "kappa_V2"),
                                        ("eps (rule)", "eps"))):
        groups = [group] + (["kappa_V2 (rho_V2 = 50)"] if key == "kappa_V2" else [])
        for g, marker in zip(groups, ("o-", "s--")):
            sub = table[table.group == g].sort_values(key)
            axes[0, col].loglog(sub[key], sub.final_abs_eV_ftps, marker, label=g)
            axes[1, col].semilogx(sub[key], sub.peak_Phi_com_first_5s, marker, label=g)
        axes[0, col].axhline(0.15, color="k", lw=0.8, ls=":", label="paper: < 0.15 ft/s")
        axes[0, col].set_ylabel("final |e_V| [ft/s]")
        axes[1, col].set_ylabel("peak Phi_com, first 5 s [-]")
        axes[1, col].set_xlabel(key)
        axes[0, col].legend(fontsize=7)
    fig.suptitle("Velocity-loop adaptive constants (rho_Vi = kappa_Vi / (2 k_V) unless "
                 "stated)")
    return fig


def plot_estimates(histories):
    """``Theta_hat`` and each ``Theta_Phi_hat`` component over its truth, against time."""
    keys = [k for k in histories if k[0] in ("former defaults", "kappa_V2 (rule)",
                                             "kappa_V2 (rho_V2 = 50)")]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    for key in keys:
        t, theta, ratio = histories[key]
        line, = axes[0].plot(t, theta, lw=1, label=" ".join(key))
        axes[1].plot(t, ratio[-1], lw=1, color=line.get_color(), label=" ".join(key))
        axes[1].plot(t, ratio[0], lw=0.8, ls="--", color=line.get_color())
    axes[0].set_ylabel("Theta_hat [-]")
    axes[1].set_ylabel("Theta_Phi_hat / truth (solid C_T,Phi^0, dashed ^3)")
    for ax in axes:
        ax.set_xlabel("t [s]")
    axes[1].axhline(1.0, color="k", lw=0.8, ls=":")
    axes[1].legend(fontsize=7)
    return fig


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/velocity_adaptation")
    parser.add_argument("--quick", action="store_true", help="fewer values, 60-s runs")
    add_force_argument(parser)
    args = parser.parse_args(argv)
    # The one output rule (ahv_analysis.outputs): --out checked and locked before the
    # runs, written whole, a folder it did not write replaced only with --force.
    try:
        with owned_output(args.out, "velocity-adaptation", force=args.force) as staging:
            table, histories = run_study(quick=args.quick,
                                         duration=60.0 if args.quick else 250.0)
            table.to_csv(staging / "runs.csv", index=False)
            plot_final(table).savefig(staging / "final_eV.png", dpi=110)
            plot_estimates(histories).savefig(staging / "estimates.png", dpi=110)
    except OutputError as exc:
        print(f"velocity_adaptation: error: {exc}", file=sys.stderr)
        return 2
    out = args.out
    with_nan = table.replace({math.nan: None})
    print(with_nan.drop(columns=[c for c in table if c.startswith("final_CT")]).to_string(
        index=False))
    print(f"table and figures in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
