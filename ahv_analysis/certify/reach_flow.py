"""The reach set by the exact flow of the local linearisation (``docs/certificate-reach.md``).

The explicit step of :func:`ahv_analysis.certify.reach.reach` maps the generators by
``G + h J G``: for the pitch loop's fast, strongly non-normal mode (eigenvalues about
``-101 +/- 598j``, couplings up to ``9.3e4``) that map expands unless ``h`` is
microseconds, and the remainders pile up.  Here one step ``[t, t + h]`` is the
linearisation approach of CORA's ``nonlinearSys`` (Althoff 2008) with the linear part
solved exactly:

1. coordinates ``y = S (x - x0)`` (``S`` a fixed float matrix: the inverse of the real
   modal basis of the closed loop's Jacobian at the start ``x0``, so that the stiff
   oscillation is a decoupled 2x2 block and what is boxed in ``y`` does not smear it);
   ``T = S^-1`` enclosed by an ``arb_mat`` inverse; the coefficients are rows of their
   own (rate 0), never transformed;
2. at the centre ``c`` the float matrix ``A`` (midpoint of ``S J(c) T``), ``f_m``
   (midpoint of ``S f(c, t_k)``) and ``a_t`` (midpoint of ``S df/dt``) define
   ``w' = f_m + A (w - c) + a_t (t - t_k) + S u``; the Lagrange remainder ``u`` lies, on
   the a-priori box ``B`` of the step, in the box ``[-l, l]`` of ``x`` (mean value
   theorem in ``arb`` balls: states at the coefficients' box, then the coefficients at
   the centre), the thrust disturbance's spread ``df/dd`` times its half-width joins it;
3. ``exp`` of the augmented matrix ``[[A, a_t, f_m], [0, 0, 1], [0, 0, 0]]`` times ``h``
   (``arb_mat.exp``, rigorous) gives ``Phi = exp(A h)`` and the affine part; the same
   with the ball ``[0, h]`` encloses ``exp(A s)`` for every ``s`` in the step;
4. the input set ``U = S (diag(l) + df/dd r_d)`` enters the step as the generators
   ``h U`` and ``h^2/2 A U`` plus a box for the series' tail (``int_0^h exp(A(h - s))
   u(s) ds`` for any measurable ``u(s)`` in ``U``); the a-priori box ``B`` is the
   time-interval hull of all this, iterated until the remainder bounded on ``B`` is
   strictly below the one ``B`` was built with (then no solution leaves ``B``);
5. the end set: ``c' = c + v``, ``G' = Phi G`` (midpoint product plus the ball's radius
   and the rounding as a box), the input generators, the boxes; Girard's reduction of
   the non-coefficient generators (in ``y``).

Outputs (``delta_e``, ``v_Q_dot``, ...) over each step are bounded by the mean value
form on the time-interval zonotope (mapped to ``x``), intersected with their direct
ball evaluation on ``B``.  Every float product that matters is followed by a bound on
its rounding error; the soundness argument is written out in
``docs/certificate-reach.md``.
"""

from __future__ import annotations

import math
import time

import numpy as np
from flint import arb, arb_mat

from ahv_analysis.certify.interval import interval
from ahv_analysis.certify.reach_param import (_param_state_columns,
                                              _param_terms, param_setup)
from ahv_analysis.certify.zonotope import (_EPS, _UP, _gamma, _mat_mid_rad, _mid_rad_list,
                                           _product)

__all__ = ["FlowFrame", "modal_frame", "flow_reach", "param_setup"]

class FlowFrame:
    """The fixed coordinates ``y = S (x - origin)`` (``S`` float, ``T = S^-1`` in balls).

    ``origin`` (floats, the start) keeps ``y`` small, so that the radius of the enclosed
    ``T`` times ``|y|`` stays negligible against the states' own scales.
    """

    def __init__(self, s: np.ndarray, origin: np.ndarray | None = None):
        s = np.asarray(s, dtype=float)
        self.s = s
        self.origin = (np.zeros(s.shape[0]) if origin is None
                       else np.asarray(origin, dtype=float))
        t_ball = arb_mat(s.tolist()).inv()
        self.t_mid, self.t_rad = _mat_mid_rad(t_ball)
        if not np.all(np.isfinite(self.t_rad)):
            raise ArithmeticError("the coordinate change S is singular in ball arithmetic")

    def to_x(self, center: np.ndarray, gens: np.ndarray, box: np.ndarray):
        """``x = origin + T y`` of ``center + gens e + [-box, box]`` (state rows only).

        Returns ``(cx, gx, rx)``: every ``x`` lies in ``cx + gx e + [-rx, rx]``.
        """
        ty, ec = _product(self.t_mid, self.t_rad, center)
        cx = self.origin + ty
        ec = ec + 2 * _EPS * np.abs(cx)
        gx, eg = _product(self.t_mid, self.t_rad, gens) if gens.shape[1] else (
            np.zeros((len(center), 0)), np.zeros(len(center)))
        tabs = np.abs(self.t_mid) + self.t_rad
        rx = (ec + eg + (tabs @ box) * (1 + _gamma(len(box)))) * _UP + 1e-300
        return cx, gx, rx

    def to_y(self, center: np.ndarray, gens: np.ndarray, box: np.ndarray):
        """``y = S (x - origin)`` of ``center + gens e + [-box, box]``: ``(cy, gy, ry)``."""
        dx = center - self.origin
        cy, ec = _product(self.s, None, dx)
        ec = ec + (np.abs(self.s) @ (2 * _EPS * np.abs(dx))) * (1 + _gamma(len(dx)))
        gy, eg = _product(self.s, None, gens) if gens.shape[1] else (
            np.zeros((len(center), 0)), np.zeros(len(center)))
        ry = (ec + eg + (np.abs(self.s) @ box) * (1 + _gamma(len(box)))) * _UP + 1e-300
        return cy, gy, ry


def modal_frame(a: np.ndarray, origin: np.ndarray | None = None) -> FlowFrame:
    """The real modal basis of ``a`` (real parts and imaginary parts of its eigenvectors).

    Each column is scaled to unit length; ``S`` is the float inverse (any invertible ``S``
    is sound: only the tightness depends on it).
    """
    vals, vecs = np.linalg.eig(np.asarray(a, dtype=float))
    cols, skip = [], set()
    for i, lam in enumerate(vals):
        if i in skip:
            continue
        v = vecs[:, i]
        if abs(lam.imag) > 0:
            j = next(k for k in range(i + 1, len(vals)) if k not in skip
                     and abs(vals[k] - lam.conjugate()) <= 1e-9 * max(abs(lam), 1.0))
            skip.add(j)
            cols += [v.real / np.linalg.norm(v.real), v.imag / np.linalg.norm(v.imag)]
        else:
            cols.append(v.real / np.linalg.norm(v.real))
    t = np.array(cols).T
    return FlowFrame(np.linalg.inv(t), origin)


def _hull_x(frame, center, gens, box, n):
    """Interval hull in ``x`` of the ``y``-set: ``(lo, hi)`` of the state rows."""
    cx, gx, rx = frame.to_x(center[:n], gens[:n], box[:n])
    r = (np.abs(gx).sum(axis=1) * (1 + _gamma(gx.shape[1])) + rx) * _UP + 1e-300
    return cx - r, cx + r


def _balls(lo, hi):
    return [interval(a, b) for a, b in zip(lo, hi)]


def flow_reach(system, frame: FlowFrame, z0, t0: float, horizon: float, steps: int, *,
               max_generators: int = 80, outputs: bool = True, partial: bool = False,
               param: dict | None = None, schedule=None) -> dict:
    """Propagate ``z0`` (a :class:`~ahv_analysis.certify.reach.Zonotope` in ``(y, p)``).

    ``system`` is a :class:`~ahv_analysis.certify.reach.ReachSystem` in ``x`` (its states,
    then its parameters); ``frame`` the coordinates of the states.  Returns the same
    dictionary as :func:`ahv_analysis.certify.reach.reach` (``zonotope`` in ``(y, p)``,
    ``lo``/``hi`` and ``states`` in ``x``) plus ``remainder`` (the largest ``l`` per step).

    ``param`` (from :func:`param_setup`) keeps the coefficients' share of the Jacobian
    out of the remainder: the products ``e_i e_j`` of the coefficients' factors are then
    generator columns of their own, right after the coefficients' (``z0`` must carry
    them, zero at the start, and ``keep`` both), ``docs/certificate-reach.md``.
    With ``param["products"] = m > 0`` the products ``e_i f_k`` of the coefficients'
    factors with the free generators' factors ``f_k`` are kept too: the ``m`` largest
    become generator columns of their own each step (constant factors), the rest a box.

    ``schedule`` (optional) is a sequence of ``(duration, steps)`` segments that
    replaces the uniform ``steps`` (their durations must sum to ``horizon``): for
    example a fine step over the first milliseconds and a coarse one after.

    Raises
    ------
    ArithmeticError
        When a step has no finite enclosure (a law leaves its domain) or no a-priori
        box is found.
    """
    start = time.perf_counter()
    n, rows = len(system.states), len(system.rows)
    if schedule is None:
        schedule = [(float(horizon), int(steps))]
    starts, sizes = [], []
    seg_t = float(t0)
    for dur, cnt in schedule:
        hh = float(dur) / int(cnt)
        starts += [seg_t + j * hh for j in range(int(cnt))]
        sizes += [hh] * int(cnt)
        seg_t = seg_t + float(dur)
    h = sizes[0]
    z = z0
    names = system.output_names if outputs else []
    outs: dict[str, list] = {k: [] for k in names}
    boxes, times, rems = [], [], []
    ft_fn = _time_derivative(system)
    # inputs: f at their midpoints, their spread through b = df/du (mean value in u)
    u_mid, u_rad, wide = [], [], []
    for i, sym in enumerate(system.input_syms):
        lo_u, hi_u = map(float, system.inputs[sym])
        u_mid.append(0.5 * (lo_u + hi_u))
        u_rad.append(max(hi_u - u_mid[-1], u_mid[-1] - lo_u) * (1 + 2 * _EPS))
        if u_rad[-1] > 0:
            wide.append(i)
    u_balls = [interval(m - r, m + r) if r > 0 else arb(m) for m, r in zip(u_mid, u_rad)]
    u_point = [arb(m) for m in u_mid]
    u_r = np.array([u_rad[i] for i in wide])
    b_fn = _input_jacobian(system, wide)
    s_abs = np.abs(frame.s)
    t_abs = np.abs(frame.t_mid) + frame.t_rad

    def f_mid(balls, tb):
        return system._f(*balls, *u_point, tb)

    def jac_mid(balls, tb):
        return system._jac(*balls, *u_point, tb)

    ctx = {"ft_fn": ft_fn, "b_fn": b_fn, "u_point": u_point, "wide": wide,
           "u_balls": u_balls, "u_r": u_r,
           "s_abs": s_abs, "t_abs": t_abs, "f_mid": f_mid, "jac_mid": jac_mid,
           "max_generators": int(max_generators), "param": param}
    if param is not None:
        param["h_call"] = lambda balls, tb: param["h_fn"](*balls, *u_point, tb)
        param["hess_call"] = lambda balls, tb: param["hess_fn"](*balls, *u_point, tb)
    error = None
    # the true time: the exact sum of the steps' float lengths, kept as an arb ball (the
    # float starts t0 + j h only label the steps; their rounding is not the flow's time)
    t_true = arb(float(t0))
    for k in range(len(sizes)):
        t, h = starts[k], sizes[k]
        ctx["t_ball"] = t_true.union(t_true + arb(h))
        ctx["t_start"] = t_true.union(arb(t))   # the label and the true start, one ball
        t_true = t_true + arb(h)
        try:
            z, x_lo, x_hi, step_outs = _step(system, frame, z, t, h, k + 1 == len(sizes),
                                             t0 + horizon, ctx, names)
        except ArithmeticError as exc:
            if not partial:
                raise
            error = str(exc)
            break
        for name, bound in zip(names, step_outs):
            outs[name].append(bound)
        boxes.append(np.stack([x_lo, x_hi], axis=1))
        times.append(t)
        rems.append(ctx["last_remainder"])
    reached = (starts[len(times)] - t0) if error else float(horizon)
    lo, hi = _hull_x(frame, z.center, z.generators, np.zeros(rows), n)
    return {"zonotope": z, "lo": lo, "hi": hi, "times": np.array(times),
            "outputs": {k: np.array(v).reshape(-1, 2) for k, v in outs.items()},
            "states": np.array(boxes).reshape(-1, n, 2), "remainder": np.array(rems),
            "error": error, "reached": reached, "step_s": h,
            "wall_time_s": time.perf_counter() - start}


def _step(system, frame, z, t, h, last, t_end, ctx, names):
    """One validated step ``[t, t + h]``: ``(zonotope at t + h, x_lo, x_hi, outputs)``."""
    from ahv_analysis.certify.zonotope import Zonotope, _mean_value

    n, rows = len(system.states), len(system.rows)
    q = rows - n
    size = rows + 2          # (w - c, tau = t - t_k, 1)
    h_ball, span = arb(h), interval(0.0, h)
    ft_fn, b_fn, wide = ctx["ft_fn"], ctx["b_fn"], ctx["wide"]
    u_balls, u_r, s_abs, t_abs = ctx["u_balls"], ctx["u_r"], ctx["s_abs"], ctx["t_abs"]
    f_mid, jac_mid, u_point = ctx["f_mid"], ctx["jac_mid"], ctx["u_point"]
    step_outs = []
    t_ball = ctx.get("t_ball") or (interval(t, t + h) if not last else interval(t, t_end))
    c, g = z.center, z.generators
    # --- linearisation at the centre (in x), then in y ------------------------------
    cx, _, rcx = frame.to_x(c[:n], np.zeros((n, 0)), np.zeros(n))
    c_balls = _balls(cx - rcx, cx + rcx) + [arb(float(v)) for v in c[n:]]
    fcm, fcr = _mid_rad_list(f_mid(c_balls, ctx.get("t_start") or arb(t)))
    ftm, ftr = _mid_rad_list(ft_fn(c_balls, u_point, t_ball))
    jm, jr = _mid_rad_list(jac_mid(c_balls, t_ball))
    if not (np.all(np.isfinite(fcr)) and np.all(np.isfinite(jr))
            and np.all(np.isfinite(ftr))):
        raise ArithmeticError(f"the step at t = {t:.6g} s has no finite linearisation")
    jx = jm.reshape(n, rows)
    sj = frame.s @ jx
    a_top = np.hstack([sj[:, :n] @ frame.t_mid, sj[:, n:]])
    # |S jx T - A| (rounding of the two products and T's radius), per column
    sj_abs = s_abs @ np.abs(jx)
    k0 = np.hstack([_gamma(n) * 2 * sj_abs[:, :n] @ t_abs + sj_abs[:, :n] @ frame.t_rad,
                    _gamma(n) * sj_abs[:, n:]]) * _UP
    fm, fm_err = _product(frame.s, None, fcm)
    at, at_err = _product(frame.s, None, ftm)
    aug = np.zeros((size, size))
    aug[:n, :rows] = a_top
    aug[:n, rows] = at
    aug[:n, -1] = fm
    aug[rows, -1] = 1.0
    maug = arb_mat(aug.tolist())
    e_end = _mat_mid_rad((maug * h_ball).exp())
    e_all = _mat_mid_rad((maug * span).exp())
    ayy = a_top[:, :n]
    mabs = arb_mat((np.abs(ayy) * h).tolist())
    tail_m, tail_r = _mat_mid_rad(mabs.exp())
    # sum_{i >= 2} M^i / (i + 1)! <= (exp(M) - I - M) / 3 for M = h |A| >= 0
    tail = np.maximum(tail_m + tail_r - np.eye(n) - np.abs(ayy) * h, 0.0) / 3 * _UP
    if not all(np.all(np.isfinite(e[1])) for e in (e_end, e_all)) or not np.all(
            np.isfinite(tail)):
        raise ArithmeticError(f"the step at t = {t:.6g} s: exp(A h) is not finite")
    phi_m, phi_r = e_end[0][:n, :rows], e_end[1][:n, :rows]
    v_m, v_r = e_end[0][:n, -1], e_end[1][:n, -1]
    et_m, et_r = e_all[0][:n, :rows], e_all[1][:n, :rows]
    vt_m, vt_r = e_all[0][:n, -1], e_all[1][:n, -1]
    sup_e = (np.abs(et_m[:, :n]) + et_r[:, :n]) * _UP
    # --- the linear flow over the step (time-interval set, in y) --------------------
    gt, et_err = _product(et_m, et_r, g)
    base_center = c + np.concatenate([vt_m, np.zeros(q)])
    offset = np.abs(vt_m) * _UP
    bc_m = (_mid_rad_list(b_fn(c_balls, u_balls, t_ball))[0].reshape(n, len(wide))
            if wide else np.zeros((n, 0)))
    # the coefficients' columns of the remainder: along the path x fixed at the centre,
    # p from p_c to p, so J_p is needed at (c, P) only (exact for f affine in p)
    p_rad = (np.abs(g[n:]).sum(axis=1) * (1 + _gamma(g.shape[1]))) * _UP
    p_box = _balls(c[n:] - p_rad, c[n:] + p_rad)
    jp_m, jp_r = _mid_rad_list(jac_mid(c_balls[:n] + p_box, t_ball))
    jp_dev = (np.abs(jp_m.reshape(n, rows) - jx) + jp_r.reshape(n, rows))[:, n:]
    par = ctx.get("param")
    if par is not None:
        pq = _param_terms(system, frame, c_balls, g, ayy, tail, h, t_ball, jac_mid, par)
        pq["jr"] = jr.reshape(n, rows)
    # --- the remainder l_x (a box in x) and the small y-box s_y, iterated ------------
    ell = np.zeros(n)
    sy = np.zeros(n)
    for _ in range(40):
        # the input set U_x = diag(l_x) + b_m du, in y, and its share of the step:
        # int_0^h exp(A (h - s)) u(s) ds in h U + h^2/2 A U + tail (U convex, sym.)
        ux = np.hstack([np.diag(ell), bc_m * u_r]) if wide else np.diag(ell)
        uy, uy_err = _product(frame.s, None, ux)
        g1 = h * uy
        g2, g2_err = _product(ayy * (h * h / 2), None, uy)
        uy_abs = (np.abs(uy).sum(axis=1) + uy_err) * _UP
        in_box = (h * (tail @ uy_abs + sup_e @ uy_err) + g2_err + h * (sup_e @ sy)
                  + 4 * _EPS * (np.abs(g1).sum(axis=1))) * (1 + _gamma(n)) * _UP
        u_gen = np.hstack([g1, g2])
        if par is not None:     # the products e_i e_j over the step, as fresh factors
            u_gen = np.hstack([u_gen, pq["p1"], pq["p2"], pq["cols1"], pq["cols2"]])
            in_box = in_box + pq["in_box"]
        gt_full = np.vstack([np.hstack([gt, u_gen]),
                             np.hstack([g[n:], np.zeros((q, u_gen.shape[1]))])])
        box_b = np.concatenate([et_err + vt_r + in_box, np.zeros(q)])
        rb = (np.abs(gt_full).sum(axis=1) * (1 + _gamma(gt_full.shape[1])) + box_b) * _UP
        x_lo, x_hi = _hull_x(frame, base_center, gt_full, box_b, n)
        p_lo, p_hi = base_center[n:] - rb[n:], base_center[n:] + rb[n:]
        b_balls = _balls(x_lo, x_hi) + _balls(p_lo, p_hi)
        jb = jac_mid(b_balls, t_ball)
        if not all(v.is_finite() for v in jb):
            raise ArithmeticError(f"the step at t = {t:.6g} s has no finite enclosure")
        jbm, jbr = _mid_rad_list(jb)
        kabs = np.abs(jbm.reshape(n, rows) - jx) + jbr.reshape(n, rows)
        dist_x = np.maximum(x_hi - cx, cx - x_lo) + rcx
        if par is not None:
            # J_x(xi, p) = J_x(xi, p_c) + sum_i e_i r_i H_i(xi) (f affine in p): the
            # state columns at p_c, the coefficients' share structured (_param_terms)
            kabs[:, :n], pq["ell_extra"] = _param_state_columns(
                b_balls, c, t_ball, par, pq, gt_full, base_center, box_b, t_abs, g, n,
                dist_x)
        kabs[:, n:] = jp_dev
        kabs = kabs * (1 + 2 * _EPS)
        dist = np.concatenate([dist_x, rb[n:]]) * _UP
        ell_new = fcr + ftr * h + (kabs @ dist) * (1 + _gamma(rows))
        if par is not None:
            ell_new = ell_new + pq["ell_extra"]
        if wide:
            bb = b_fn(b_balls, u_balls, t_ball)
            if not all(v.is_finite() for v in bb):
                raise ArithmeticError(f"the step at t = {t:.6g} s: df/du is not finite")
            bbm, bbr = _mid_rad_list(bb)
            dev = np.abs(bbm.reshape(n, len(wide)) - bc_m) + bbr.reshape(n, len(wide))
            ell_new = ell_new + (dev @ u_r) * (1 + _gamma(len(wide)))
        ell_new = ell_new * _UP + 1e-300
        dist_y = np.concatenate([rb[:n] + offset, rb[n:]])
        sy_new = (fm_err + at_err * h + (k0 @ dist_y) * (1 + _gamma(rows))) * _UP + 1e-300
        if par is not None:
            sy_new = sy_new + pq["sy"]
        if np.all(ell_new * (1 + 1e-9) < ell) and np.all(sy_new * (1 + 1e-9) < sy):
            break
        ell = np.maximum(ell, 1.25 * ell_new + 1e-15 * np.abs(cx))
        sy = np.maximum(sy, 1.25 * sy_new)
    else:
        raise ArithmeticError(f"no a-priori box of the step at t = {t:.6g} s "
                              "(take a smaller step)")
    ctx["last_remainder"] = float(np.max(ell))
    # --- outputs over the step: mean value on the time-interval zonotope, in x -------
    if names:
        gx_c, gx, rx = frame.to_x(base_center[:n], gt_full[:n], box_b[:n])
        zx = Zonotope(np.concatenate([gx_c, base_center[n:]]),
                      np.vstack([gx, gt_full[n:]]), q).add_box(
            np.concatenate([rx, box_b[n:]]))
        wlo, whi = zx.hull()
        cen = [arb(float(v)) for v in zx.center]
        omid, olin, orem = _mean_value(system._out(*cen, *u_balls, t_ball),
                                       system._out_jac(*_balls(wlo, whi), *u_balls,
                                                       t_ball), zx,
                                       len(names), rows)
        direct = system._out(*b_balls, *u_balls, t_ball)
        spread = np.abs(olin).sum(axis=1) * (1 + _gamma(zx.generators.shape[1])) + orem
        for i in range(len(names)):
            lo_o = omid[i] - spread[i] * _UP
            hi_o = omid[i] + spread[i] * _UP
            d = direct[i]
            if d.is_finite():
                lo_o = max(lo_o, math.nextafter(float(d.lower()), -math.inf))
                hi_o = min(hi_o, math.nextafter(float(d.upper()), math.inf))
            step_outs.append((lo_o, hi_o))
    # --- the end of the step --------------------------------------------------------
    g_new, g_err = _product(phi_m, phi_r, g)
    c_new = c.copy()
    c_new[:n] = c[:n] + v_m
    c_err = v_r + 2 * _EPS * (np.abs(c[:n]) + np.abs(v_m)) + 1e-300
    end_box = (g_err + c_err + in_box) * _UP
    if par is not None:
        # the products e_i e_j are constant factors: their share of the step joins their
        # own (never reduced) columns; the fresh time-interval copies are dropped
        k1, kq = par["npar"], par["npar"] + par["nq"]
        g_new[:, k1:kq] = g_new[:, k1:kq] + pq["cols_end"]
        u_gen = np.hstack([u_gen[:, :u_gen.shape[1] - 2 * par["nq"] - 2 * pq["p1"].shape[1]],
                           pq["p_end"]])
        end_box = end_box + pq["end_err"] * _UP
    g_end = np.vstack([np.hstack([g_new, u_gen]),
                       np.hstack([g[n:], np.zeros((q, u_gen.shape[1]))])])
    z = Zonotope(c_new, g_end, z.keep).add_box(np.concatenate([end_box, np.zeros(q)]))
    z = z.reduce(ctx["max_generators"])
    return z, x_lo, x_hi, step_outs


def _input_jacobian(system, wide):
    """``df/du`` for the inputs ``wide`` (indices), compiled for balls (cached)."""
    import sympy as sp

    from ahv_analysis.certify.interval import compile_arb

    if not wide:
        return None
    key = tuple(wide)
    cache = system.__dict__.setdefault("_flow_input_jac", {})
    if key not in cache:
        syms = [system.input_syms[i] for i in wide]
        exprs = [sp.diff(r, u) for r in system.rates for u in syms]
        fn = compile_arb(exprs, system.rows + system.input_syms + [system.t])
        cache[key] = lambda balls, ub, tb: fn(*balls, *ub, tb)
    return cache[key]


def _time_derivative(system):
    """``df/dt`` (the laws' time-varying bounds), compiled for balls (cached)."""
    import sympy as sp

    from ahv_analysis.certify.interval import compile_arb

    cache = system.__dict__
    if "_flow_time_derivative" not in cache:
        exprs = [sp.diff(r, system.t) for r in system.rates]
        fn = compile_arb(exprs, system.rows + system.input_syms + [system.t])
        cache["_flow_time_derivative"] = lambda balls, ub, tb: fn(*balls, *ub, tb)
    return cache["_flow_time_derivative"]
