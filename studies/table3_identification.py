"""Table 3 (missing from the text) identified from the behaviour the paper reports for Cases 1
and 2 (Figs. 6-11): F_m, F_p and zeta, with b = 10 deg and alpha as stated.

Each checkable statement of Section 5 is written down below (:data:`FEATURES`: the sentence,
its figure, and how we read it as a number with a window), scored as a function of
(F_m, F_p, zeta) by our HBM (frequency responses at n_max = 12 and 1, peaks located by
:mod:`clearance_hbm.peaks`, folds, period doublings and the switched period-2 and period-4
branches with Hill's stability) and, for the "C" regime, by time simulation
(:mod:`simulation.timedomain`). The search:

1. a scrambled Sobol sample over the ranges the text allows (:data:`RANGES`), one sweep
   (:mod:`clearance_hbm.sweep`, local process pool) per curve kind: Case 1 (alpha 0) and
   Case 2 (alpha 0 and 0.25), each at n_max 12 and 1; the features are read off the stored
   branches;
2. local refinement: two rounds of a 3 x 3 x 3 grid around the best set, the step halved each
   round (the same sweeps);
3. sharpness: one-parameter scans through the best set; a parameter is "determined" on the
   interval around its value where every feature the set matches stays matched;
4. the "C" regime by simulation at the final sets (identified and inferred), and every
   feature of both beside the paper's.

Ranking: most matched features first, then the smallest penalty (the sum over unmatched
numerical features of the squared distance to the window in window widths, capped at 4, plus
0.25, the cap for a feature with no value; 1 per unmatched yes/no feature). Features that need
simulation are not part of the search (too slow per sample); they are computed for the final
sets and reported.

``--check`` re-computes the identified sets from scratch, without any search: those of
``formulation/cases.py`` (``case1_identified``, ``case2_identified``) where they exist, else
the sets the last full run recorded (its ``summary.json``), writes their feature table and
compares every value with the one that run recorded (``features.csv``).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from clearance_hbm.branch import Branch, FrequencyResponse
from formulation import cases
from formulation.errors import InputError
from formulation.models import SdofModel

from . import runner
from .fig8_linear_nonlinear import linear_rms
from .fig9_harmonics_effect import db_difference
from .fig11_harmonic_db import ACTIVE_DB

NAME = "table3"
TITLE = ("Table 3 identified from the text: F_m, F_p, zeta of Cases 1 and 2 from the "
         "behaviour Figs. 6-11 report")

B = cases.B_10_DEG
#: the model variants whose curves are scored; Case 2 is one parameter set at two alphas
VARIANTS = {
    "case1": {"case": "case1", "alpha": 0.0, "span": (0.2, 1.3), "stability": False,
              "switching": False},
    "case2_alpha0": {"case": "case2", "alpha": 0.0, "span": (0.45, 1.2), "stability": False,
                     "switching": False},
    "case2": {"case": "case2", "alpha": 0.25, "span": (0.2, 1.6), "stability": True,
              "switching": True},
}
#: search ranges the text allows (see the notes printed by the study for why)
RANGES = {
    "case1": {"Fm": (0.01, 0.1), "Fp": (0.002, 0.03), "zeta": (0.01, 0.05)},
    "case2": {"Fm": (0.045, 0.1), "Fp": (0.01, 0.1), "zeta": (0.01, 0.05)},
}
RANGE_REASONS = [
    "zeta 0.01-0.05: the paper's other normalised cases use zeta 0.015 (Fig. 12) and C = 0.05, "
    "zeta 0.025 (Table 4, Figs. 14-15); nothing in Section 5 gives Cases 1-2 their own value",
    "Case 2 F_m > alpha b = 0.0436 (alpha 0.25): 'delta_m will be in the second-stage "
    "stiffness regime if F_m > alpha b' and 'the mean operating point always starts from the "
    "second stage' (Section 1.1, Fig. 2); upper ends at twice the F_m of Figs. 14 and Table 4",
    "Case 1 F_p up to 0.03 (Case 2's inferred value): Case 1 is the single-sided case; Case 2 "
    "F_p up to 0.1 (twice the largest F_m, 'when F_m <= F_p there would exist super- and "
    "sub-harmonic responses', Section 6)",
]
#: the stated reading precision of a frequency given to two decimals
FREQ_TOL = 0.025
SUPER_BELOW = 0.4
C_OMEGA, D_OMEGA = 0.44, 1.41
#: HBM settings of the full and the quick version
#: (a first run with 128 Case 2 sets was stopped: its alpha 0.25 curves took about 14 s each
#: per worker, 128 of them alone half an hour on this 2-core machine)
FULL = {"H": 12, "sobol": {"case1": 64, "case2": 64}, "rounds": 1, "scan": 5}
QUICK = {"H": 4, "sobol": {"case1": 2, "case2": 2}, "rounds": 0, "scan": 0}


@dataclass(frozen=True)
class Feature:
    """One statement of the text read as a number: matched when lo <= value <= hi (a yes/no
    feature is 1 or 0 with lo = hi = 1); ``scored`` False when the text gives nothing to
    compute (it is still listed); ``simulation`` when its value needs time integration."""

    key: str
    variant: str
    figure: str
    quote: str
    reading: str
    lo: float = -math.inf
    hi: float = math.inf
    boolean: bool = False
    scored: bool = True
    simulation: bool = False

    @property
    def target(self) -> str:
        if not self.scored:
            return "not scorable"
        if self.boolean:
            return "yes"
        if math.isinf(self.hi):
            return f">= {self.lo:g}"
        if math.isinf(self.lo):
            return f"<= {self.hi:g}"
        return f"{self.lo:g} .. {self.hi:g}"

    def matched(self, value: Any) -> bool | None:
        if not self.scored or value is None or (isinstance(value, float) and math.isnan(value)):
            return None
        return bool(self.lo <= float(value) <= self.hi)

    def penalty(self, value: Any) -> float:
        """0 when matched; a miss by its squared distance to the window in window widths,
        capped at 4, plus 0.25 (1 for a yes/no feature); no value at all (the curve has no
        such peak or fold) costs the most a miss can cost, so that it never ranks better
        than a near miss."""
        m = self.matched(value)
        if m is None:
            if not self.scored:
                return 0.0
            return 1.0 if self.boolean or self.lo == self.hi else 4.25
        if m:
            return 0.0
        if self.boolean or self.lo == self.hi:
            return 1.0
        width = (self.hi - self.lo) if math.isfinite(self.hi - self.lo) else \
            max(abs(self.lo if math.isfinite(self.lo) else self.hi), 1e-3)
        d = (self.lo - value) if value < self.lo else (value - self.hi)
        return min(4.0, (d / width) ** 2) + 0.25


def _f(*args, **kw) -> Feature:
    return Feature(*args, **kw)


FEATURES: tuple[Feature, ...] = (
    # -- Case 1, alpha 0 (Figs. 6, 11a)
    _f("c1_sidedness", "case1", "Fig. 6",
       "Fig. 6 clearly shows single-sided impacts of Fig. 2(b).",
       "impact sides of the n_max 12 curve (largest over its points: 0 none, 1 only +b "
       "crossed, 2 both); the text's '2(b)' is the no-impact sketch, 2(c) the single-sided one",
       1, 1),
    _f("c1_peak_Omega", "case1", "Fig. 6",
       "the nonlinear frequency curve exhibits softening effects at Omega = 0.95 after passing "
       "the upper transition point",
       "Omega of the primary p2p peak (n_max 12), two-decimal reading +-0.025",
       0.95 - FREQ_TOL, 0.95 + FREQ_TOL),
    _f("c1_backbone_start", "case1", "Fig. 6", "The backbone curve starts at Omega = 1.0",
       "holds for every parameter set: Omega = w / w_r with w_r the second stage's natural "
       "frequency (normalisation); nothing to identify", scored=False),
    _f("c1_nmax1_error", "case1", "Fig. 6",
       "The HBM with only the fundamental harmonic (n_max = 1) exhibits significant "
       "differences in the primary harmonic resonance peak ... becomes up to 50% larger when "
       "alpha approaches zero.",
       "(P1 - P12) / P12 of the primary p2p peaks of the n_max 1 and 12 curves; 0.5 read "
       "+-0.1", 0.4, 0.6),
    _f("c1_nmax1_double_sided", "case1", "Fig. 6",
       "The delta_min from HBM with n_max = 1 even shows the double-sided impact.",
       "the n_max 1 curve crosses -b somewhere (yes/no)", 1, 1, boolean=True),
    _f("c1_super_active", "case1", "Fig. 11(a)",
       "all of the higher harmonics play an active role in the super-harmonic regime "
       "(0.0 < Omega < 0.5)",
       f"smallest over k = 2, 3, 4 of the largest harmonic k (dB re the first, n_max 12) "
       f"below Omega 0.5; active: >= {ACTIVE_DB:g} dB (as the Fig. 11 study)", ACTIVE_DB),
    _f("c1_three_harmonics", "case1", "Fig. 11(a)",
       "one must include at least 3 harmonics especially when alpha ~ 0 as seen in Fig. 11 "
       "even for the primary harmonic regime",
       f"the 3rd harmonic at the primary p2p peak, dB re the first (n_max 12); needed: >= "
       f"{ACTIVE_DB:g} dB", ACTIVE_DB),
    # -- Case 2, alpha 0 (Fig. 7)
    _f("c2a0_sidedness", "case2_alpha0", "Fig. 7",
       "Fig. 7 clearly shows double-sided impacts of Fig. 2(c).",
       "impact sides at the primary p2p peak (n_max 12): 2 = both transitions crossed", 2, 2),
    _f("c2a0_peak_Omega", "case2_alpha0", "Fig. 7",
       "backbone starts at Omega = 1.0 and then saturates to Omega = 0.82 after reaching the "
       "lower backlash b = -0.1745, exhibiting the hardening effect",
       "Omega of the primary p2p peak (n_max 12) +-0.025", 0.82 - FREQ_TOL, 0.82 + FREQ_TOL),
    _f("c2a0_nmax1_peak", "case2_alpha0", "Fig. 7",
       "For the double-sided impact case, HBM (with n_max = 1) results agree well with those "
       "from numerical simulation in peak values at the primary harmonic resonance.",
       "|P1 - P12| / P12 of the primary p2p peaks; 'agree well': <= 0.1", -math.inf, 0.1),
    _f("c2a0_B_differs", "case2_alpha0", "Fig. 7",
       "the mean and maximum displacements around the turning point from single-sided impact "
       "to double-sided (marked as 'B' in Fig. 7) exhibit differences",
       "|Omega_B(n_max 1) - Omega_B(n_max 12)|, Omega_B the lowest Omega where the primary "
       "branch is double-sided; a visible difference: >= 0.01", 0.01),
    # -- Case 2, alpha 0.25 (Figs. 8-11)
    _f("c2_peak_Omega", "case2", "Fig. 8",
       "Then it reduces to Omega = 0.65 when undergoing single-sided impacts, and finally "
       "saturates to Omega = 0.80 for double-sided impacts.",
       "Omega of the primary p2p peak (n_max 12) +-0.025", 0.80 - FREQ_TOL, 0.80 + FREQ_TOL),
    _f("c2_peak_double_sided", "case2", "Fig. 8",
       "finally saturates to Omega = 0.80 for double-sided impacts",
       "impact sides at the primary p2p peak (n_max 12)", 2, 2),
    _f("c2_single_sided_Omega", "case2", "Fig. 8",
       "Then it reduces to Omega = 0.65 when undergoing single-sided impacts",
       "lowest fold (local minimum of Omega along the period-1 branch) of the primary "
       "resonance, Omega in (0.5, peak), +-0.025: our reading of the backbone's lowest point "
       "(a peak locus in F_p ends at its cusp, not at a backbone)",
       0.65 - FREQ_TOL, 0.65 + FREQ_TOL),
    _f("c2_super_peaks", "case2", "Fig. 8",
       "the nonlinear frequency response exhibits several active super-harmonic responses "
       "below Omega = 0.40",
       "number of super-harmonic p2p peaks (order >= 2, period-1 branch) with 0.2 <= Omega < "
       "0.4 (our curves start at 0.2); 'several': >= 3", 3),
    _f("c2_subharmonic_start", "case2", "Fig. 8",
       "and a sub-harmonic response above Omega = 1.20",
       "Omega of the period doubling that starts a genuine period-2 branch above Omega 1 "
       "(read 'above 1.20' as 1.175 .. D = 1.41)", 1.2 - FREQ_TOL, D_OMEGA),
    _f("c2_subharmonic_peak", "case2", "Figs. 8, 10(b)",
       "the HBM assumes the periodic solution with a period 2 tau_p to yield a sub-harmonic "
       "peak at Omega = 1.4",
       "Omega of the highest rms peak of the period-2 branches above Omega 1, +-0.025",
       1.4 - FREQ_TOL, 1.4 + FREQ_TOL),
    _f("c2_D_regime", "case2", "Fig. 10(b)",
       "Although sub-harmonic responses are periodic, they are unstable in terms of the "
       "assumed tau_p period solution ... ('D' at Omega = 1.41)",
       "at Omega 1.41 every period-1 solution unstable and a stable period-2 one (Hill)",
       1, 1, boolean=True),
    _f("c2_C_hbm", "case2", "Figs. 9, 10(a)",
       "the stability indicator in our HBM code (with n_max = 12) shows the possible "
       "appearances of chaotic or quasi-periodic ('C') ... ('C' at Omega = 0.44)",
       "at Omega 0.44 every period-1 solution unstable and no stable period-2 solution on the "
       "switched branches (a cascade beyond period 2; Hill)", 1, 1, boolean=True),
    _f("c2_C_simulation", "case2", "Fig. 10(a)",
       "The numerical simulation finds a quasi-periodic regime in Fig. 10(a) with a period "
       "doubling cascade that will eventually deteriorate into quasi-periodic or chaotic "
       "responses",
       "simulation at Omega 0.44 (from rest and from the period-1 HBM orbit) finds no orbit "
       "of period 1 or 2 (non-periodic, or period >= 4)", 1, 1, boolean=True,
       simulation=True),
    _f("c2_nmax1_dB", "case2", "Fig. 9",
       "the magnitude difference between n_max = 1 and 12 approaches around 10 to 15 dB over "
       "0.0 < Omega < 0.5",
       "largest |20 log10(p2p12 / p2p1)| over the period-1 points of the n_max 12 curve with "
       "0.2 <= Omega < 0.5 (the Fig. 9 study's measure; rms reported beside it)", 10, 15),
    _f("c2_linear_lower", "case2", "Fig. 8",
       "The linear frequency response curve can not obviously predict these phenomena and "
       "their amplitudes are lower than those from the nonlinear analysis, especially below "
       "Omega = 0.9.",
       "share of stable period-1 points below Omega 0.9 where the nonlinear rms exceeds the "
       "linear (alpha = 1) one; >= 0.9", 0.9, 1.0),
    _f("c2_super_active", "case2", "Fig. 11(b)",
       "all of the higher harmonics play an active role in the super-harmonic regime "
       "(0.0 < Omega < 0.5)",
       f"smallest over k = 2, 3, 4 of the largest harmonic k (dB re the first) below Omega "
       f"0.5; >= {ACTIVE_DB:g} dB", ACTIVE_DB),
    _f("c2_parity", "case2", "Fig. 11(b)",
       "neither even nor odd harmonics are dominant for a clearance type nonlinearity",
       "share of period-1 points below Omega 0.5 where the largest of harmonics 2-4 is even; "
       "neither dominant: 0.25 .. 0.75", 0.25, 0.75),
    _f("c2_first_three", "case2", "Figs. 6, 7, 9",
       "In the primary harmonic response over 0.6 < Omega < 0.8, the first three harmonics "
       "are dominant",
       "smallest share of harmonics 1-3 in the dynamic energy over period-1 points in "
       "0.6-0.8; >= 0.99", 0.99, 1.0),
    _f("axes_amplitudes", "case2", "Figs. 6-9",
       "(the figures' axes are not in the extracted text)",
       "no amplitude range is stated in the text; nothing to score", scored=False),
)
FEATURE = {f.key: f for f in FEATURES}


# -- the curves of one parameter set ------------------------------------------------------------
def model_of(variant: str, params: dict[str, float]) -> SdofModel:
    v = VARIANTS[variant]
    return SdofModel.normalised(zeta=params["zeta"], alpha=v["alpha"], b=B, Fm=params["Fm"],
                                Fp=params["Fp"])


def frf_options(variant: str, H: int):
    from clearance_hbm.frf import FRFOptions

    v = VARIANTS[variant]
    full = H > 1 and v["stability"]
    return FRFOptions(stability=full, branch_switching=full and v["switching"], max_period=4)


def curves(variant: str, params: dict[str, float], H: int) -> dict[int, FrequencyResponse]:
    """The n_max = H and n_max = 1 responses of one variant at one parameter set (in
    process; the search computes the same ones through the sweep engine)."""
    from clearance_hbm.frf import frequency_response
    from formulation.residual import HBSettings

    from .sweeps import samples_for

    model = model_of(variant, params)
    lo, hi = VARIANTS[variant]["span"]
    return {h: frequency_response(model, lo, hi, HBSettings(h, samples_for(h)),
                                  frf_options(variant, h)) for h in (H, 1)}


# -- feature values -----------------------------------------------------------------------------
def _amplitudes(b: Branch) -> np.ndarray:
    """Harmonic amplitudes (points x H) of the primary response of a period-1 branch."""
    c = np.array([pt.coefficients[0] for pt in b.points])
    return np.hypot(c[:, 1::2], c[:, 2::2])


def _sides(mx: float, mn: float) -> int:
    return int(mn < B < mx) + int(mn < -B < mx)


def _roots(r: FrequencyResponse) -> list[Branch]:
    """The period-1 branches not switched from another (a response may be started afresh
    where continuation could not go on)."""
    return [b for b in r.branches if b.q == 1 and b.parent is None and len(b)]


def _main(r: FrequencyResponse) -> Branch:
    """The period-1 root branch spanning the widest Omega range."""
    return max(_roots(r), key=lambda b: float(np.ptp(b.omega)))


def _primary(r: FrequencyResponse, measure: str = "p2p"):
    from clearance_hbm.peaks import find_peaks

    peaks = [p for p in find_peaks(FrequencyResponse(r.model, r.settings, _roots(r)), measure)
             if p.order == "primary" and p.Omega > 0.5]
    return max(peaks, key=lambda p: p.value, default=None)


def _peak_sides(r: FrequencyResponse, peak) -> int:
    from formulation.measures import parse_measure

    mx = parse_measure("max", r.model, r.settings).value(peak.coefficients.ravel(), peak.omega)
    mn = parse_measure("min", r.model, r.settings).value(peak.coefficients.ravel(), peak.omega)
    return _sides(mx, mn)


def _crossings(b: Branch, Omega: float) -> list[tuple[int, int]]:
    """Index pairs (i, i+1) of the branch segments that cross Omega."""
    x = b.omega / b.model.reference_frequency()
    return [(i, i + 1) for i in range(len(x) - 1) if (x[i] - Omega) * (x[i + 1] - Omega) <= 0]


def _stable_at(b: Branch, Omega: float) -> list[bool | None]:
    """Per crossing of Omega: True both ends stable, False both unstable, None mixed."""
    s = b.stable
    out = []
    for i, j in _crossings(b, Omega):
        out.append(True if s[i] == 1 and s[j] == 1 else False if s[i] == 0 and s[j] == 0
                   else None)
    return out


def _double_sided_from(b: Branch) -> float:
    """Lowest Omega of the branch where it crosses both transitions (NaN if never)."""
    x = b.omega / b.model.reference_frequency()
    both = [x[i] for i, (a, c) in enumerate(zip(b.column("max"), b.column("min")))
            if _sides(a, c) == 2 and x[i] > 0.5]
    return float(min(both)) if both else math.nan


def _subharmonic_content(b: Branch) -> float:
    c = np.array([pt.coefficients[0] for pt in b.points])
    odd = np.sum(c[:, 1::4] ** 2 + c[:, 2::4] ** 2, axis=1)
    total = np.sum(c[:, 1:] ** 2, axis=1)
    return float(np.max(np.sqrt(odd / np.maximum(total, 1e-300))))


def variant_values(variant: str, r12: FrequencyResponse, r1: FrequencyResponse) -> dict:
    """Every HBM feature value of one variant from its n_max 12 (or quick H) and 1 curves."""
    from clearance_hbm.peaks import find_peaks

    main12, main1 = _main(r12), _main(r1)
    w_r = r12.reference_frequency
    x12 = main12.omega / w_r
    p12, p1 = _primary(r12), _primary(r1)
    out: dict[str, Any] = {}
    P12 = p12.value if p12 is not None else math.nan
    P1 = p1.value if p1 is not None else math.nan
    out["_peak_p2p"] = P12
    out["_peak_p2p_nmax1"] = P1
    A = _amplitudes(main12)
    A1 = np.maximum(A[:, :1], 1e-300)
    db = 20 * np.log10(np.maximum(A, 1e-300) / A1)
    low = x12 < 0.5

    def super_active() -> float:
        if not low.any() or A.shape[1] < 4:
            return math.nan
        return float(min(db[low, k - 1].max() for k in (2, 3, 4)))

    if variant == "case1":
        sides = max(_sides(a, c) for b in _roots(r12)
                    for a, c in zip(b.column("max"), b.column("min")))
        out["c1_sidedness"] = sides
        out["c1_peak_Omega"] = p12.Omega if p12 else math.nan
        out["c1_nmax1_error"] = (P1 - P12) / P12
        out["c1_nmax1_double_sided"] = int(any(
            _sides(a, c) == 2 for b in _roots(r1)
            for a, c in zip(b.column("max"), b.column("min"))))
        out["c1_super_active"] = super_active()
        if p12 is not None and A.shape[1] >= 3:
            c = p12.coefficients[0]
            a1, a3 = np.hypot(c[1], c[2]), np.hypot(c[5], c[6])
            out["c1_three_harmonics"] = float(20 * np.log10(max(a3, 1e-300) / a1))
        else:
            out["c1_three_harmonics"] = math.nan
    elif variant == "case2_alpha0":
        out["c2a0_sidedness"] = _peak_sides(r12, p12) if p12 else 0
        out["c2a0_peak_Omega"] = p12.Omega if p12 else math.nan
        out["c2a0_nmax1_peak"] = abs(P1 - P12) / P12
        out["c2a0_B_differs"] = abs(_double_sided_from(main1) - _double_sided_from(main12))
    else:
        out["c2_peak_Omega"] = p12.Omega if p12 else math.nan
        out["c2_peak_double_sided"] = _peak_sides(r12, p12) if p12 else 0
        # lowest fold of the primary resonance: local minima of Omega along the branch
        folds = [x12[i] for i in range(1, len(x12) - 1)
                 if x12[i] < x12[i - 1] and x12[i] <= x12[i + 1]
                 and 0.5 < x12[i] < (p12.Omega if p12 else 1.0)]
        out["c2_single_sided_Omega"] = float(min(folds)) if folds else math.nan
        sup = [p for p in find_peaks(FrequencyResponse(r12.model, r12.settings, _roots(r12)),
                                     "p2p") if p.order == "super-harmonic" and
               p.Omega < SUPER_BELOW]
        out["c2_super_peaks"] = len(sup)
        out["_super_peak_Omega"] = sorted(round(float(p.Omega), 4) for p in sup)
        roots = {b.index for b in _roots(r12)}
        subs = [b for b in r12.branches if b.q == 2 and b.parent in roots and len(b) > 2
                and _subharmonic_content(b) > 1e-3]
        high = [b for b in subs if b.omega[0] / w_r > 1.0]
        out["c2_subharmonic_start"] = float(min(b.omega[0] / w_r for b in high)) if high \
            else math.nan
        sp = [p for p in find_peaks(FrequencyResponse(r12.model, r12.settings, high), "rms")
              if p.Omega > 1.0] if high else []
        top = max(sp, key=lambda p: p.value, default=None)
        out["c2_subharmonic_peak"] = float(top.Omega) if top else math.nan
        p1_D = [s for b in _roots(r12) for s in _stable_at(b, D_OMEGA)]
        p2_D = [s for b in subs for s in _stable_at(b, D_OMEGA)]
        out["c2_D_regime"] = int(bool(p1_D) and all(s is False for s in p1_D)
                                 and any(s is True for s in p2_D))
        p1_C = [s for b in _roots(r12) for s in _stable_at(b, C_OMEGA)]
        p2_C = [s for b in r12.branches if b.q == 2 for s in _stable_at(b, C_OMEGA)]
        out["c2_C_hbm"] = int(bool(p1_C) and all(s is False for s in p1_C)
                              and not any(s is True for s in p2_C))
        out["_C_period2_crossings"] = len(p2_C)
        out["_C_period4_branch"] = int(any(b.q == 4 and _crossings(b, C_OMEGA)
                                           for b in r12.branches))
        for q in ("p2p", "rms"):
            try:
                _, d = db_difference(r12, r1, q)
                out[f"_dB_{q}"] = float(np.max(np.abs(d))) if len(d) else math.nan
            except RuntimeError:  # the n_max 1 curve folds below 0.5: no single-valued ratio
                out[f"_dB_{q}"] = math.nan
        out["c2_nmax1_dB"] = out["_dB_p2p"]
        st = main12.stable
        below = (x12 < 0.9) & (st == 1)
        rms = main12.column("rms")
        out["c2_linear_lower"] = float(np.mean(rms[below] > linear_rms(r12.model, x12[below]))) \
            if below.any() else math.nan
        out["c2_super_active"] = super_active()
        if low.any() and A.shape[1] >= 4:
            lead = np.argmax(A[low][:, 1:4], axis=1)  # 0: k 2, 1: k 3, 2: k 4
            out["c2_parity"] = float(np.mean(lead != 1))
        else:
            out["c2_parity"] = math.nan
        band = (x12 > 0.6) & (x12 < 0.8)
        E = A[band] ** 2
        out["c2_first_three"] = float(np.min(E[:, :3].sum(1) / E.sum(1))) if band.any() \
            else math.nan
        out["c2_C_simulation"] = None  # filled in by c_by_simulation for the final sets
    return out


def c_by_simulation(params: dict[str, float], r12: FrequencyResponse | None = None,
                    quick: bool = False) -> dict:
    """The "C" regime by simulation at Omega 0.44: the periods found from rest and from the
    period-1 HBM orbit (None: no periodic state within the budget)."""
    from simulation.timedomain import SimulationOptions, simulate

    model = model_of("case2", params)
    w = C_OMEGA * model.reference_frequency()
    opts = SimulationOptions(rtol=1e-9, atol=1e-11, steady_tol=1e-8, record_samples=256,
                             max_periods=300 if quick else 1500)
    starts = [("rest", None)]
    if r12 is not None:
        main = _main(r12)
        cr = _crossings(main, C_OMEGA)
        if cr:
            starts.append(("hbm", main.solution(cr[0][0]).state(0.0)))
    periods = {}
    for label, y0 in starts:
        res = simulate(model, w, y0, 0.0, opts)
        periods[label] = res.period
    ok = all(p is None or p >= 4 for p in periods.values())
    return {"c2_C_simulation": int(ok), "_C_simulation_periods": periods}


def evaluate(variant: str, params: dict[str, float], H: int = 12,
             simulation: bool = False, quick: bool = False) -> dict:
    """Feature values of one variant at one parameter set, computed from scratch."""
    r = curves(variant, params, H)
    out = variant_values(variant, r[H], r[1])
    if simulation and variant == "case2":
        out.update(c_by_simulation(params, r[H], quick))
    return out


def score(values: dict, variants: Sequence[str]) -> tuple[int, int, float]:
    """(matched, scored, penalty) over the scored features of ``variants`` that have a
    value (a simulation feature not computed is left out)."""
    matched = total = 0
    penalty = 0.0
    for f in FEATURES:
        if f.variant not in variants or not f.scored:
            continue
        v = values.get(f.key)
        if f.simulation and v is None:
            continue
        total += 1
        m = f.matched(v)
        matched += bool(m)
        penalty += f.penalty(v)
    return matched, total, penalty


def rank_key(s: tuple[int, int, float]) -> tuple:
    return (-s[0], s[2])


# -- the search through the sweep engine --------------------------------------------------------
def case_variants(case: str) -> list[str]:
    return [v for v, d in VARIANTS.items() if d["case"] == case]


def sweep_values(study: runner.Study, case: str, label: str, grid=(), sample=None, H=12,
                 executor=None) -> list[dict]:
    """Run the sweeps of one case (every variant at n_max H and 1) over one grid or sample
    and return per task its parameters, feature values and score."""
    from clearance_hbm.sweep import SweepSpec, load_sweep, run_sweep, same_spec
    from formulation.residual import HBSettings

    from .sweeps import samples_for

    per_task: dict[int, dict] = {}
    base = {"Fm": 0.05, "Fp": 0.03, "zeta": 0.025}
    for variant in case_variants(case):
        loaded = {}
        lo, hi = VARIANTS[variant]["span"]
        for h in (H, 1):
            spec = SweepSpec(model_of(variant, base), grid, sample, lo, hi,
                             settings=HBSettings(h, samples_for(h)),
                             options=frf_options(variant, h), measures=("p2p",))
            folder = study.path(f"sweeps/{label}_{variant}_H{h}")
            rep = run_sweep(spec, folder, overwrite=not same_spec(folder, spec),
                            executor=executor, maps=False, progress=False)
            study.log(f"{label} {variant} n_max {h}: {rep.message}")
            loaded[h] = load_sweep(folder)
        s12, s1 = loaded[H], loaded[1]
        for _, row in s12.summary.iterrows():
            t = int(row["task"])
            entry = per_task.setdefault(t, {"task": t, **{p: float(row[p]) for p in
                                                          s12.parameters}, "values": {},
                                            "failed": []})
            row1 = s1.summary.loc[s1.summary["task"] == t].iloc[0]
            if row["status"] == "failed" or row1["status"] == "failed":
                entry["failed"].append(f"{variant}: {row['message'] or row1['message']}")
                continue
            try:
                r12 = FrequencyResponse(s12.model(t), s12.spec.settings, s12.branches(t))
                r1 = FrequencyResponse(s1.model(t), s1.spec.settings, s1.branches(t))
                entry["values"].update(variant_values(variant, r12, r1))
            except Exception as exc:  # a curve without a primary peak, say: reported
                entry["failed"].append(f"{variant}: {type(exc).__name__}: {exc}")
    out = []
    for t in sorted(per_task):
        e = per_task[t]
        e["score"] = score(e["values"], case_variants(case))
        out.append(e)
    return out


def best_of(rows: list[dict]) -> dict:
    return min(rows, key=lambda r: rank_key(r["score"]))


def refine_grid(center: dict, steps: dict, ranges: dict) -> tuple:
    from clearance_hbm.sweep import Grid

    axes = []
    for p in ("Fm", "Fp", "zeta"):
        lo, hi = ranges[p]
        vals = sorted({float(np.clip(center[p] + k * steps[p], lo, hi))
                       for k in (-1, 0, 1)})
        axes.append(Grid(p, tuple(vals)))
    return tuple(axes)


def scan_grid(center: dict, name: str, ranges: dict, n: int) -> tuple:
    """A one-parameter scan through ``center``: n values over +-40 % of it."""
    from clearance_hbm.sweep import Grid

    vals = {float(v) for v in center[name] * np.linspace(0.6, 1.4, n)} | {center[name]}
    return tuple(Grid(p, tuple(sorted(vals)) if p == name else (center[p],))
                 for p in ("Fm", "Fp", "zeta"))


def matched_interval(rows: list[dict], name: str, center: dict, keys: list[str]) -> tuple:
    """The contiguous range of ``name`` around its best value where every feature of
    ``keys`` stays matched (its ends: the last matching scan values)."""
    rows = sorted(rows, key=lambda r: r[name])
    xs = [r[name] for r in rows]
    ok = [all(FEATURE[k].matched(r["values"].get(k)) for k in keys) and not r["failed"]
          for r in rows]
    i0 = int(np.argmin([abs(x - center[name]) for x in xs]))
    if not ok[i0]:
        return (math.nan, math.nan)
    lo = hi = i0
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(xs) - 1 and ok[hi + 1]:
        hi += 1
    return (xs[lo], xs[hi])


# -- the study ----------------------------------------------------------------------------------
INFERRED = {"case1": {"Fm": 0.05, "Fp": 0.0035, "zeta": 0.025},
            "case2": {"Fm": 0.05, "Fp": 0.03, "zeta": 0.025}}


def params_of(model: SdofModel) -> dict[str, float]:
    p = model.parameters()
    return {"Fm": float(p["Fm"]), "Fp": float(p["Fp"]), "zeta": float(p["zeta"])}


def identified_sets(study: runner.Study | None = None) -> tuple[dict[str, dict], str] | None:
    """The sets to check and where they come from: ``formulation/cases.py``'s, else those the
    last run in the study's folder recorded."""
    f1, f2 = getattr(cases, "case1_identified", None), getattr(cases, "case2_identified", None)
    if f1 is not None and f2 is not None:
        return {"case1": params_of(f1()), "case2": params_of(f2())}, "formulation/cases.py"
    if study is None:
        return None
    import json

    path = study.path("summary.json")
    try:
        numbers = json.loads(path.read_text())["numbers"]
        sets = {case: {k: float(v) for k, v in numbers[f"{case}_identified"].items()}
                for case in RANGES}
    except (OSError, KeyError, ValueError, TypeError, AttributeError):
        return None
    # the check's own summary.json replaces that run's: keep its numbers in it
    for key, value in numbers.items():
        study.numbers.setdefault(key, value)
    return sets, str(path)


def _recorded_values(study: runner.Study) -> dict[str, str]:
    """The identified set's value of every feature in the last run's features.csv."""
    import csv

    try:
        with open(study.path("features.csv"), newline="") as fh:
            return {r["feature"]: r["identified_value"] for r in csv.DictReader(fh)}
    except (OSError, KeyError):
        return {}


def _same(recorded: str, value: Any) -> bool:
    """A recorded value (CSV text) against a recomputed one: equal to 1e-6 relative (the
    solver tolerances), both missing, or the same yes/no."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return recorded in ("", "nan", "None")
    try:
        r = float(recorded)
    except ValueError:
        return recorded == str(value)
    if math.isnan(r):
        return False
    return abs(r - float(value)) <= 1e-6 * max(1.0, abs(r))


def feature_table(study: runner.Study, sets: dict[str, dict[str, dict]], name: str) -> list:
    """features.csv: every feature with the paper's statement and each set's value."""
    cols: dict[str, list] = {"feature": [], "variant": [], "figure": [], "paper_target": [],
                             "reading": [], "quote": []}
    for label in sets:
        cols[f"{label}_value"] = []
        cols[f"{label}_matched"] = []
    rows = []
    for f in FEATURES:
        cols["feature"].append(f.key)
        cols["variant"].append(f.variant)
        cols["figure"].append(f.figure)
        cols["paper_target"].append(f.target)
        cols["reading"].append(f.reading)
        cols["quote"].append(f.quote)
        row = {"feature": f.key, "figure": f.figure, "target": f.target, "quote": f.quote}
        for label, per_case in sets.items():
            v = per_case[VARIANTS[f.variant]["case"]]["values"].get(f.key)
            m = f.matched(v)
            cols[f"{label}_value"].append(v)
            cols[f"{label}_matched"].append(m)
            row[label] = [v, m]
        rows.append(row)
    study.write_csv(name, cols)
    return rows


def print_table(study: runner.Study, rows: list, labels: Sequence[str]) -> None:
    def show(v):
        if v is None:
            return "-"
        if isinstance(v, float):
            return "nan" if math.isnan(v) else f"{v:.4g}"
        return str(v)

    head = f"  {'feature':<24}{'paper':<16}" + "".join(f"{lb:<22}" for lb in labels)
    study.say(head)
    for r in rows:
        marks = {True: " ok", False: " NO", None: ""}
        cells = "".join(f"{show(r[lb][0]) + marks[r[lb][1]]:<22}" for lb in labels)
        study.say(f"  {r['feature']:<24}{r['target']:<16}{cells}")


def evaluate_set(study: runner.Study, case: str, params: dict, H: int, quick: bool,
                 keep: dict | None = None) -> dict:
    """Every variant of one case at one set, from scratch, with the simulation features."""
    values: dict[str, Any] = {}
    responses = {}
    for variant in case_variants(case):
        r = curves(variant, params, H)
        responses[variant] = r
        values.update(variant_values(variant, r[H], r[1]))
        if variant == "case2":
            values.update(c_by_simulation(params, r[H], quick))
    if keep is not None:
        keep.update(responses)
    return {"params": params, "values": values, "score": score(values, case_variants(case))}


def draw_frfs(study: runner.Study, responses: dict[str, dict], H: int) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7.5, 9.5))
    for ax, variant in zip(axes, VARIANTS):
        for label, colour in (("inferred", "tab:blue"), ("identified", "tab:red")):
            r = responses.get(label, {}).get(variant)
            if r is None:
                continue
            w_r = r[H].reference_frequency
            for b in r[H].branches:
                x, y = b.omega / w_r, b.column("max")
                st = b.stable
                ax.plot(x, y, "-" if b.q == 1 else "--", color=colour, lw=1.0,
                        alpha=1.0 if b.q == 1 else 0.7,
                        label=f"{label} n_max {H}" if b.index == 0 else None)
                if (st == 0).any():
                    ax.plot(x[st == 0], y[st == 0], ".", color=colour, ms=1.5)
            b1 = _main(r[1])
            ax.plot(b1.omega / w_r, b1.column("max"), ":", color=colour, lw=1.0,
                    label=f"{label} n_max 1")
        ax.axhline(B, color="k", lw=0.5, ls="-.")
        ax.axhline(-B, color="k", lw=0.5, ls="-.")
        ax.set_title(f"{variant} (alpha {VARIANTS[variant]['alpha']:g}): delta_max "
                     "(dots: unstable; dashed: period 2 and 4)", fontsize=9)
        ax.set_xlabel("Omega")
        ax.set_ylabel("delta_max (rad)")
        ax.legend(fontsize=7)
    study.save_figure(fig, "frf_identified_vs_inferred.png")


def draw_landscape(study: runner.Study, rows: dict[str, list[dict]]) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, case in zip(axes, ("case1", "case2")):
        rs = rows.get(case, [])
        if not rs:
            continue
        x = np.array([r["Fp"] for r in rs])
        y = np.array([r["Fm"] for r in rs])
        c = np.array([r["score"][0] for r in rs])
        z = np.array([r["zeta"] for r in rs])
        sc = ax.scatter(x, y, c=c, s=20 + 600 * z, cmap="viridis", edgecolors="k",
                        linewidths=0.3)
        fig.colorbar(sc, ax=ax, label="features matched")
        b = best_of(rs)
        ax.plot(b["Fp"], b["Fm"], "r*", ms=14, label="best")
        ax.plot(INFERRED[case]["Fp"], INFERRED[case]["Fm"], "bs", mfc="none", ms=10,
                label="inferred")
        ax.set_xlabel("F_p")
        ax.set_ylabel("F_m")
        ax.set_title(f"{case}: every sampled and refined set (marker size: zeta)", fontsize=9)
        ax.legend(fontsize=7)
    study.save_figure(fig, "score_landscape.png")


def run(study: runner.Study) -> None:
    check = getattr(study.options, "check", False)
    cfg = QUICK if study.quick else FULL
    H = cfg["H"]
    clock = time.perf_counter()
    study.describe("fixed (stated)", {"b": B, "alpha Case 1": 0.0,
                                      "alpha Case 2": "0 (Fig. 7) and 0.25 (Figs. 8-11)"},
                   inferred=False)
    for case, p in INFERRED.items():
        study.describe(f"{case} inferred", p, inferred=True)
    for reason in RANGE_REASONS:
        study.note(f"range: {reason}")
    final: dict[str, dict[str, dict]] = {}
    responses: dict[str, dict] = {}
    if check:
        found = identified_sets(study)
        if found is None:
            raise InputError("--check needs case1_identified and case2_identified in "
                             "formulation/cases.py or a finished run's summary.json in "
                             f"{study.path('')} (run the identification first)")
        ident, source = found
        recorded = _recorded_values(study)
        final["identified"] = {}
        responses["identified"] = {}
        for case, p in ident.items():
            study.describe(f"{case} identified (from {source})", p, inferred=True,
                           why="identified from the text by this study")
            final["identified"][case] = evaluate_set(study, case, p, H, study.quick,
                                                     responses["identified"])
        rows = feature_table(study, final, "features_check.csv")
        print_table(study, rows, list(final))
        for case in ident:
            m, t, pen = final["identified"][case]["score"]
            study.report(f"check_{case}_matched", [m, t], f"{case} identified: features "
                         "matched of scored (from scratch)")
        if recorded:
            differ = [r["feature"] for r in rows if r["feature"] in recorded
                      and not _same(recorded[r["feature"]], r["identified"][0])]
            study.report("check_reproduced", not differ, "the recomputed feature table equals "
                         "the recorded one (1e-6 relative)")
            study.report("check_differing_features", differ, "features whose recomputed "
                         "value differs from the recorded one")
        study.report("seconds", time.perf_counter() - clock)
        return

    from clearance_hbm.sweep import LocalPool, Sample

    pool = LocalPool()
    allrows: dict[str, list[dict]] = {}
    best: dict[str, dict] = {}
    sharp: dict[str, dict] = {}
    try:
        for case, ranges in RANGES.items():
            t0 = time.perf_counter()
            sample = Sample(cfg["sobol"][case], tuple((p, *ranges[p]) for p in
                                                      ("Fm", "Fp", "zeta")), seed=14)
            rows = sweep_values(study, case, "sobol", sample=sample, H=H,
                                executor=pool.executor)
            allrows[case] = list(rows)
            b = best_of(rows)
            steps = {p: (ranges[p][1] - ranges[p][0]) / 8 for p in ranges}
            for k in range(cfg["rounds"]):
                grid = refine_grid(b, steps, ranges)
                rows = sweep_values(study, case, f"refine{k + 1}", grid=grid, H=H,
                                    executor=pool.executor)
                allrows[case] += rows
                b = best_of(allrows[case])
                steps = {p: s / 2 for p, s in steps.items()}
            best[case] = b
            study.report(f"{case}_search_seconds", time.perf_counter() - t0,
                         f"{case}: search time (s)")
            center = {p: b[p] for p in ("Fm", "Fp", "zeta")}
            keys = [f.key for f in FEATURES if f.variant in case_variants(case) and f.scored
                    and not f.simulation and f.matched(b["values"].get(f.key))]
            sharp[case] = {}
            for p in ("Fm", "Fp", "zeta") if cfg["scan"] else ():
                rows = sweep_values(study, case, f"scan_{p}", grid=scan_grid(
                    center, p, ranges, cfg["scan"]), H=H, executor=pool.executor)
                sharp[case][p] = matched_interval(rows, p, center, keys)
    finally:
        pool.close()

    # the final sets, from scratch, with the simulation features
    final = {"inferred": {}, "identified": {}}
    responses = {"inferred": {}, "identified": {}}
    for case in RANGES:
        final["inferred"][case] = evaluate_set(study, case, INFERRED[case], H, study.quick,
                                               responses["inferred"])
        p = {k: best[case][k] for k in ("Fm", "Fp", "zeta")}
        final["identified"][case] = evaluate_set(study, case, p, H, study.quick,
                                                 responses["identified"])
    rows = feature_table(study, final, "features.csv")
    print_table(study, rows, list(final))
    draw_frfs(study, responses, H)
    draw_landscape(study, allrows)

    cols: dict[str, list] = {"case": [], "task_set": [], "Fm": [], "Fp": [], "zeta": [],
                             "matched": [], "scored": [], "penalty": [], "failed": []}
    for case, rs in allrows.items():
        for r in rs:
            cols["case"].append(case)
            cols["task_set"].append(r.get("task"))
            for p in ("Fm", "Fp", "zeta"):
                cols[p].append(r[p])
            cols["matched"].append(r["score"][0])
            cols["scored"].append(r["score"][1])
            cols["penalty"].append(r["score"][2])
            cols["failed"].append("; ".join(r["failed"]))
    study.write_csv("search.csv", cols)

    for case in RANGES:
        ident, inf = final["identified"][case], final["inferred"][case]
        study.report(f"{case}_identified", ident["params"], f"{case}: identified set")
        study.report(f"{case}_identified_matched", list(ident["score"][:2]),
                     f"{case}: features matched / scored, identified set (with simulation)")
        study.report(f"{case}_inferred_matched", list(inf["score"][:2]),
                     f"{case}: features matched / scored, inferred set (with simulation)")
        study.report(f"{case}_samples", len(allrows[case]), f"{case}: parameter sets computed")
        study.report(f"{case}_failed_sets", sum(bool(r["failed"]) for r in allrows[case]),
                     f"{case}: sets where a curve failed (scored with what was computed)")
        for p, iv in sharp.get(case, {}).items():
            study.report(f"{case}_{p}_matched_range", list(iv),
                         f"{case}: {p} range (scan +-40 %) keeping every matched feature")
        unmatched = [f.key for f in FEATURES if f.variant in case_variants(case) and f.scored
                     and FEATURE[f.key].matched(ident["values"].get(f.key)) is not True]
        study.report(f"{case}_unmatched", unmatched, f"{case}: features the identified set "
                     "does not match")
        never = [f.key for f in FEATURES if f.variant in case_variants(case) and f.scored
                 and not f.simulation and not any(f.matched(r["values"].get(f.key))
                                                  for r in allrows[case])]
        study.report(f"{case}_never_matched", never, f"{case}: features no computed set "
                     "matches")
    extra = {k: final["identified"]["case2"]["values"].get(k) for k in
             ("_dB_rms", "_super_peak_Omega", "_C_simulation_periods", "_C_period4_branch")}
    study.report("case2_identified_details", extra, "case2 identified: rms dB, super-harmonic "
                 "peaks, C simulation periods, period-4 branch at C")
    study.report("seconds", time.perf_counter() - clock, "identification time (s)")
    if study.quick:
        study.note(f"quick version: n_max {H}, {cfg['sobol']} Sobol sets, no refinement or "
                   "scans; not an identification")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
