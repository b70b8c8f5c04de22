"""LQR with integral action on the trim linearisation: the linear baseline.

The controller most engineers would try first.  Two decentralised LQR designs at one
trim point (by default the scenario's initial trim), each a drop-in block with the
inputs of the paper's block of the same name:

* ``velocity``: design model ``e_V_dot = b Phi`` (row ``V`` of the linearisation;
  ``dV_dot/dV = 0`` at a trim because thrust and drag both scale with ``qbar``) with the
  integral ``z_V = int (V - V_ref) dt``; law ``Phi_com = Phi_0 - K_V [e_V, z_V]``.
  The FER saturates in the scenario (thermal choking); the integral is plain by
  default (the velocity governor (14) then lowers ``V_ref`` as the command winds up),
  and ``anti_windup_s`` adds the usual back-calculation
  ``z_V_dot = e_V + (Phi_com - Phi) / (k_z T_aw)`` with the applied FER ``Phi``.  On
  the paper's scenario the back-calculation made the velocity bound worse, not better
  (nominal ``max |e_V| / beta_V`` 96.7 with ``T_aw = 1 s`` against 29.9 without): it
  keeps ``Phi_com`` near the limit, so the governor hardly lowers ``V_ref``.
* ``altitude``: design model ``(gamma, alpha, Q)`` of the linearisation with the four
  elastic states residualised (quasi-static deflection) and ``V``, ``h`` held, plus
  ``z_gamma = int (gamma - gamma_ref) dt``; law
  ``[delta_c, delta_e] = u_0 - K_h [e_gamma, alpha - alpha_0, Q, z_gamma]``.

The weights follow Bryson's rule (``Q = diag(1/x_max^2)``, ``R = diag(1/u_max^2)``) with
the maxima of :class:`LQRWeights`.  The design guarantee is the stability of the
linear closed loop at the design point; :func:`linear_closed_loop` checks it on the
*assembled nonlinear closed loop* (all blocks, elastic modes, governors), linearised by
central differences, so the decentralised design is checked against the couplings it
ignores.

The velocity block also outputs ``thetaphi_psi``, the nominal model's ``dV_dot/dPhi``
at the current ``alpha`` and ``qbar``, because the paper's velocity governor (14), which
stays in the loop, needs it to lower ``V_ref`` while the FER is saturated (it then acts
as the anti-windup of ``z_V``).

The LQR blocks output the errors, their prescribed bounds and normalized errors
(``e_V``, ``beta_V``, ``e_V_nor``, ``e_gamma``, ``beta_gamma``, ``e_gamma_nor``,
``alpha_nom``, ``alpha_lo``, ``alpha_hi``) under the paper's names; the diagnostics of
the paper's back-stepping (``e_alpha``, ``e_Q``, ``v_alpha``, ``v_Q``, their bounds) and
the estimate ``theta_hat`` have no counterpart here and are absent.  Run through
:func:`~ahv_analysis.simulation.reference.simulate`, whose bound monitor stops a run
when a normalized error reaches 0.999, a run of these blocks ends at its first breach
of a prescribed bound; the comparison (:mod:`ahv_analysis.comparison.runs`) integrates
them without the monitor, since a linear law stays defined beyond the bounds.

The design model is the toolkit's trim linearisation
(:func:`ahv_analysis.analysis.linearize.linearize_at_trim`, scaled central difference).
"""

import dataclasses
import math

import control as ct
import numpy as np

from ahv_analysis.analysis.linearize import linearize_at_trim
from ahv_analysis.analysis.trim import find_trim
from ahv_analysis.forms import ControllerForm, block_from_form
from ahv_analysis.controllers import laws
from ahv_analysis.controllers.blocks import VELOCITY_INPUTS
from ahv_analysis.controllers.performance import bound
from ahv_analysis.model.dynamics import INPUTS, STATES
from ahv_analysis.model.parameters import load_parameters
from ahv_analysis.model.plant import plant_params
from ahv_analysis.controllers.scenario import controller_params

__all__ = ["LQRWeights", "LQRDesign", "LinearClosedLoop", "design_lqr", "lqr_forms",
           "lqr_blocks", "linear_closed_loop", "LQR_VELOCITY_OUTPUTS",
           "LQR_ALTITUDE_OUTPUTS"]

LQR_VELOCITY_OUTPUTS = ("Phi_com", "thetaphi_psi", "e_V", "beta_V", "e_V_nor")
LQR_ALTITUDE_OUTPUTS = ("delta_c", "delta_e", "e_gamma", "e_gamma_nor", "beta_gamma",
                        "alpha_nom", "alpha_lo", "alpha_hi")
_ALTITUDE_INPUTS = ("gamma", "gamma_ref", "alpha", "Q")
_CONTROLS = ("Phi_com", "delta_c", "delta_e")
_RIGID = ("gamma", "alpha", "Q")
_ELASTIC = ("eta1", "eta1_dot", "eta2", "eta2_dot")


@dataclasses.dataclass(frozen=True)
class LQRWeights:
    """Largest acceptable values for Bryson's rule (defaults: the scenario's scales).

    Parameters
    ----------
    e_V : float
        Velocity error [ft/s] (default 4: the final bound ``varpi_V,inf``).
    z_V : float
        Integral of the velocity error [ft].
    Phi : float
        FER deviation from trim [-].
    e_gamma_deg : float
        FPA error [deg] (default 0.2: the final bound ``varpi_gamma,inf``).
    alpha_deg : float
        AoA deviation from trim [deg].
    Q_degps : float
        Pitch rate [deg/s].
    z_gamma_deg_s : float
        Integral of the FPA error [deg s].
    delta_c_deg, delta_e_deg : float
        Surface deviations from trim [deg].
    """

    e_V: float = 4.0
    z_V: float = 4.0
    Phi: float = 0.1
    e_gamma_deg: float = 0.2
    alpha_deg: float = 1.0
    Q_degps: float = 2.0
    z_gamma_deg_s: float = 1.0
    delta_c_deg: float = 5.0
    delta_e_deg: float = 5.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or not value > 0.0:
                raise ValueError(f"LQRWeights {f.name} = {value!r} must be a finite "
                                 "number > 0")


@dataclasses.dataclass(frozen=True)
class LQRDesign:
    """The two LQR designs at one trim point.

    Attributes
    ----------
    trim : TrimResult
        Design point (nominal model).
    A, B : ndarray
        Plant linearisation, states :data:`~ahv_analysis.model.dynamics.STATES`,
        inputs ``(Phi_com, delta_c, delta_e)``.
    velocity_model, altitude_model : control.StateSpace
        The augmented design models (states ``e_V, z_V`` and
        ``e_gamma, alpha, Q, z_gamma``).
    K_velocity : ndarray, shape (1, 2)
        Gain on ``[e_V, z_V]`` [1/(ft/s), 1/ft].
    K_altitude : ndarray, shape (2, 4)
        Gain on ``[e_gamma, alpha - alpha_0, Q, z_gamma]`` (rad, rad/s, rad s).
    velocity_poles, altitude_poles : ndarray
        Closed-loop eigenvalues of each design model [1/s].
    weights : LQRWeights
    """

    trim: object
    A: np.ndarray
    B: np.ndarray
    velocity_model: object
    altitude_model: object
    K_velocity: np.ndarray
    K_altitude: np.ndarray
    velocity_poles: np.ndarray
    altitude_poles: np.ndarray
    weights: LQRWeights


@dataclasses.dataclass(frozen=True)
class LinearClosedLoop:
    """The assembled closed loop linearised at its initial state.

    Attributes
    ----------
    A : ndarray
        Jacobian of the closed-loop right-hand side at ``(t, x0)``.
    states : tuple of str
        State names of the interconnection.
    poles : ndarray
        Eigenvalues of ``A`` [1/s].
    max_real_part : float
        Largest real part of the poles [1/s] (< 0: asymptotically stable).
    """

    A: np.ndarray
    states: tuple
    poles: np.ndarray
    max_real_part: float

    @property
    def stable(self):
        """Every pole in the open left half-plane."""
        return bool(self.max_real_part < 0.0)


def design_lqr(scenario, *, weights=None, V=None, h=None):
    """LQR designs for ``scenario`` at a trim point.

    Parameters
    ----------
    scenario : Scenario
        Supplies the parameter set, the choking model and (by default) the design
        point ``(V0, h0, gamma0, alpha0)``.
    weights : LQRWeights, optional
    V : float, optional
        Design velocity [ft/s] (default ``scenario.V0``).
    h : float, optional
        Design altitude [ft] (default ``scenario.h0``).

    Returns
    -------
    LQRDesign
    """
    weights = LQRWeights() if weights is None else weights
    if not isinstance(weights, LQRWeights):
        raise TypeError(f"weights must be an LQRWeights, got {type(weights).__name__}")
    nominal = load_parameters(scenario.params)
    choking = scenario.choking_model
    c = plant_params(nominal, choking=choking)
    V = scenario.V0 if V is None else float(V)
    h = scenario.h0 if h is None else float(h)
    trim = find_trim(V, h, math.radians(scenario.gamma0_deg),
                     alpha=math.radians(scenario.alpha0_deg), params=c)
    lin = linearize_at_trim(trim)
    A = np.asarray(lin.A, dtype=float)
    B = np.asarray(lin.B, dtype=float)[:, [INPUTS.index(k) for k in _CONTROLS]]

    iv = STATES.index("V")
    av = np.array([[A[iv, iv], 0.0], [1.0, 0.0]])
    bv = np.array([[B[iv, 0]], [0.0]])
    velocity_model = ct.ss(av, bv, np.eye(2), np.zeros((2, 1)), states=["e_V", "z_V"],
                           inputs=["Phi_com"], outputs=["e_V", "z_V"])
    qv = np.diag([1.0 / weights.e_V ** 2, 1.0 / weights.z_V ** 2])
    rv = np.array([[1.0 / weights.Phi ** 2]])
    K_v, _, poles_v = ct.lqr(av, bv, qv, rv)

    r = [STATES.index(k) for k in _RIGID]
    f = [STATES.index(k) for k in _ELASTIC]
    surfaces = [1, 2]
    Aff = A[np.ix_(f, f)]
    Ar = A[np.ix_(r, r)] - A[np.ix_(r, f)] @ np.linalg.solve(Aff, A[np.ix_(f, r)])
    Br = B[np.ix_(r, surfaces)] - A[np.ix_(r, f)] @ np.linalg.solve(
        Aff, B[np.ix_(f, surfaces)])
    aa = np.zeros((4, 4))
    aa[:3, :3] = Ar
    aa[3, 0] = 1.0
    ba = np.zeros((4, 2))
    ba[:3] = Br
    altitude_model = ct.ss(aa, ba, np.eye(4), np.zeros((4, 2)),
                           states=["e_gamma", "alpha", "Q", "z_gamma"],
                           inputs=["delta_c", "delta_e"],
                           outputs=["e_gamma", "alpha", "Q", "z_gamma"])
    d = math.radians
    qa = np.diag([1.0 / d(weights.e_gamma_deg) ** 2, 1.0 / d(weights.alpha_deg) ** 2,
                  1.0 / d(weights.Q_degps) ** 2, 1.0 / d(weights.z_gamma_deg_s) ** 2])
    ra = np.diag([1.0 / d(weights.delta_c_deg) ** 2, 1.0 / d(weights.delta_e_deg) ** 2])
    K_a, _, poles_a = ct.lqr(aa, ba, qa, ra)
    return LQRDesign(trim, A, B, velocity_model, altitude_model, np.asarray(K_v),
                     np.asarray(K_a), np.asarray(poles_v), np.asarray(poles_a), weights)


def lqr_forms(design, scenario, *, anti_windup_s=None):
    """The two LQR blocks in ops-generic form (:class:`ControllerForm`).

    Parameters
    ----------
    design : LQRDesign
    scenario : Scenario
        Supplies the performance functions reported beside the errors and the
        nominal ``Theta_Phi`` of ``thetaphi_psi``.
    anti_windup_s : float or None, optional
        Tracking time constant ``T_aw`` of the FER integral's anti-windup [s], > 0;
        ``None`` for a plain integral.

    Returns
    -------
    dict of str to ControllerForm
        ``{"velocity": ..., "altitude": ...}``.
    """
    if anti_windup_s is not None and not (
            isinstance(anti_windup_s, (int, float)) and not isinstance(anti_windup_s, bool)
            and math.isfinite(anti_windup_s) and anti_windup_s > 0.0):
        raise ValueError(f"anti_windup_s = {anti_windup_s!r} must be a finite number > 0 "
                         "or None")
    nominal = load_parameters(scenario.params)
    ctl = controller_params(scenario, nominal)
    vel, alt = ctl["velocity"], ctl["altitude"]
    trim = design.trim
    pv = {"lqv_Phi0": trim.Phi, "lqv_k_e": float(design.K_velocity[0, 0]),
          "lqv_k_z": float(design.K_velocity[0, 1]), "lqv_mass": nominal["mass"],
          "lqv_S": nominal["S"], "lqv_w0": vel["vel_beta_V_w0"],
          "lqv_winf": vel["vel_beta_V_winf"], "lqv_tau": vel["vel_beta_V_tau"],
          "lqv_aw_gain": 0.0 if anti_windup_s is None
          else 1.0 / (float(design.K_velocity[0, 1]) * anti_windup_s)}
    for i, value in enumerate(ctl["theta_phi0"]):
        pv[f"lqv_thetaphi_{i}"] = value
    pa = {"lqa_dc0": trim.delta_c, "lqa_de0": trim.delta_e, "lqa_alpha0": trim.alpha}
    for i, row in enumerate(("dc", "de")):
        for j, col in enumerate(("eg", "alpha", "Q", "z")):
            pa[f"lqa_k_{row}_{col}"] = float(design.K_altitude[i, j])
    for key in ("beta_gamma_w0", "beta_gamma_winf", "beta_gamma_tau", "beta_alpha_w0",
                "beta_alpha_winf", "beta_alpha_tau", "alpha_nom_a", "alpha_nom_b",
                "alpha_nom_rate"):
        pa[f"lqa_{key}"] = alt[f"alt_{key}"]
    point = {"t": 1.0, "z_V": 0.0, "z_gamma": 0.0, "V": trim.V, "V_ref": trim.V + 1.0,
             "V_des_dot": 0.0, "V_adj": 0.0, "gamma": trim.gamma, "gamma_ref": 1e-3,
             "alpha": trim.alpha, "delta_c": trim.delta_c, "delta_e": trim.delta_e,
             "qbar": trim.signals["qbar"], "Phi": trim.Phi, "Q": 0.0}
    velocity = ControllerForm(
        name="velocity", inputs=VELOCITY_INPUTS, states=("z_V",),
        outputs=LQR_VELOCITY_OUTPUTS, control_outputs=("Phi_com", "thetaphi_psi"),
        evaluate=_velocity_evaluate, params=pv,
        model_knowledge=("trim FER", "dV_dot/dPhi of the trim linearisation",
                         "nominal Theta_Phi, mass, S (thetaphi_psi for the governor)"),
        positive_inputs=("qbar",), sample_point=point)
    altitude = ControllerForm(
        name="altitude", inputs=_ALTITUDE_INPUTS, states=("z_gamma",),
        outputs=LQR_ALTITUDE_OUTPUTS, control_outputs=("delta_c", "delta_e"),
        evaluate=_altitude_evaluate, params=pa,
        model_knowledge=("trim surfaces and AoA",
                         "rigid (gamma, alpha, Q) linearisation, elastic modes "
                         "residualised"),
        sample_point=point)
    return {"velocity": velocity, "altitude": altitude}


def lqr_blocks(design, scenario, *, anti_windup_s=None):
    """The LQR ``velocity`` and ``altitude`` blocks for ``replace=`` (see :func:`lqr_forms`)."""
    forms = lqr_forms(design, scenario, anti_windup_s=anti_windup_s)
    return {name: block_from_form(form) for name, form in forms.items()}


def linear_closed_loop(closed_loop, *, t=0.0):
    """Linearise an assembled closed loop at its initial state by central differences.

    Parameters
    ----------
    closed_loop : ClosedLoop
        From :func:`ahv_analysis.controllers.closedloop.build_closed_loop`; its
        initial state should be a trim of the plant (the scenario's start).
    t : float, optional
        Time of the linearisation [s].

    Returns
    -------
    LinearClosedLoop
    """
    system = closed_loop.system
    x0 = np.asarray(closed_loop.x0, dtype=float)
    n = x0.size
    u = np.zeros(system.ninputs)
    A = np.zeros((n, n))
    for i in range(n):
        step = 1e-6 * max(1.0, abs(x0[i]))
        xp, xm = x0.copy(), x0.copy()
        xp[i] += step
        xm[i] -= step
        A[:, i] = (np.asarray(system.dynamics(t, xp, u)) -
                   np.asarray(system.dynamics(t, xm, u))) / (2.0 * step)
    poles = np.linalg.eigvals(A)
    return LinearClosedLoop(A, tuple(system.state_labels), poles,
                            float(np.max(poles.real)))


def _velocity_evaluate(t, x, u, p, ops):
    V, V_ref, _, _, _, alpha, dc, de, qbar, Phi = u
    e_V = V - V_ref
    Phi_com = p["lqv_Phi0"] - p["lqv_k_e"] * e_V - p["lqv_k_z"] * x[0]
    z_rate = e_V + p["lqv_aw_gain"] * (Phi_com - Phi)
    _, psi_phi = laws.velocity_regressors(alpha, dc, de, qbar, p["lqv_mass"], p["lqv_S"],
                                          ops)
    thetaphi_psi = sum(p[f"lqv_thetaphi_{i}"] * reg for i, reg in enumerate(psi_phi))
    beta = bound(t, p["lqv_w0"], p["lqv_winf"], p["lqv_tau"], ops)
    return (z_rate,), {"Phi_com": Phi_com, "thetaphi_psi": thetaphi_psi, "e_V": e_V,
                    "beta_V": beta, "e_V_nor": e_V / beta}


def _altitude_evaluate(t, x, u, p, ops):
    gamma, gamma_ref, alpha, Q = u
    e_g = gamma - gamma_ref
    dev = (e_g, alpha - p["lqa_alpha0"], Q, x[0])
    cols = ("eg", "alpha", "Q", "z")
    delta_c = p["lqa_dc0"] - sum(p[f"lqa_k_dc_{k}"] * v for k, v in zip(cols, dev))
    delta_e = p["lqa_de0"] - sum(p[f"lqa_k_de_{k}"] * v for k, v in zip(cols, dev))
    b_g, b_a = (bound(t, p[f"lqa_beta_{loop}_w0"], p[f"lqa_beta_{loop}_winf"],
                      p[f"lqa_beta_{loop}_tau"], ops) for loop in ("gamma", "alpha"))
    a_nom, _ = laws.alpha_nominal(t, p, ops, prefix="lqa_")
    return (e_g,), {"delta_c": delta_c, "delta_e": delta_e, "e_gamma": e_g,
                    "e_gamma_nor": e_g / b_g, "beta_gamma": b_g, "alpha_nom": a_nom,
                    "alpha_lo": a_nom - b_g - b_a,
                    "alpha_hi": a_nom + b_g + b_a}
