"""What servo the paper's pitch loop needs, and which of its settings sets that.

Two measurements (issue "Low-complexity control that keeps its guarantees on real
actuators", item 1):

1. **Flown.** The fraction of runs that hold every bound over the first ``--duration``
   seconds with second-order servos of natural frequency ``omega_n`` and rate limit
   ``R`` (a grid), ``--draws`` coefficient draws at ±20 % each, on the compiled fast
   path through the one entry point (:func:`ahv_analysis.simulation.run.fly`); written
   as ``servo_grid.json`` and the heat map ``servo_grid.png``.
2. **Linear.** The smallest servo bandwidth (ζ = 0.7) at which the linear pitch loop
   (:func:`ahv_analysis.controllers.pitch_loop.pitch_loop`) is stable, as ``k_Q`` and the
   bounds ``beta_Q(0)`` and ``beta_alpha(0)`` are scaled: which of them sets it.

::

    python studies/pitch_loop_servo.py --out out/pitch_loop_servo     # about a minute
"""

import argparse
import json
import sys

import numpy as np

from ahv_analysis.controllers.pitch_loop import pitch_loop
from ahv_analysis.controllers.scenario import paper_scenario
from ahv_analysis.metrics import run_metrics
from ahv_analysis.outputs import OutputError, add_force_argument, owned_output
from ahv_analysis.simulation.run import fly

OMEGA_N = (40.0, 150.0, 500.0, 1500.0, 3000.0, 6000.0)
RATE_DEG_S = (60.0, 600.0, 6000.0, 60000.0)


def flown_grid(duration, draws):
    """``fraction held`` per (omega_n, rate) over ``draws`` seeds."""
    out = []
    for wn in OMEGA_N:
        for rate in RATE_DEG_S:
            held = 0
            for seed in range(1, draws + 1):
                s = paper_scenario(actuators="second-order", surface_omega_n=wn,
                                   surface_rate_limit_deg_s=rate, seed=seed,
                                   duration=duration, n_points=int(duration * 10) + 1)
                m = run_metrics(fly(s, engine="fast"), ["all_bounds_held"])
                held += bool(m["all_bounds_held"])
            out.append({"omega_n": wn, "rate_limit_deg_s": rate, "runs": draws,
                        "fraction_held": held / draws})
    return out


def smallest_stable_bandwidth(scenario, lo=10.0, hi=1e5):
    """Bisection (ratio 1.01) on the servo's omega_n for a stable linear pitch loop."""
    if not pitch_loop(scenario, actuator=(hi, 0.7)).stable:
        return None
    while hi / lo > 1.01:
        mid = (lo * hi) ** 0.5
        if pitch_loop(scenario, actuator=(mid, 0.7)).stable:
            hi = mid
        else:
            lo = mid
    return hi


def linear_sensitivity():
    base = paper_scenario()
    rows = []
    for name, field, scales in (("k_Q", "k_Q", (0.25, 0.5, 1.0)),
                                ("beta_Q(0)", "beta_Q_w0_deg", (1.0, 2.0, 4.0)),
                                ("beta_alpha(0)", "beta_alpha_w0_deg", (1.0, 2.0, 4.0))):
        for scale in scales:
            s = base.replace(**{field: getattr(base, field) * scale})
            ideal = pitch_loop(s)
            rows.append({"setting": name, "scale": scale,
                         "crossover_rad_s": ideal.crossover_rad_s,
                         "phase_margin_deg": ideal.phase_margin_deg,
                         "smallest_stable_omega_n": smallest_stable_bandwidth(s)})
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/pitch_loop_servo", help="output folder")
    parser.add_argument("--duration", type=float, default=2.0, help="seconds flown")
    parser.add_argument("--draws", type=int, default=4, help="draws per servo")
    add_force_argument(parser)
    args = parser.parse_args(argv)
    if not args.duration > 0 or args.draws < 1:
        parser.error("--duration must be > 0 and --draws >= 1")
    # The one output rule (ahv_analysis.outputs): --out checked and locked before the
    # runs, written whole, a folder it did not write replaced only with --force.
    try:
        with owned_output(args.out, "pitch-loop-servo", force=args.force) as staging:
            grid = flown_grid(args.duration, args.draws)
            linear = linear_sensitivity()
            (staging / "servo_grid.json").write_text(
                json.dumps({"grid": grid, "linear": linear}, indent=2))
            _figure(grid, args.duration).savefig(staging / "servo_grid.png", dpi=110)
    except OutputError as exc:
        print(f"pitch_loop_servo: error: {exc}", file=sys.stderr)
        return 2
    for row in grid:
        print(row)
    for row in linear:
        print(row)
    return 0


def _figure(grid, duration):
    import matplotlib.pyplot as plt

    values = np.array([[next(g["fraction_held"] for g in grid
                             if g["omega_n"] == wn and g["rate_limit_deg_s"] == r)
                        for r in RATE_DEG_S] for wn in OMEGA_N])
    fig, ax = plt.subplots(figsize=(6.0, 4.0), layout="constrained")
    im = ax.imshow(values, vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto",
                   origin="lower")
    ax.set_xticks(range(len(RATE_DEG_S)), [f"{r:g}" for r in RATE_DEG_S])
    ax.set_yticks(range(len(OMEGA_N)), [f"{w:g}" for w in OMEGA_N])
    ax.set_xlabel("servo rate limit [deg/s]")
    ax.set_ylabel(r"servo $\omega_n$ [rad/s] ($\zeta$ = 0.7)")
    ax.set_title(f"paper's laws: fraction of runs holding every bound ({duration:g} s)")
    for i in range(len(OMEGA_N)):
        for j in range(len(RATE_DEG_S)):
            ax.text(j, i, f"{values[i, j]:.2f}", ha="center", va="center",
                    color="k" if values[i, j] > 0.5 else "w")
    fig.colorbar(im, ax=ax)
    return fig


if __name__ == "__main__":
    sys.exit(main())
