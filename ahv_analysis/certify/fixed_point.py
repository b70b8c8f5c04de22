"""The fixed point of a closure: iterate an envelope to the one its bounds imply.

:func:`fixed_point` iterates ``E_{k+1} = hull(E_k, inflate(I(E_k)))`` until the implied
boxes lie strictly inside the envelope (it is then invariant) or a box passes its limit;
:func:`representable` moves boxes outward to values a saved envelope states exactly.
:mod:`ahv_analysis.certify.closure` runs it on the vehicle, with the certificate as the
implied-box map (``docs/certificate-closure.md``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    pass

__all__ = ["FixedPoint", "fixed_point", "representable"]


@dataclasses.dataclass(frozen=True)
class FixedPoint:
    """Outcome of :func:`fixed_point`.

    Attributes
    ----------
    closed : bool
        The implied boxes lie strictly inside the last envelope.
    envelope : dict
        The last envelope (name to ``[lo, hi]``): invariant when ``closed``.
    broken_by : dict or None
        ``{"quantity", "term", "iteration", "box", "limit", "also"}`` when not closed:
        the first quantity (in the map's order) whose widened box left its limit, the
        term that produced its implied box, and the others that left theirs too.
    iterations : list of dict
        Per iteration: ``envelope``, ``implied`` (name to ``{"box", "term"}``), and
        whatever the map reported (``extra``).
    """

    closed: bool
    envelope: dict
    broken_by: dict | None
    iterations: list


def fixed_point(start: Mapping[str, Sequence[float]], implied: Callable[..., Any],
                limits: Mapping[str, Sequence[float]], *, max_iterations: int = 10,
                inflate: float = 0.05) -> FixedPoint:
    """Iterate an envelope until the boxes it implies lie strictly inside it.

    Parameters
    ----------
    start : mapping of str to (float, float)
        The first envelope.
    implied : callable
        ``implied(envelope) -> (boxes, extra)`` with ``boxes[name] = {"box": [lo, hi],
        "term": str}`` for every quantity it implies (the others stay as stated) and
        ``extra`` anything JSON-ready to record; it may raise ``ValueError`` (then the
        closure is broken at that iteration, by the quantity named in the message).
    limits : mapping of str to (float, float)
        A box may not leave its limit; the first one that does breaks the closure.
    max_iterations : int, optional
    inflate : float, optional
        Relative widening of an implied box that is not yet inside the envelope
        (so that the next envelope holds it strictly).

    Returns
    -------
    FixedPoint
    """
    env = {k: [float(v[0]), float(v[1])] for k, v in start.items()}
    iterations = []
    for it in range(max_iterations):
        try:
            boxes, extra = implied(env)
        except ValueError as exc:
            iterations.append({"envelope": _copy(env), "implied": {}, "extra": None,
                               "error": str(exc)})
            return FixedPoint(False, env, {"quantity": getattr(exc, "quantity", "certificate"),
                                           "term": str(exc), "iteration": it, "box": None,
                                           "limit": None, "also": []}, iterations)
        iterations.append({"envelope": _copy(env), "implied": boxes, "extra": extra})
        outside = [k for k, b in boxes.items() if not _strictly_inside(b["box"], env[k])]
        if not outside:
            return FixedPoint(True, env, None, iterations)
        new = _copy(env)
        for k in outside:
            lo, hi = boxes[k]["box"]
            pad = inflate * max(hi - lo, 1e-12)
            a, b = lo - pad, hi + pad
            lim = limits.get(k)
            # an implied end strictly inside its limit is padded at most up to the limit
            # (the envelope still holds it strictly, and stays within the limit)
            if lim is not None and lim[0] < lo and a < lim[0]:
                a = lim[0]
            if lim is not None and hi < lim[1] and b > lim[1]:
                b = lim[1]
            new[k] = [min(env[k][0], a if lo <= env[k][0] else env[k][0]),
                      max(env[k][1], b if hi >= env[k][1] else env[k][1])]
        # the first past its limit in the map's own order (the order it computes the
        # boxes in, so the cause comes before what it drives)
        past = [k for k in outside if limits.get(k) is not None
                and not (limits[k][0] <= new[k][0] and new[k][1] <= limits[k][1])]
        if past:
            k = past[0]
            return FixedPoint(False, new, {"quantity": k, "term": boxes[k]["term"],
                                           "iteration": it, "box": boxes[k]["box"],
                                           "limit": list(limits[k]), "also": past[1:]},
                              iterations)
        env = new
    return FixedPoint(False, env, {"quantity": None, "term": "no fixed point within "
                                   f"{max_iterations} iterations", "iteration": max_iterations,
                                   "box": None, "limit": None, "also": []}, iterations)


def representable(boxes: Mapping[str, Sequence[float]]) -> dict[str, list[float]]:
    """Boxes widened outward (by ulps) to values a saved envelope states exactly.

    An envelope is saved in file units (degrees, :meth:`Envelope.to_dict`) and read back
    as ``file value * factor``; not every float is such a product, and a certificate must
    hold the box it was computed on.  Each end moves outward to the nearest product.
    """
    from ahv_analysis.certify.hypothesis import VARIABLES

    out = {}
    for name, (lo, hi) in boxes.items():
        factor = VARIABLES[name][1] if name in VARIABLES else 1.0
        lo, hi = float(lo), float(hi)
        if factor != 1.0:
            lo, hi = _outward(lo, factor, -math.inf), _outward(hi, factor, math.inf)
        out[name] = [lo, hi]
    return out


def _outward(x, factor, direction):
    """``x`` if some file value times ``factor`` gives it, else the next such product out."""
    v = x / factor
    candidates, up, down = [v], v, v
    for _ in range(4):
        up, down = math.nextafter(up, math.inf), math.nextafter(down, -math.inf)
        candidates += [up, down]
    if any(c * factor == x for c in candidates):
        return x
    if direction < 0:
        while v * factor > x:
            v = math.nextafter(v, -math.inf)
    else:
        while v * factor < x:
            v = math.nextafter(v, math.inf)
    return v * factor


def _strictly_inside(box, env):
    lo, hi = box
    elo, ehi = env
    return (elo < lo or elo == lo == ehi) and (hi < ehi or lo == hi == ehi)


def _copy(env):
    return {k: list(v) for k, v in env.items()}


