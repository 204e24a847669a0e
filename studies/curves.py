"""What the studies read off a computed frequency response: extreme values, special points,
branch ranges and stability margins (in Omega = omega / w_r)."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from clearance_hbm.branch import Branch, FrequencyResponse


def extreme(response: FrequencyResponse, quantity: str = "max", q: int = 1,
            lowest: bool = False) -> tuple[float, float]:
    """(Omega, value) of the largest (``lowest``: smallest) ``quantity`` over every point of
    the branches of period q; (nan, -+inf) if there is none."""
    sign = -1.0 if lowest else 1.0
    best = (math.nan, -math.inf)
    for b in response.branches:
        if b.q == q and len(b):
            y = sign * b.column(quantity)
            i = int(np.argmax(y))
            if y[i] > best[1]:
                best = (float(b.omega[i] / response.reference_frequency), float(y[i]))
    return best[0], sign * best[1]


def special_omegas(response: FrequencyResponse, kind: str, q: int | None = None) -> list[float]:
    """Omega of every special point of ``kind`` (on branches of period q if given), in the order
    the continuation met them."""
    w_r = response.reference_frequency
    return [float(s.omega / w_r) for b in response.branches if q is None or b.q == q
            for s in b.special if s.kind == kind]


def branch_spans(response: FrequencyResponse, q: int) -> list[dict]:
    """Omega range of every branch of period q, and whether it returned to its parent."""
    w_r = response.reference_frequency
    return [{"from": float(b.omega.min() / w_r), "to": float(b.omega.max() / w_r),
             "rejoins_parent": b.rejoin is not None}
            for b in response.branches if b.q == q and len(b)]


def max_multiplier(branch: Branch) -> np.ndarray:
    """Largest |Floquet multiplier| per point (NaN where stability was not computed)."""
    return np.array([np.nan if p.multipliers is None else float(np.max(np.abs(p.multipliers)))
                     for p in branch.points])


def largest_stable(response: FrequencyResponse, q: int, window: tuple[float, float],
                   quantity: str = "rms", margin: float = 1.0) -> tuple[Branch, int] | None:
    """(branch, index) of the stable point of period q with the largest ``quantity`` in the Omega
    window, among those whose multipliers are all inside |mu| < margin."""
    best, where = -np.inf, None
    for b in response.branches:
        if b.q != q or not len(b):
            continue
        Om = b.omega / response.reference_frequency
        ok = (b.stable == 1) & (Om >= window[0]) & (Om <= window[1]) & (max_multiplier(b) < margin)
        if not np.any(ok):
            continue
        y = np.where(ok, b.column(quantity), -np.inf)
        i = int(np.argmax(y))
        if y[i] > best:
            best, where = y[i], (b, i)
    return where


def values_at(response: FrequencyResponse, Omega: float, quantity: str,
              periods: Sequence[int] | None = (1,)) -> list[tuple[float, int]]:
    """Every solution of ``response`` at Omega on branches of period q in ``periods`` (all if
    None): (``quantity`` interpolated linearly on each segment that spans Omega, stability
    flag there). Stability changes only at the located special points: on a segment with one,
    the flag is that of the segment's end on Omega's side of it, else of the nearer end (a
    sweep point at Omega 0.46 of Case 2 lies 0.53 of the way along a segment whose doubling
    at 0.46326 is beyond it: the nearer end is stable, Omega's side is not)."""
    out = []
    w_r = response.reference_frequency
    for b in response.branches:
        if len(b) < 2 or (periods is not None and b.q not in periods):
            continue
        x, y, st = b.omega / w_r, b.column(quantity), b.stable
        changes = {sp.index: sp.omega / w_r for sp in b.special}
        lo, hi = np.minimum(x[:-1], x[1:]), np.maximum(x[:-1], x[1:])
        for i in np.flatnonzero((lo <= Omega) & (Omega <= hi)):
            t = 0.0 if x[i + 1] == x[i] else (Omega - x[i]) / (x[i + 1] - x[i])
            first = t < 0.5
            if i in changes:
                first = (Omega - changes[i]) * (x[i] - changes[i]) >= 0.0
            out.append((float(y[i] + t * (y[i + 1] - y[i])), int(st[i] if first else st[i + 1])))
    return out


def curve_gap(response: FrequencyResponse, Omega: float, value: float, quantity: str = "max",
              periods: Sequence[int] | None = None) -> float:
    """Distance in ``quantity`` from (Omega, value) to the nearest branch of ``response`` at that
    Omega (inf if no branch spans it): shows whether a simulated point lies on a drawn curve,
    i.e. whether the continuation missed a branch that simulation found."""
    return min((abs(v - value) for v, _ in values_at(response, Omega, quantity, periods)),
               default=math.inf)
