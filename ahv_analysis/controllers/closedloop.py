"""The closed loop of Fig. 1: blocks joined by signal names, flown by ahv_analysis.simulation.

Block diagram (signals by name; ``control.interconnect`` joins every input to the
output of the same name)::

                     V_des, V_des_dot                 V_ref, V_adj
      +---------+  ------------------>  +-----------+ -------------+
      | vfilter |                       | vgovernor |<-- Phi_com,  |
      +---------+          +----------->+-----------+    Phi,      |
                           |  V_des                     thetaphi_psi
                           |                                       v
      +---------+  h_ref,  |   +--------------+ gamma_ref   +----------+ Phi_com
      | hfilter |----------+-->| fpa_governor |------+      | velocity |---------+
      +---------+  h_ref_dot   +--------------+      |      +----------+         |
                                  ^ h, V             v          ^ V, gamma,      |
                                  |            +----------+     | alpha, qbar,   |
                                  |            | altitude |-----+ Phi, delta_c,  |
                                  |            +----------+       delta_e        |
                                  |   gamma, alpha, Q ^ | delta_c, delta_e       |
                                  |                   | v                        v
                                  |                +---------------------------------+
                                  +----------------|              plant              |
                                                   +---------------------------------+
                                                          ^ thrust_dist
                                                   +-------------+
                                                   | disturbance |
                                                   +-------------+

With ``scenario.actuators = "second-order"`` the surfaces and the engine get actuators
(:mod:`ahv_analysis.controllers.actuators`): the altitude block's outputs become
``delta_c_cmd``, ``delta_e_cmd``, read by ``canard_actuator`` and ``elevator_actuator``,
whose outputs ``delta_c``, ``delta_e`` (the surface positions) feed the plant and the
velocity law; the plant's FER input becomes ``Phi_lag``, the output of ``fer_lag``
that follows ``Phi_com``.  With ideal actuators and ``limit_surfaces`` a replaced
altitude block gets a ``surface_limiter`` the same way (the paper's clips itself).

A user replaces one block by name (``replace={"altitude": my_block}``) and reruns;
the replacement needs the same input and output names as the block it replaces
(extra outputs are fine; missing diagnostic outputs simply drop out of the summary).
``add={"name": block}`` puts further blocks into the diagram (a sensor filter, an
actuator), joined by signal names like the others, and ``initial={"block_state": value}``
sets the initial value of any state (others start at 0, the plant at its trim).  The
interconnection built here is the one wiring: the compiled fast path reads its blocks
and connection maps (:mod:`ahv_analysis.simulation.fast`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING
import time

import control as ct
import numpy as np

from ahv_analysis.controllers import actuators, blocks
from ahv_analysis.controllers.start import plant_trim, run_start
from ahv_analysis.forms import relabel
from ahv_analysis.model.plant import ahv_plant
from ahv_analysis.controllers.monitor import (
    BOUND_THRESHOLD, NORMALIZED_ERRORS, check_initial_errors, failure_diagnostic,
    stop_diagnostic, watched_errors)
from ahv_analysis.controllers.scenario import (
    controller_params, initial_references, parameter_sets)
from ahv_analysis.controllers.result import ClosedLoop, RunResult
from ahv_analysis.progress import progress_bar

if TYPE_CHECKING:
    from ahv_analysis.controllers.scenario import Scenario
    from ahv_analysis.model.parameters import ParameterSet

__all__ = ["ClosedLoop", "RunResult", "build_closed_loop", "BudgetExceeded",
           "check_initial_errors", "stop_diagnostic", "failure_diagnostic",
           "watched_errors", "NORMALIZED_ERRORS", "BOUND_THRESHOLD"]


def build_closed_loop(scenario: Scenario, *,
                      replace: Mapping[str, ct.InputOutputSystem] | None = None,
                      add: Mapping[str, ct.InputOutputSystem] | None = None,
                      initial: Mapping[str, float] | None = None,
                      progress: bool = False,
                      plant_set: ParameterSet | None = None) -> ClosedLoop:
    """Assemble the closed loop of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
    replace : dict of str to control.NonlinearIOSystem, optional
        Blocks to use instead of the defaults, by block name (``plant``, ``vfilter``,
        ``hfilter``, ``fpa_governor``, ``vgovernor``, ``velocity``, ``altitude``,
        ``disturbance``).
    add : dict of str to control.NonlinearIOSystem, optional
        More blocks, by name (not one of the defaults); each block's ``name`` must be its
        key, and its parameter names must not clash with other blocks' (give them a
        prefix of the block's own: the paper's blocks use ``vel_``, ``alt_``, ...).
        Signals join by name: to put a block behind another, rename the reader's input
        with :func:`~ahv_analysis.forms.relabel` (``relabel(altitude,
        inputs={"alpha": "alpha_meas"})`` for an AoA sensor; see
        ``docs/flying-a-run.md``, "Adding a block").
    initial : dict of str to float, optional
        Initial values of states by closed-loop label (``"<block>_<state>"``), over the
        defaults (plant at its trim, filters at the scenario's start, estimates as the
        scenario says, any other state 0).
    progress : bool, optional
        Show a progress bar over simulated time while it runs.
    plant_set : ParameterSet, optional
        The coefficients of the simulated plant (default: the scenario's draw,
        :func:`~ahv_analysis.controllers.scenario.parameter_sets`); the controller is
        designed on the scenario's nominal set either way.

    Returns
    -------
    ClosedLoop

    Examples
    --------
    >>> from ahv_analysis import build_closed_loop, paper_scenario
    >>> cl = build_closed_loop(paper_scenario(duration=1.0))
    >>> cl.system.nstates
    19
    """
    s = scenario
    nominal, drawn = parameter_sets(s)
    plant_set = drawn if plant_set is None else plant_set
    choking = s.choking_model
    # The plant starts at the trim of the plant it flies ("consistent") or, as before,
    # at the nominal trim ("zero-error"): ahv_analysis.controllers.start.
    trim = plant_trim(s, plant_set if s.start == "consistent" else nominal,
                      choking=choking)
    ctl = controller_params(s, nominal)
    V_des0, h_ref0 = initial_references(s)
    counter = _Progress(s.duration, progress)
    default = {
        "plant": ahv_plant(plant_set, choking=choking, observer=counter),
        "vfilter": blocks.command_filter("V_des", command=s.V_cmd, initial=V_des0,
                                         zeta=s.filter_zeta, omega_n=s.filter_omega_n,
                                         prefix="vfilt_", name="vfilter"),
        "hfilter": blocks.command_filter("h_ref", command=s.h_cmd, initial=h_ref0,
                                         zeta=s.filter_zeta, omega_n=s.filter_omega_n,
                                         prefix="hfilt_", name="hfilter"),
        "fpa_governor": blocks.fpa_governor(k_h=s.k_h),
        "vgovernor": blocks.velocity_governor(k_V=s.k_V),
        "velocity": blocks.velocity_controller(ctl["velocity"]),
        "altitude": blocks.altitude_controller(ctl["altitude"]),
        "disturbance": blocks.disturbance_source(amplitude=s.disturbance_amplitude,
                                                 frequency=s.disturbance_frequency),
    }
    for key, block in (replace or {}).items():
        if key not in default:
            raise ValueError(f"replace: unknown block {key!r}; blocks are "
                             f"{', '.join(default)}")
        if not isinstance(block, ct.InputOutputSystem):
            raise TypeError(f"replace[{key!r}] must be a control system, got "
                            f"{type(block).__name__}")
        default[key] = block
    for key, block in (add or {}).items():
        if key in default:
            raise ValueError(f"add: block {key!r} exists already; use replace= for it")
        if not isinstance(block, ct.InputOutputSystem):
            raise TypeError(f"add[{key!r}] must be a control system, got "
                            f"{type(block).__name__}")
        if block.name != key:
            raise ValueError(f"add[{key!r}]: the block is named {block.name!r}; its name "
                             "must be its key (state labels are '<name>_<state>')")
        clash = sorted(set(block.params) & {k for b in default.values() for k in b.params})
        if clash:
            raise ValueError(f"add[{key!r}]: parameter names {clash} are used by another "
                             "block (python-control merges the parameters of all blocks)")
        default[key] = block
    _add_actuators(default, s, replaced=set(replace or {}))
    outputs = []
    for block in default.values():
        outputs.extend(name for name in block.output_labels if name not in outputs)
    system = ct.interconnect(list(default.values()), inputs=[], outputs=outputs,
                             name="closed_loop", warn_duplicate=False)
    for label, value in (initial or {}).items():
        if label not in system.state_labels:
            raise ValueError(f"initial: {label!r} is not a state of the closed loop; states "
                             f"are {', '.join(system.state_labels)}")
        if not np.isfinite(value):
            raise ValueError(f"initial[{label!r}] = {value!r} must be a finite number")
    start = run_start(s, system.state_labels, system.output_labels,
                      lambda x: system.output(0.0, x, np.zeros(0)), trim=trim,
                      theta_phi0=ctl["theta_phi0"], initial=initial)
    return ClosedLoop(system, default, start.x0, s, trim, nominal, plant_set, counter,
                      start)



class BudgetExceeded(RuntimeError):
    """A python-control run reached its ``max_evaluations`` or ``max_wall_s`` budget."""


class _Progress:
    """Counts right-hand-side evaluations, holds the run's budget, drives a progress bar.

    The default plant calls it at every evaluation of its right-hand side; past the
    scenario's ``max_evaluations`` or ``max_wall_s`` it raises :class:`BudgetExceeded`,
    which :func:`~ahv_analysis.simulation.reference.simulate` turns into the run's diagnostic.
    """

    def __init__(self, duration, enabled):
        self.enabled = enabled
        self.bar = None
        self.reset(duration)

    def reset(self, duration, *, max_evaluations=None, max_wall_s=None):
        self.nfev = 0
        self.last_t = 0.0
        self.duration = duration
        self.max_evaluations = max_evaluations
        self.max_wall_s = max_wall_s
        self.started = time.perf_counter()
        if self.bar is not None:
            self.bar.close()
        self.bar = progress_bar(total=duration, desc="simulating", leave=False, unit="s",
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.0f} s "
                                   "simulated [{elapsed}<{remaining}]") \
            if self.enabled else None

    def check_wall(self):
        """Raise :class:`BudgetExceeded` once the run has used ``max_wall_s``."""
        if self.max_wall_s is not None \
                and time.perf_counter() - self.started > self.max_wall_s:
            raise BudgetExceeded(
                f"the wall-clock budget was reached (max_wall_s = {self.max_wall_s:g} s, "
                f"after {self.nfev} right-hand-side evaluations; the scenario field "
                "max_wall_s sets it)")

    def __call__(self, t):
        self.nfev += 1
        if self.max_evaluations is not None and self.nfev > self.max_evaluations:
            raise BudgetExceeded(
                f"the evaluation budget was reached (max_evaluations = "
                f"{self.max_evaluations} right-hand-side evaluations; the scenario "
                "field max_evaluations sets it)")
        if not self.nfev & 1023:
            self.check_wall()
        if t > self.last_t:
            if self.bar is not None:
                self.bar.update(t - self.last_t)
            self.last_t = t

    def close(self):
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _add_actuators(blocks_by_name, scenario, *, replaced):
    """Put the scenario's actuators between the commanding blocks and the plant.

    ``"ideal"`` without ``limit_surfaces``, or with the paper's altitude block (which
    clips itself), changes nothing.  Otherwise the outputs ``delta_c``, ``delta_e`` of
    every block that has them become ``delta_c_cmd``, ``delta_e_cmd`` and a
    :func:`~ahv_analysis.controllers.actuators.surface_limiter` (ideal) or two
    :func:`~ahv_analysis.controllers.actuators.surface_actuator` blocks (second-order)
    output the surface positions under the plain names; with ``second-order`` and
    ``fer_time_constant_s > 0`` the plant reads ``Phi_lag`` of a
    :func:`~ahv_analysis.controllers.actuators.fer_lag` instead of ``Phi_com``.
    """
    s = scenario
    second_order = s.actuators == "second-order"
    clip = s.actuators == "ideal" and s.limit_surfaces and "altitude" in replaced
    if not (second_order or clip):
        return
    renames = {"delta_c": "delta_c_cmd", "delta_e": "delta_e_cmd"}
    for key, block in list(blocks_by_name.items()):
        mine = {k: v for k, v in renames.items() if k in block.output_labels}
        if mine:
            blocks_by_name[key] = relabel(block, outputs=mine)
    if clip:
        blocks_by_name["surface_limiter"] = actuators.surface_limiter(
            position_limit_deg=s.surface_limit_deg)
        return
    for signal, name, prefix in actuators.SURFACES:
        blocks_by_name[name] = actuators.surface_actuator(
            signal, omega_n=s.surface_omega_n, zeta=s.surface_zeta,
            position_limit_deg=s.surface_limit_deg,
            rate_limit_deg_s=s.surface_rate_limit_deg_s, prefix=prefix, name=name)
    if s.fer_time_constant_s > 0.0:
        blocks_by_name["plant"] = relabel(blocks_by_name["plant"],
                                          inputs={"Phi_com": "Phi_lag"})
        blocks_by_name["fer_lag"] = actuators.fer_lag(time_constant=s.fer_time_constant_s)
