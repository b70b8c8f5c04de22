"""The flight envelope: trim and linearise the AHV over a velocity x altitude grid.

:func:`sweep_envelope` trims (:func:`~ahv_analysis.analysis.trim.find_trim`) and
linearises (:func:`~ahv_analysis.analysis.linearize.linearize_at_trim`) at every grid
point and returns one table row per point.  A point that cannot be trimmed or
linearised is recorded with its status and error text, never dropped.  The plotting
functions take that table and return matplotlib figures (they never show them).

Columns of the table (stable; units in brackets, degrees only in ``*_deg``):

======================  ==========================================================
column                  meaning
======================  ==========================================================
V, h                    grid point [ft/s], [ft]
gamma_deg               flight-path angle [deg]
status                  ``ok``, ``trim_failed`` or ``linearize_failed``
error                   error text ("" when ``ok``)
alpha_deg ...           the trim: ``alpha_deg Phi delta_c_deg delta_e_deg eta1 eta2
                        Mach qbar Phi_choke residual_norm`` (NaN on failure)
max_pole_real           largest real part of the poles [1/s]
unstable_pole           largest real part of a right-half-plane pole [1/s] (NaN if
                        stable)
n_unstable              number of right-half-plane poles
rhp_zero_min:<channel>  smallest magnitude of the channel's RHP zeros [1/s] (NaN if
                        none; the binding bandwidth limit, often a slow zero tied to
                        the phugoid and altitude modes); channels of
                        :data:`~ahv_analysis.analysis.linearize.CHANNELS`
rhp_zero_max:<channel>  largest magnitude of its RHP zeros [1/s] (the fast zero of a
                        surface's lift acting against its moment)
n_rhp:<channel>         number of the channel's RHP zeros
nonminimum_phase        channels with an RHP zero, joined by ``;``
======================  ==========================================================
"""

import math
import numbers

import matplotlib.figure
import numpy as np
import pandas as pd

from ahv_analysis.analysis.linearize import CHANNELS, linearize_at_trim
from ahv_analysis.analysis.trim import TrimError, find_trim
from ahv_analysis.model.atmosphere import MAX_ALTITUDE_FT
from ahv_analysis.model.plant import plant_params
from ahv_analysis.progress import progress_bar

__all__ = [
    "TRIM_COLUMNS",
    "envelope_columns",
    "plot_rhp_zero_map",
    "plot_unstable_pole_map",
    "sweep_envelope",
]

TRIM_COLUMNS = ("alpha_deg", "Phi", "delta_c_deg", "delta_e_deg", "eta1", "eta2",
                "Mach", "qbar", "Phi_choke", "residual_norm")


def envelope_columns():
    """Column names of :func:`sweep_envelope`'s table, in order."""
    columns = ["V", "h", "gamma_deg", "status", "error", *TRIM_COLUMNS,
               "max_pole_real", "unstable_pole", "n_unstable"]
    for channel in CHANNELS:
        columns += [f"rhp_zero_min:{channel}", f"rhp_zero_max:{channel}",
                    f"n_rhp:{channel}"]
    return columns + ["nonminimum_phase"]


def sweep_envelope(velocities, altitudes, *, gamma=0.0, alpha_rule="delta_c=0",
                   params=None, choking="rayleigh", progress=True, outside_envelope=False):
    """Trim and linearise over the grid ``velocities x altitudes``.

    Parameters
    ----------
    velocities : sequence of float
        Velocities [ft/s], > 0.
    altitudes : sequence of float
        Altitudes [ft], in the standard atmosphere's range.
    gamma : float, optional
        Flight-path angle [rad] at every point.
    alpha_rule : "delta_c=0" or dict or callable, optional
        How the free angle of attack is fixed: ``"delta_c=0"`` (default; solve
        ``alpha`` with the canard at 0), ``{"alpha_deg": a}`` (constant angle of
        attack [deg]), ``{"delta_c_deg": d}`` (constant canard [deg]), or a callable
        ``alpha_rule(V, h) -> alpha`` [ft/s, ft -> rad].
    params : ParameterSet, str or path-like, optional
        Parameter set (default ``an2020-substitute``).
    choking : {"rayleigh"} or float or ChokingTable, optional
        Thermal-choking limit (see :func:`ahv_analysis.model.plant.plant_params`).
    progress : bool, optional
        Show a tqdm progress bar.
    outside_envelope : bool, optional
        Trim points beyond the validated envelope too
        (:data:`~ahv_analysis.analysis.trim.VALIDATED_ENVELOPE`); by default such a
        point is a failed row saying so.

    Returns
    -------
    pandas.DataFrame
        One row per grid point (velocity varying fastest), columns of
        :func:`envelope_columns`; ``attrs`` holds ``alpha_rule`` and ``gamma``.

    Raises
    ------
    ValueError, TypeError
        Bad grid, angle or rule (a point that fails to trim is a row, not an error).
    """
    velocities = _check_grid(velocities, "velocities", "ft/s", low=0.0, high=math.inf,
                             open_low=True)
    altitudes = _check_grid(altitudes, "altitudes", "ft", low=0.0, high=MAX_ALTITUDE_FT,
                            open_low=False)
    if isinstance(gamma, bool) or not isinstance(gamma, numbers.Real) \
            or not abs(gamma) < math.pi / 2:
        raise ValueError(f"gamma = {gamma!r} rad must be a number with |gamma| < pi/2")
    rule = _trim_rule(alpha_rule)
    if outside_envelope:
        inside_rule = rule

        def rule(V, h):
            return dict(inside_rule(V, h), outside_envelope=True)
    coeffs = plant_params(params, choking=choking)
    rows = []
    with progress_bar(total=velocities.size * altitudes.size, desc="envelope",
                      enabled=progress) as bar:
        for h in altitudes:
            last = None
            for V in velocities:
                row, trim = _evaluate(float(V), float(h), float(gamma), rule, coeffs, last)
                last = trim or last
                rows.append(row)
                bar.update()
    table = pd.DataFrame(rows, columns=envelope_columns())
    table.attrs["alpha_rule"] = alpha_rule if not callable(alpha_rule) else repr(alpha_rule)
    table.attrs["gamma"] = float(gamma)
    return table


def plot_unstable_pole_map(table):
    """Map of the unstable (short-period) pole over the envelope.

    Parameters
    ----------
    table : pandas.DataFrame
        Result of :func:`sweep_envelope`.

    Returns
    -------
    matplotlib.figure.Figure
        Colour map of ``unstable_pole`` [1/s] over velocity and altitude; points
        that failed are marked with a cross.
    """
    fig = matplotlib.figure.Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.add_subplot()
    _map(fig, ax, table, "unstable_pole", "unstable pole [1/s]")
    ax.set_title("Largest right-half-plane pole")
    return fig


def plot_rhp_zero_map(table, *, channels=None, which="max"):
    """Maps of a right-half-plane zero of each channel over the envelope.

    Parameters
    ----------
    table : pandas.DataFrame
        Result of :func:`sweep_envelope`.
    channels : sequence of str, optional
        Channel names (default: every channel of the table).
    which : {"max", "min"}, optional
        Map the largest-magnitude RHP zero (default: the fast zero of a surface's lift
        acting against its moment) or the smallest (the binding bandwidth limit).

    Returns
    -------
    matplotlib.figure.Figure
        One colour map per channel [1/s]; blank where the channel is minimum phase,
        crosses where the point failed.
    """
    if which not in ("max", "min"):
        raise ValueError(f"which = {which!r} must be 'max' or 'min'")
    prefix = f"rhp_zero_{which}:"
    available = [c[len(prefix):] for c in table.columns if c.startswith(prefix)]
    channels = available if channels is None else list(channels)
    unknown = [c for c in channels if c not in available]
    if unknown or not channels:
        raise ValueError(f"channels = {channels}: unknown or empty; the table has "
                         f"{', '.join(available)}")
    cols = min(2, len(channels))
    rows = math.ceil(len(channels) / cols)
    fig = matplotlib.figure.Figure(figsize=(5.2 * cols, 4.0 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    label = f"{'largest' if which == 'max' else 'smallest'} RHP zero [1/s]"
    for ax, channel in zip(axes, channels):
        _map(fig, ax, table, prefix + channel, label)
        ax.set_title(channel)
    for ax in axes[len(channels):]:
        ax.set_visible(False)
    return fig


def _evaluate(V, h, gamma, rule, coeffs, last):
    row = dict.fromkeys(envelope_columns(), math.nan)
    row.update(V=V, h=h, gamma_deg=math.degrees(gamma), status="ok", error="",
               n_unstable=0, nonminimum_phase="")
    try:
        trim = _trim(V, h, gamma, rule, coeffs, last)
    except TrimError as exc:
        row.update(status="trim_failed", error=str(exc), n_unstable=-1)
        for channel in CHANNELS:
            row[f"n_rhp:{channel}"] = -1
        return row, None
    summary = trim.to_dict()
    row.update({k: summary[k] for k in TRIM_COLUMNS})
    try:
        lin = linearize_at_trim(trim)
    except (ValueError, np.linalg.LinAlgError) as exc:
        row.update(status="linearize_failed", error=str(exc), n_unstable=-1)
        for channel in CHANNELS:
            row[f"n_rhp:{channel}"] = -1
        return row, trim
    unstable = lin.unstable_poles
    row.update(max_pole_real=float(np.max(lin.poles.real)),
               unstable_pole=float(np.max(unstable.real)) if unstable.size else math.nan,
               n_unstable=int(unstable.size),
               nonminimum_phase=";".join(lin.nonminimum_phase))
    for channel, rhp in lin.rhp_zeros.items():
        size = np.abs(rhp)
        row[f"rhp_zero_min:{channel}"] = float(size.min()) if rhp.size else math.nan
        row[f"rhp_zero_max:{channel}"] = float(size.max()) if rhp.size else math.nan
        row[f"n_rhp:{channel}"] = int(rhp.size)
    return row, trim


def _trim(V, h, gamma, rule, coeffs, last):
    """Trim from the default guess; on failure, retry from the last converged point."""
    try:
        return find_trim(V, h, gamma, params=coeffs, **rule(V, h))
    except TrimError:
        if last is None:
            raise
        guess = [getattr(last, name) for name in last.solved_for]
        return find_trim(V, h, gamma, params=coeffs, x0=guess, **rule(V, h))


def _trim_rule(alpha_rule):
    if isinstance(alpha_rule, str):
        if alpha_rule != "delta_c=0":
            raise ValueError(f"alpha_rule = {alpha_rule!r}: the only string rule is "
                             "'delta_c=0'; use {'alpha_deg': a}, {'delta_c_deg': d} "
                             "or a callable")
        return lambda V, h: {"delta_c": 0.0}
    if isinstance(alpha_rule, dict):
        if len(alpha_rule) != 1 or next(iter(alpha_rule)) not in ("alpha_deg", "delta_c_deg"):
            raise ValueError(f"alpha_rule = {alpha_rule!r} must have exactly one key, "
                             "'alpha_deg' or 'delta_c_deg'")
        key, value = next(iter(alpha_rule.items()))
        if isinstance(value, bool) or not isinstance(value, numbers.Real) \
                or not math.isfinite(value):
            raise ValueError(f"alpha_rule[{key!r}] = {value!r} must be a finite number [deg]")
        angle = math.radians(float(value))
        name = "alpha" if key == "alpha_deg" else "delta_c"
        return lambda V, h: {name: angle}
    if callable(alpha_rule):
        return lambda V, h: {"alpha": alpha_rule(V, h)}
    raise TypeError(f"alpha_rule must be 'delta_c=0', a dict or a callable, got "
                    f"{type(alpha_rule).__name__}")


def _check_grid(values, label, unit, *, low, high, open_low):
    try:
        grid = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{label} must be a sequence of numbers, got {values!r}") from exc
    if grid.ndim != 1 or grid.size == 0:
        raise ValueError(f"{label} must be a non-empty 1-D sequence, got shape {grid.shape}")
    above_low = grid > low if open_low else grid >= low
    bad = grid[~(np.isfinite(grid) & above_low & (grid <= high))]
    if bad.size:
        raise ValueError(f"{label} = {bad.tolist()} {unit} outside "
                         f"{'(' if open_low else '['}{low:g}, {high:g}]")
    if np.unique(grid).size != grid.size:
        raise ValueError(f"{label} = {grid.tolist()} repeats a value")
    return grid


def _map(fig, ax, table, column, label):
    vs = np.sort(table["V"].unique())
    hs = np.sort(table["h"].unique())
    grid = table.pivot(index="h", columns="V", values=column).reindex(index=hs, columns=vs)
    mesh = ax.pcolormesh(vs, hs / 1000.0, grid.to_numpy(dtype=float), shading="nearest",
                         cmap="viridis")
    fig.colorbar(mesh, ax=ax, label=label)
    failed = table[table["status"] != "ok"]
    if not failed.empty:
        ax.plot(failed["V"], failed["h"] / 1000.0, "x", color="tab:red",
                label="no trim / no linearisation")
        ax.legend(loc="upper right", fontsize="small", framealpha=0.6)
    ax.set_xlabel("velocity V [ft/s]")
    ax.set_ylabel("altitude h [kft]")
