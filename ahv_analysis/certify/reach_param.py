"""The coefficients kept structured in the reach set's step (method ``"param"``).

The parts of :func:`ahv_analysis.certify.reach_flow.flow_reach`'s step that keep the
coefficients' share of the Jacobian, and the products of the coefficients' factors with
each other and with the free generators, as generator columns instead of the box
remainder (after CORA's ``nonlinParamSys``); the method and its soundness argument are
in ``docs/certificate-reach.md``.
"""

from __future__ import annotations

import numpy as np
from flint import arb

from ahv_analysis.certify.zonotope import _EPS, _UP, _gamma, _mid_rad_list, _product

__all__ = ["param_setup", "mats_free"]


# --- the coefficients kept structured (method "param", docs/certificate-reach.md) --------
def param_setup(system) -> dict:
    """Check that the rates are affine in the coefficients; the products' layout.

    ``f(x, p) = f(x, p_c) + sum_i (p_i - p_ci) f_i(x)`` holds when no ``df/dp_i`` contains
    a coefficient (checked on the expressions: sufficient, not necessary).  The
    products ``e_i e_j`` (``i <= j``) of the coefficients' factors get their own
    generator columns, right after the coefficients' own.

    Raises
    ------
    ValueError
        When a rate is not affine in the coefficients.
    """
    import sympy as sp

    from ahv_analysis.certify.interval import compile_arb

    key = (tuple(system.rates), tuple(system.states), tuple(system.parameters),
           tuple(system.input_syms))
    if key in _PARAM_CACHE:
        return dict(_PARAM_CACHE[key])
    params = list(system.parameters)
    pset = set(params)
    dfdp = []
    for r in system.rates:
        row = []
        for p in params:
            d = sp.sympify(r).diff(p)
            if d.free_symbols & pset:
                raise ValueError(f"the rates are not affine in {p}: method 'param' needs "
                                 "f affine in the coefficients")
            row.append(d)
        dfdp.append(row)
    npar = len(params)
    pairs = [(i, j) for i in range(npar) for j in range(i, npar)]
    # H_i = d f_i / dx (f_i = df/dp_i, free of p), entry (i, k, j) = d f_i[k] / d x_j
    exprs = [dfdp[k][i].diff(xj) for i in range(npar) for k in range(len(system.rates))
             for xj in system.states]
    args = system.rows + system.input_syms + [system.t]
    h_fn = compile_arb(exprs, args)
    # the states' Hessian of each rate (a <= b), for the second-order term in x
    n = len(system.states)
    hess = []
    for r in system.rates:
        for a in range(n):
            da = sp.sympify(r).diff(system.states[a])
            hess += [da.diff(system.states[b]) for b in range(a, n)]
    _PARAM_CACHE[key] = {"npar": npar, "pairs": pairs, "nq": len(pairs), "h_fn": h_fn,
                         "hess_fn": compile_arb(hess, args)}
    return dict(_PARAM_CACHE[key])


_PARAM_CACHE: dict = {}     # param_setup per system (the pieces of a split share it)


def _hessians(values, n):
    """Float midpoints and radii ``(n, n, n)`` of the packed Hessians (``a <= b``)."""
    m, r = _mid_rad_list(values)
    hm, hr = np.zeros((n, n, n)), np.zeros((n, n, n))
    idx = 0
    for k in range(n):
        for a in range(n):
            for b in range(a, n):
                hm[k, a, b] = hm[k, b, a] = m[idx]
                hr[k, a, b] = hr[k, b, a] = r[idx]
                idx += 1
    return hm, hr


def _param_terms(system, frame, c_balls, g, ayy, tail, h, t_ball, jac_mid, par):
    """The coefficients' share of the Jacobian at the centre, kept as products.

    ``A_i = r_i df_i/dx`` at the centre (the float midpoint of ``J_x(c, p_c + r_i) -
    J_x(c, p_c)``, exact in reals since ``f`` is affine in ``p``); the state's
    coefficient columns ``G_c`` (``x - c = T G_c e + D``) give the constant input
    ``sum_ij e_i e_j S A_i T g_j`` in ``y``.  Returns its columns over the step
    (``cols1 = h w``, ``cols2 = h^2/2 A w``, and their sum ``cols_end``), a box ``sy``
    of ``y`` (``T``'s radius and float rounding, an input), ``in_box`` (the series'
    tail and rounding of the columns) and the float ``A_i`` for the remainder.
    """
    n = len(system.states)
    npar = par["npar"]
    hm, hr = _mid_rad_list(par["h_call"](c_balls, t_ball))
    if not np.all(np.isfinite(hr)):
        raise ArithmeticError("the coefficients' share of the Jacobian is not finite")
    radii = np.array([float(g[n + i, i]) for i in range(npar)])
    hm = hm.reshape(npar, n, n)
    # A_i = r_i H_i(c) as floats (the remainder bounds |r_i H_i(B) - A_i| in balls)
    am = [radii[i] * hm[i] for i in range(npar)]
    gc = g[:n, :npar]
    s_abs = np.abs(frame.s)
    sy = np.zeros(n)
    w_all = []
    mats = []
    for i in range(npar):
        sa = frame.s @ am[i]
        mi = sa @ frame.t_mid
        # |S A_i T - M_i| <= rounding of the two products + |S A_i| rad(T)
        sa_abs = s_abs @ np.abs(am[i])
        ki = (_gamma(n) * 2 * sa_abs @ np.abs(frame.t_mid) + sa_abs @ frame.t_rad) * _UP
        wi, wi_err = _product(mi, ki, gc)
        mats.append(wi)
        sy = sy + wi_err
    for (i, j) in par["pairs"]:
        if i == j:
            w_all.append(mats[i][:, i])
        else:
            v = mats[i][:, j] + mats[j][:, i]
            sy = sy + 2 * _EPS * np.abs(v)
            w_all.append(v)
    # the second-order term in x at p_c: 1/2 (x - c)^T H_k(c) (x - c) with x - c = U e + D,
    # U = T G_c; its e_a e_b part joins w (in x, then S), the rest is boxed on B
    hm, _ = _hessians(par["hess_call"](c_balls, t_ball), n)
    u, u_err = _product(frame.t_mid, frame.t_rad, gc)
    ex = np.zeros(n)
    qx = []
    for (i, j) in par["pairs"]:
        v = np.einsum("a,kab,b->k", u[:, i], hm, u[:, j])
        qx.append(v if i != j else 0.5 * v)
        ex = ex + _gamma(2 * n) * np.einsum("a,kab,b->k", np.abs(u[:, i]), np.abs(hm),
                                            np.abs(u[:, j]))
    qx = np.array(qx).T if qx else np.zeros((n, 0))
    qy, qy_err = _product(frame.s, None, qx)
    sy = sy + qy_err + (s_abs @ ex) * (1 + _gamma(n))
    w_all = [w_all[k] + qy[:, k] for k in range(len(w_all))]
    w = np.array(w_all).T if w_all else np.zeros((n, 0))
    sy = sy + 2 * _EPS * np.abs(w).sum(axis=1)
    # e_i A_i T g_k f_k for the free generators g_k (after the coefficients' and the
    # products' columns): a constant factor e_i f_k in [-1, 1] per column; the
    # ``products`` largest (scaled by the set's width per row) are kept, the rest a y-box
    prod = _free_products(mats_free(frame, am, g, n, npar + par["nq"], s_abs), g, sy,
                          int(par.get("products", 0)))
    sy = prod["sy"]
    cols1 = h * w
    cols2, c2_err = _product(ayy * (h * h / 2), None, w)
    cols_end = cols1 + cols2
    wabs = np.abs(w).sum(axis=1)
    in_box = (h * (tail @ wabs) + 2 * _EPS * np.abs(cols1).sum(axis=1) + c2_err
              + 2 * _EPS * (np.abs(cols1) + np.abs(cols2)).sum(axis=1)) * (1 + _gamma(n))
    pw = prod["w"]
    p1 = h * pw
    p2, p2_err = _product(ayy * (h * h / 2), None, pw)
    pabs = np.abs(pw).sum(axis=1)
    in_box = in_box + (h * (tail @ pabs) + 2 * _EPS * np.abs(p1).sum(axis=1) + p2_err
                       + 2 * _EPS * (np.abs(p1) + np.abs(p2)).sum(axis=1)) * (1 + _gamma(n))
    return {"cols1": cols1, "cols2": cols2, "cols_end": cols_end, "sy": sy * _UP,
            "p1": p1, "p2": p2, "p_end": p1 + p2, "free_kept": prod["on"],
            "in_box": in_box * _UP, "end_err": np.zeros(n), "am": am,
            "ell_extra": np.zeros(n), "hm": hm, "u_abs": np.abs(u).sum(axis=1),
            "u_err": u_err}


def mats_free(frame, am, g, n, kq, s_abs):
    """``S A_i T g_k`` for the free columns ``g_k = g[:n, kq:]``: per ``i`` the float
    product and its error bound per row (``T``'s radius and the rounding)."""
    gf = g[:n, kq:]
    out = []
    for a in am:
        sa = frame.s @ a
        mi = sa @ frame.t_mid
        sa_abs = s_abs @ np.abs(a)
        ki = (_gamma(n) * 2 * sa_abs @ np.abs(frame.t_mid) + sa_abs @ frame.t_rad) * _UP
        out.append(_product(mi, ki, gf) if gf.shape[1] else (np.zeros((n, 0)), np.zeros(n)))
    return out


def _free_products(mats, g, sy, keep):
    """The columns ``S A_i T g_k`` kept (``keep`` largest), the rest and errors in ``sy``.

    With ``keep = 0`` nothing is kept here (the term stays in the x-box of the
    remainder, as without products): ``on`` says whether the free columns are taken
    out of that box.
    """
    n = len(sy)
    if keep <= 0 or not mats or mats[0][0].shape[1] == 0:
        return {"w": np.zeros((n, 0)), "sy": sy, "on": False}
    w = np.hstack([m[0] for m in mats])
    for m in mats:
        sy = sy + m[1]
    scale = np.abs(w).sum(axis=1)
    scaled = np.abs(w) / np.where(scale > 0, scale, 1.0)[:, None]
    order = np.argsort(scaled.sum(axis=0))[::-1]
    kept, boxed = w[:, order[:keep]], w[:, order[keep:]]
    sy = sy + np.abs(boxed).sum(axis=1) * (1 + _gamma(boxed.shape[1])) * _UP
    return {"w": kept, "sy": sy, "on": True}


def _param_state_columns(b_balls, c, t_ball, par, pq, gt_full, base_center, box_b, t_abs,
                         g, n, dist_x):
    """The state columns of the remainder's Jacobian with the coefficients' share kept out.

    On ``B``: ``|J_x(B, p_c) - J_x(c)| + sum_i |r_i H_i(B) - A_i|`` (both times ``|x -
    c|``), and the x-box ``sum_i |A_i| |T| |D|`` of ``e_i A_i D`` with ``D = x - c - T G_c
    e`` over the step (from the time-interval set).
    """
    npar = par["npar"]
    nominal = list(b_balls[:n]) + [arb(float(v)) for v in c[n:]]
    # f(x, p_c) - f(c) - jx (x - c) = (J(c) - jx)(x - c) + 1/2 (x - c)^T H(xi) (x - c)
    kx = pq["jr"][:, :n].copy()
    hb_m, hb_r = _hessians(par["hess_call"](nominal, t_ball), n)
    if not np.all(np.isfinite(hb_r)):
        raise ArithmeticError("the Hessian on the a-priori box is not finite")
    hdev = np.abs(hb_m - pq["hm"]) + hb_r
    hb = par["h_call"](nominal, t_ball)
    for i in range(npar):
        ri = arb(float(g[n + i, i]))
        diff = [ri * hb[(i * n + k) * n + j] - arb(float(pq["am"][i][k, j]))
                for k in range(n) for j in range(n)]
        m, r = _mid_rad_list(diff)
        if not np.all(np.isfinite(r)):
            raise ArithmeticError("the coefficients' share of the Jacobian is not finite")
        kx = kx + (np.abs(m) + r).reshape(n, n) * _UP
    # D over the step: (base - c) + (gt_c - G_c) e + the other columns + the box
    dy = (np.abs(base_center[:n] - c[:n])
          + np.abs(gt_full[:n, :npar] - g[:n, :npar]).sum(axis=1)
          + np.abs(gt_full[:n, npar:]).sum(axis=1) + box_b[:n]) * (1 + _gamma(
              gt_full.shape[1])) * _UP
    dx = (t_abs @ dy) * (1 + _gamma(n)) * _UP
    dx_a = dx
    if pq["free_kept"]:
        # the free columns' start values g_k f_k are in the kept products (e_i A_i T g_k
        # f_k, _free_products): here only their change over the step, (exp(As) - I) g_k
        kq, m = npar + par["nq"], g.shape[1]
        dy_a = (np.abs(base_center[:n] - c[:n])
                + np.abs(gt_full[:n, :npar] - g[:n, :npar]).sum(axis=1)
                + np.abs(gt_full[:n, npar:kq]).sum(axis=1)
                + np.abs(gt_full[:n, kq:m] - g[:n, kq:]).sum(axis=1)
                + np.abs(gt_full[:n, m:]).sum(axis=1) + box_b[:n]) * (1 + _gamma(
                    gt_full.shape[1])) * _UP
        dx_a = (t_abs @ dy_a) * (1 + _gamma(n)) * _UP
    ell = np.zeros(n)
    for i in range(npar):
        ell = ell + np.abs(pq["am"][i]) @ dx_a
    # the Hessian's terms not kept: 1/2 dist^T |H(B) - H_m| dist, and with x - c = U e +
    # D' (D' = D + the rounding of U): |U e|^T |H_m| |D'| + 1/2 |D'|^T |H_m| |D'|
    dist = dist_x * _UP
    dd = (dx + pq["u_err"]) * _UP
    habs = np.abs(pq["hm"])
    ell = ell + (0.5 * np.einsum("a,kab,b->k", dist, hdev, dist)
                 + np.einsum("a,kab,b->k", pq["u_abs"], habs, dd)
                 + 0.5 * np.einsum("a,kab,b->k", dd, habs, dd)) * (1 + _gamma(2 * n))
    return kx * _UP, ell * (1 + _gamma(n)) * _UP

