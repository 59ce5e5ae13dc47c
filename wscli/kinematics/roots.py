"""Roots of a function of one unknown sampled on a grid: the last step of both 1-D reductions
(all assembly modes of a mechanism, all inverse-kinematics solutions)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

_BISECTIONS = 60


def sign_change_roots(
    fn: Callable[[np.ndarray], np.ndarray], x: np.ndarray, period: float | None = None
) -> np.ndarray:
    """Roots of fn bracketed by sign changes between neighbouring samples x, then bisected.

    fn returns NaN where it is undefined (a partner point that does not exist). Where the
    defined part ends between two samples, the end is located by bisection and used as a
    bracket end too, so a root between the last defined sample and the end is not lost.
    With ``period`` the grid wraps around (the last sample's neighbour is x[0] + period). A
    root that falls exactly on a sample is returned once, as that sample.

    x : (M,) ascending samples; returns (K,) roots
    """
    g = fn(x)
    if period is None:
        a, b, ga, gb = x[:-1], x[1:], g[:-1], g[1:]
    else:
        a, b, ga, gb = x, np.append(x[1:], x[0] + period), g, np.roll(g, -1)
    da, db = np.isfinite(ga), np.isfinite(gb)
    # A root exactly on a sample is taken as it is; bracketing it too would find it twice.
    exact = x[g == 0.0]
    both = np.flatnonzero(da & db & (ga != 0.0) & (gb != 0.0) & (np.sign(ga) != np.sign(gb)))
    lo, hi, glo = [a[both]], [b[both]], [ga[both]]
    edge = np.flatnonzero(da != db)
    if edge.size:
        inside = np.where(da[edge], a[edge], b[edge])
        outside = np.where(da[edge], b[edge], a[edge])
        g_in = np.where(da[edge], ga[edge], gb[edge])
        start = inside.copy()
        for _ in range(_BISECTIONS):
            mid = 0.5 * (inside + outside)
            defined = np.isfinite(fn(mid))
            inside, outside = np.where(defined, mid, inside), np.where(defined, outside, mid)
        g_end = fn(inside)
        flip = np.isfinite(g_end) & (g_in != 0.0) & (np.sign(g_end) != np.sign(g_in))
        lo.append(start[flip])
        hi.append(inside[flip])
        glo.append(g_in[flip])
    lo, hi, glo = np.concatenate(lo), np.concatenate(hi), np.concatenate(glo)
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        gm = fn(mid)
        left = np.sign(gm) == np.sign(glo)
        lo, hi, glo = np.where(left, mid, lo), np.where(left, hi, mid), np.where(left, gm, glo)
    return np.concatenate([0.5 * (lo + hi), exact])
