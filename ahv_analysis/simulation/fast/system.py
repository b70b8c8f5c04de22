"""The compiled closed loop as a Python object: :class:`FastSystem` and its raw integration.

A :class:`FastSystem` holds the generated module's compiled functions (right-hand
side, exact Jacobian, outputs, the Rodas5P integration) with the labels and the
parameter names of the closed loop it was compiled from; :meth:`FastSystem.integrate`
gives a :class:`FastSolution` of plain arrays.  The run around it (the initial-error
check, the outputs, the diagnostic) is :func:`~ahv_analysis.simulation.fast.engine.fast_run`.
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ahv_analysis.controllers.monitor import BOUND_THRESHOLD
from ahv_analysis.controllers.trajectory import Trajectory
from ahv_analysis.simulation.fast.rodas import CODE_COMPLETED, CODE_EVENT, CODE_MESSAGES

__all__ = ["FastSystem", "FastSolution", "STATUS_COMPLETED", "STATUS_STOPPED",
           "STATUS_FAILED"]

STATUS_COMPLETED = "completed"
STATUS_STOPPED = "stopped"
STATUS_FAILED = "failed"

@dataclasses.dataclass(frozen=True)
class FastSolution:
    """Raw result of :meth:`FastSystem.integrate` (plain arrays).

    Attributes
    ----------
    time : ndarray, shape (m,)
        The requested times reached [s] (``m`` < the number requested when the run
        stopped early).
    states : ndarray, shape (n_states, m)
        States at ``time``, in the order of :attr:`FastSystem.state_labels`.
    status : str
        :data:`STATUS_COMPLETED`, :data:`STATUS_STOPPED` (a normalized error reached
        the threshold) or :data:`STATUS_FAILED` (see ``message``).
    t_stop : float
        Where the integration ended [s]: the last requested time, the located
        threshold crossing, or the last accepted step of a failed run.
    state_stop : ndarray, shape (n_states,)
        The state at ``t_stop``.
    message : str
        Empty, or why the run failed.
    nfev, njev, nsteps, nrejected : int
        Right-hand-side evaluations (Jacobian evaluations included, each also gives
        ``f``), Jacobian evaluations, accepted and rejected steps.
    steps : ndarray, shape (nsteps, 2 + 5 n_states)
        Every accepted step, one row ``[t, h, x(t), x(t + h), K]`` with the three rows
        ``K`` of its dense output (:meth:`FastSystem.trajectory` evaluates it).
    """

    time: np.ndarray
    states: np.ndarray
    status: str
    t_stop: float
    state_stop: np.ndarray
    message: str
    nfev: int
    njev: int
    nsteps: int
    nrejected: int
    steps: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class FastSystem:
    """The generated, compiled closed loop.

    Attributes
    ----------
    state_labels : tuple of str
        States, as ``build_closed_loop(...).system.state_labels``.
    output_labels : tuple of str
        Outputs, as ``build_closed_loop(...).system.output_labels``.
    param_names : tuple of str
        The entries of the parameter vector, in order.
    watched : tuple of int
        Output indices of the normalized errors the stop rule watches.
    choking : str
        The plant's choking model (``"rayleigh"``, ``"constant"``), ``"none"`` without one.
    source : pathlib.Path
        The generated module.
    module : module
        Its compiled functions ``rhs``, ``jac``, ``outputs``, ``outputs_many``,
        ``watch`` and ``integrate``.
    """

    state_labels: tuple[str, ...]
    output_labels: tuple[str, ...]
    param_names: tuple[str, ...]
    watched: tuple[int, ...]
    choking: str
    source: Path
    module: types.ModuleType

    def params_vector(self, params: Mapping[str, Any]) -> np.ndarray:
        """The parameter vector of a merged parameter dictionary.

        Parameters
        ----------
        params : mapping
            Parameter values by name (``closed_loop.system.params``); ``None`` (a
            surface limit left open) means no limit, ``inf``.

        Returns
        -------
        ndarray of float

        Raises
        ------
        ValueError
            A name of :attr:`param_names` is missing, or a value is not a number.
        """
        missing = [k for k in self.param_names if k not in params]
        if missing:
            raise ValueError(f"params: missing {', '.join(missing)} (the fast path needs "
                             "every parameter of the closed loop it was compiled from)")
        out = np.empty(len(self.param_names))
        for i, key in enumerate(self.param_names):
            value = params[key]
            if value is None:
                value = math.inf
            try:
                out[i] = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"params[{key!r}] = {value!r} is not a number") from None
        return out

    def rhs(self, t: float, x: npt.ArrayLike, params: np.ndarray) -> np.ndarray:
        """State derivative ``dx/dt`` at time ``t`` [s], state ``x``, parameters ``params``.

        Parameters
        ----------
        t : float
            Time [s].
        x : array_like
            State, in the order of :attr:`state_labels`.
        params : ndarray
            The parameter vector of the run.

        Returns
        -------
        ndarray
            ``dx/dt``, of the shape of ``x``.
        """
        dx = np.empty(len(self.state_labels))
        self.module.rhs(float(t), np.asarray(x, dtype=float), params, dx)
        return dx

    def jacobian(self, t: float, x: npt.ArrayLike,
                 params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact ``(df/dx, df/dt)``: an ``(n, n)`` and an ``(n,)`` array.

        Parameters
        ----------
        t, x, params : float, array_like, ndarray
            Time [s], state and parameter vector, as :meth:`rhs` takes them.

        Returns
        -------
        jac : ndarray
            ``df/dx``, shape ``(n, n)``.
        dt : ndarray
            ``df/dt``, shape ``(n,)``.
        """
        n = len(self.state_labels)
        dx, jac, dt = np.empty(n), np.empty((n, n)), np.empty(n)
        self.module.jac(float(t), np.asarray(x, dtype=float), params, dx, jac, dt)
        return jac, dt

    def outputs(self, t: float, x: npt.ArrayLike, params: np.ndarray) -> np.ndarray:
        """Every output of :attr:`output_labels` at one time and state.

        Parameters
        ----------
        t, x, params : float, array_like, ndarray
            Time [s], state and parameter vector, as :meth:`rhs` takes them.

        Returns
        -------
        ndarray
            The outputs, in the order of :attr:`output_labels`.
        """
        y = np.empty(len(self.output_labels))
        self.module.outputs(float(t), np.asarray(x, dtype=float), params, y)
        return y

    def outputs_many(self, times: npt.ArrayLike, states: npt.ArrayLike,
                     params: np.ndarray) -> np.ndarray:
        """Outputs at many times: ``states`` of shape ``(n_states, m)`` -> ``(n_outputs, m)``.

        Parameters
        ----------
        times : array_like
            The ``m`` times [s].
        states : array_like
            The states at those times, shape ``(n_states, m)``.
        params : ndarray
            The parameter vector of the run.

        Returns
        -------
        ndarray
            The outputs, shape ``(n_outputs, m)``.
        """
        times = np.ascontiguousarray(times, dtype=float)
        states = np.ascontiguousarray(np.asarray(states, dtype=float).T)
        y = np.empty((times.size, len(self.output_labels)))
        self.module.outputs_many(times, states, params, y)
        return y.T

    def integrate(self, params: npt.ArrayLike, x0: npt.ArrayLike,
                  times: npt.ArrayLike, *, rtol: float = 1e-6, atol: float = 1e-6,
                  first_step: float | None = None, max_steps: int = 1_000_000,
                  threshold: float = BOUND_THRESHOLD) -> FastSolution:
        """Integrate from ``x0`` at ``times[0]`` to ``times[-1]`` with Rodas5P.

        Parameters
        ----------
        params : ndarray
            Parameter vector (:meth:`params_vector`).
        x0 : array_like
            Initial state (order of :attr:`state_labels`).
        times : array_like
            Increasing sample times [s]; the solution is given there (dense output).
        rtol, atol : float, optional
            Relative and absolute tolerances of the error control (> 0).
        first_step : float, optional
            Initial step [s]; by default estimated from ``f(t0, x0)``.
        max_steps : int, optional
            Limit on accepted plus rejected steps.
        threshold : float, optional
            Stop when a watched normalized error reaches this magnitude.

        Returns
        -------
        FastSolution

        Raises
        ------
        ValueError
            Bad shapes, tolerances, times or step settings (the message names them).
        """
        times = np.ascontiguousarray(times, dtype=float)
        x0 = np.ascontiguousarray(x0, dtype=float)
        params = np.ascontiguousarray(params, dtype=float)
        n = len(self.state_labels)
        if x0.shape != (n,):
            raise ValueError(f"x0 has shape {x0.shape}; expected ({n},)")
        if params.shape != (len(self.param_names),):
            raise ValueError(f"params has shape {params.shape}; expected "
                             f"({len(self.param_names)},)")
        if times.ndim != 1 or times.size < 2 or np.any(np.diff(times) <= 0.0):
            raise ValueError("times must be a strictly increasing 1-D array of at least "
                             f"2 values, got shape {times.shape}")
        for label, value in (("rtol", rtol), ("atol", atol)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{label} = {value!r} must be a finite number > 0")
        if first_step is not None and not (math.isfinite(first_step) and first_step > 0):
            raise ValueError(f"first_step = {first_step!r} s must be a finite number > 0")
        if not (isinstance(max_steps, int) and max_steps > 0):
            raise ValueError(f"max_steps = {max_steps!r} must be an integer > 0")
        code, kept, t_stop, x_stop, counts, xs, steps = self.module.integrate(
            times, x0, params, float(rtol), float(atol),
            0.0 if first_step is None else float(first_step), int(max_steps),
            float(threshold), np.array(self.watched, dtype=np.int64))
        if code == CODE_COMPLETED:
            status, message = STATUS_COMPLETED, ""
        elif code == CODE_EVENT:
            status, message = STATUS_STOPPED, ""
        else:
            status = STATUS_FAILED
            message = (f"integration failed at t = {t_stop:.4f} s: "
                       f"{CODE_MESSAGES[code]}")
        return FastSolution(times[:kept].copy(), xs[:kept].T.copy(), status, float(t_stop),
                            x_stop.copy(), message, int(counts[0]), int(counts[1]),
                            int(counts[2]), int(counts[3]), steps)

    def trajectory(self, sol: FastSolution, params: np.ndarray,
                   x0: npt.ArrayLike) -> Trajectory:
        """The :class:`~ahv_analysis.controllers.trajectory.Trajectory` of a solution.

        Its steps are the accepted Rodas5P steps up to ``sol.t_stop``; between them the
        states are the solver's order-4 dense output, the outputs are computed from them.

        Parameters
        ----------
        sol : FastSolution
        params : ndarray
            The parameter vector of the run.
        x0 : ndarray
            Its initial state (the trajectory of a run without an accepted step).

        Returns
        -------
        Trajectory
            States and outputs at any time of the run.
        """
        n = len(self.state_labels)
        rec = np.ascontiguousarray(np.zeros((0, 2 + 5 * n)) if sol.steps is None
                                   else sol.steps)
        t_stop = float(sol.t_stop)
        inside = rec[:, 0] < t_stop - 1e-12 * max(1.0, abs(t_stop))
        times = np.append(rec[inside, 0], t_stop)
        states = np.column_stack([rec[inside, 2:2 + n].T, sol.state_stop])
        if rec.shape[0] == 0:
            times, states = np.array([t_stop]), np.asarray(x0, dtype=float)[:, None]

        def states_at(t: np.ndarray) -> np.ndarray:
            if rec.shape[0] == 0:
                return np.repeat(states, t.size, axis=1)
            out = np.empty((t.size, n))
            self.module.dense_many(rec, np.ascontiguousarray(t, dtype=float), out)
            return out.T

        return Trajectory(times, states, states_at,
                          lambda t, x: self.outputs_many(t, x, params),
                          self.state_labels, self.output_labels,
                          "Rodas5P dense output on the accepted steps, order 4")
