"""Figs. 14 and 15, Table 4: the crossover frequency "H" of Eqs. (28)-(29) and the super-harmonic
peaks (Omega_P/2, /3, /4) of the single-sided impact cases, mean point in the second stage
(Fig. 14, softening, Omega_P = 1) and in the first stage (Fig. 15, stiffening, Omega_P = 0.5).

The paper: H is where delta_min (Fig. 14) or delta_max (Fig. 15) of the n_max = 1 response
crosses the stiffness transition b, "easily calculated" by Eqs. (28)-(29),

    delta_m = F_m / (f w_1^2),  delta_p = F_p / (-w_p^2 + w_1^2 f),               (28)
    H = w_p / w_1 = ((w_1^2 f - F_p / delta_p) / w_1^2)^(1/2),                   (29)

with delta_p = delta_m - b, f = alpha (Fig. 14) or delta_p = b - delta_m, f = 1 (Fig. 15), "or
HBM with n_max = 1"; a super-harmonic Omega_P/k appears in the n_max = 12 curve when H lies
below it. Table 4 (F_p 0.01, b 10 deg, alpha 0.25): H = 0.21 -> /2, /3, /4 peaks (0.51-0.40,
0.33-0.29, 0.25-0.23); H = 0.23 -> /2, /3; H = 0.36 -> /2 only; H = 0.56 -> none.

What is computed here:
- Eqs. (28)-(29) read literally (``h_literal``); for the stated parameters its radicand is
  negative (Fig. 14) or it gives H above Omega_P (Fig. 15), see the notes.
- The same one-regime-at-a-time reasoning made consistent with the model (``h_one_regime``):
  the response is linear in the stage of the mean point until it first reaches b, so delta_m is
  that stage's static equilibrium and the amplitude is F_p / |k - Omega^2 + 2 i zeta Omega| with
  k the stage's stiffness (1 in the second stage, alpha in the first); undamped, this is Eq.
  (29) with f = k and delta_p the distance from delta_m to b.
- The computational definition (``h_hbm1``): the lowest Omega at which the n_max = 1 HBM
  solution's delta_min (delta_max) reaches b, by root finding on solve_point.
- Table 4's rows are made by solving for F_m so that H = 0.21, 0.23, 0.36, 0.56 (the caption of
  Table 4 lists every parameter but F_m). For a response that stays on the +b side of -b only
  delta - b matters and f_s(delta) = alpha b + g(delta - b), so F_m and b enter only through
  F_m - alpha b: sweeping b instead would give the same curves shifted by the change of b.
- Super-harmonic peaks: local maxima of delta_p2p along the period-1 n_max = 12 branch (arc-
  length order, so through folds) with a prominence >= PROMINENCE rad, other than the primary
  (the largest); each is assigned the order k >= 2 of its largest harmonic |X_k| (the resonant
  one at a k-th super-harmonic resonance). Two of them are checked by time simulation.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import brentq

from clearance_hbm.branch import Branch, FrequencyResponse
from clearance_hbm.point import PointOptions, solve_point
from formulation import cases
from formulation.models import SdofModel
from formulation.residual import HBSettings
from simulation.timedomain import simulate

from . import figures, runner
from .sweeps import SWEEP_SIMULATION, concat, hbm_curve, response_columns, samples_for

NAME = "fig14-15"
TITLE = "Figs. 14-15, Table 4: crossover frequency H and the super-harmonic peaks Omega_P/k"

ZETA, ALPHA, B = 0.025, 0.25, cases.B_10_DEG
FIG14_FP = 0.01
TABLE4_H = (0.21, 0.23, 0.36, 0.56)
#: Table 4's HBM (n_max = 12) column: Omega span of the /2, /3, /4 peaks, None = not observed
TABLE4_PEAKS = {0.21: ((0.51, 0.40), (0.33, 0.29), (0.25, 0.23)),
                0.23: ((0.51, 0.40), (0.33, 0.29), None),
                0.36: ((0.51, 0.40), None, None),
                0.56: (None, None, None)}
ORDERS = (2, 3, 4)
#: smallest delta_p2p prominence (rad) counted as a peak: 5 % of Fig. 14's F_p / K, far above
#: the continuation's numerical noise (< 1e-6 rad) and far below the /4 peak of Table 4's first
#: row; the measured prominences are written to the CSV so that the margin can be seen
PROMINENCE = 5e-4


# -- H: Eqs. (28)-(29) ----------------------------------------------------------------------------
def h_literal(Fm: float, Fp: float, alpha: float, b: float, mean_stage: int) -> float:
    """Eqs. (28)-(29) as printed (w_1 = 1): mean point in the second stage (``mean_stage`` 2,
    Fig. 14): f = alpha, delta_p = delta_m - b; first stage (1, Fig. 15): f = 1,
    delta_p = b - delta_m; delta_m = F_m / f. NaN where the radicand is negative."""
    f = alpha if mean_stage == 2 else 1.0
    delta_m = Fm / f
    delta_p = delta_m - b if mean_stage == 2 else b - delta_m
    radicand = f - Fp / delta_p
    return math.sqrt(radicand) if delta_p > 0 and radicand >= 0 else math.nan


def h_one_regime(Fm: float, Fp: float, alpha: float, b: float, zeta: float,
                 mean_stage: int) -> float:
    """Lowest Omega where the linear response of the mean point's stage (stiffness k = 1 or
    alpha, damping 2 zeta Omega) first reaches b: the root in Omega^2 of (k - x)^2 + 4 zeta^2 x
    = (F_p / d)^2, d = distance from the static delta_m to b. NaN if it already reaches b at
    Omega -> 0 (no crossover: impacts at every frequency) or never does."""
    k = 1.0 if mean_stage == 2 else alpha
    delta_m = Fm + (1.0 - alpha) * b if mean_stage == 2 else Fm / alpha
    d = delta_m - b if mean_stage == 2 else b - delta_m
    if d <= 0 or Fp / d >= k:
        return math.nan
    c = k - 2.0 * zeta**2
    disc = c * c - k * k + (Fp / d) ** 2
    if disc < 0:
        return math.nan
    x = c - math.sqrt(disc)
    return math.sqrt(x) if x > 0 else math.nan


def fm_for_h(H: float, Fp: float = FIG14_FP, alpha: float = ALPHA, b: float = B,
             zeta: float = ZETA) -> float:
    """F_m at which the mean point sits in the second stage and ``h_one_regime`` equals H."""
    return alpha * b + Fp / abs(1.0 - H * H + 2j * zeta * H)


def fig14_row(H: float) -> SdofModel:
    return SdofModel.normalised(zeta=ZETA, alpha=ALPHA, b=B, Fm=fm_for_h(H), Fp=FIG14_FP)


def margin(model: SdofModel, Omega: float, mean_stage: int, harmonics: int = 1,
           initial: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """delta_min - b (mean in the second stage) or b - delta_max (first stage) of the HBM
    solution at Omega: positive while the orbit stays in the mean point's stage."""
    settings = HBSettings(harmonics, samples_for(harmonics))
    sol = solve_point(model, Omega * model.reference_frequency(), settings,
                      PointOptions(homotopy=None, simulation_guess=False), initial=initial)
    if not sol.converged:
        raise RuntimeError(f"HBM n_max = {harmonics} did not converge at Omega {Omega}")
    s = sol.summary()
    b = model.clearance.b_plus
    return (s.min - b if mean_stage == 2 else b - s.max), sol.coefficients


def h_hbm1(model: SdofModel, mean_stage: int, Omega_hi: float = 0.99,
           step: float = 0.01) -> float:
    """The lowest Omega where the n_max = 1 HBM orbit reaches b, scanning up from Omega = step
    (each point from the previous solution) and refining by Brent's method; NaN if the orbit
    already crosses b at the first frequency or never below Omega_hi."""
    Om = step
    g, c = margin(model, Om, mean_stage)
    if g <= 0:
        return math.nan
    while Om + step <= Omega_hi:
        g_next, c_next = margin(model, Om + step, mean_stage, initial=c)
        if g_next <= 0:
            return brentq(lambda w, c=c: margin(model, w, mean_stage, initial=c)[0], Om,
                          Om + step, xtol=1e-9)
        Om, g, c = Om + step, g_next, c_next
    return math.nan


# -- super-harmonic peaks ------------------------------------------------------------------------
@dataclass
class Peak:
    order: int           # 1 for the primary, else the dominant harmonic k >= 2
    index: int           # point of the branch
    Omega: float
    p2p: float
    maximum: float
    minimum: float
    prominence: float
    span: tuple[float, float]  # Omega where p2p is half a prominence below the peak (right, left)
    stable: int
    points: tuple[int, int]  # branch points within the half-prominence width


def peaks_of(branch: Branch, w_r: float = 1.0, prominence: float = PROMINENCE) -> list[Peak]:
    """The primary peak and the super-harmonic peaks of a period-1 branch (module docstring)."""
    from scipy.signal import peak_prominences, peak_widths

    from clearance_hbm.peaks import branch_peaks

    Om = branch.omega / w_r
    p2p = branch.column("p2p")
    # the peaks located on the branch (clearance_hbm.peaks), at the branch points they were
    # located from, kept where they stand ``prominence`` above their surroundings
    located = {p.index: p for p in branch_peaks(branch, "p2p", w_r)}
    cand = np.array(sorted(located), dtype=int)
    if cand.size == 0:
        return []
    prom = peak_prominences(p2p, cand)
    keep = prom[0] >= prominence
    idx = cand[keep]
    props = {"prominences": prom[0][keep], "left_bases": prom[1][keep],
             "right_bases": prom[2][keep]}
    if idx.size == 0:
        return []
    _, _, left, right = peak_widths(p2p, idx, rel_height=0.5, prominence_data=(
        props["prominences"], props["left_bases"], props["right_bases"]))
    grid = np.arange(Om.size)
    primary = int(idx[np.argmax(p2p[idx])])
    hi, lo = branch.column("max"), branch.column("min")
    out = []
    for j, i in enumerate(idx):
        amp = branch.solution(int(i)).harmonic_amplitudes()
        # order 0: a bump of an n_max = 1 curve, which has no harmonic to attribute it to
        order = 1 if i == primary else (2 + int(np.argmax(amp[1:])) if amp.size > 1 else 0)
        ends = sorted((float(np.interp(left[j], grid, Om)), float(np.interp(right[j], grid, Om))))
        out.append(Peak(order, int(i), float(located[i].Omega), float(located[i].value),
                        float(hi[i]), float(lo[i]),
                        float(props["prominences"][j]), (ends[1], ends[0]),
                        int(branch.stable[i]),
                        (int(math.floor(left[j])), int(math.ceil(right[j])))))
    return out


def strongest(peaks: list[Peak], order: int) -> Peak | None:
    found = [p for p in peaks if p.order == order]
    return max(found, key=lambda p: p.prominence) if found else None


def simulate_peak(model: SdofModel, branch: Branch, peak: Peak, w_r: float = 1.0
                  ) -> dict[str, float]:
    """Simulate at the stable point of largest p2p within the peak's half-prominence width,
    started on the HBM orbit there; the simulated steady state's max/min against the HBM's. NaN
    if the peak has no stable point or the simulation does not settle on a period-1 orbit."""
    lo, hi = peak.points[0], min(len(branch), peak.points[1] + 1)
    p2p = np.where(branch.stable[lo:hi] == 1, branch.column("p2p")[lo:hi], -np.inf)
    out = {"Omega": math.nan, "hbm_max": math.nan, "hbm_min": math.nan, "sim_max": math.nan,
           "sim_min": math.nan, "error": math.nan}
    if not np.isfinite(p2p).any():
        return out
    i = lo + int(np.argmax(p2p))
    sol = branch.solution(i)
    r = simulate(model, float(branch.omega[i]), sol.state(0.0), options=SWEEP_SIMULATION)
    s = sol.summary()
    out.update(Omega=float(branch.omega[i] / w_r), hbm_max=s.max, hbm_min=s.min)
    if r.period == 1:
        out.update(sim_max=r.summary.max, sim_min=r.summary.min,
                   error=max(abs(r.summary.max - s.max), abs(r.summary.min - s.min)))
    return out


# -- the study -----------------------------------------------------------------------------------
def draw_case(ax, model: SdofModel, hbm12: FrequencyResponse, hbm1: FrequencyResponse,
              mean_stage: int, H: float, Omega_P: float, title: str, zoom: bool = False) -> None:
    prediction = "min" if mean_stage == 2 else "max"
    for q in ("max", "min"):
        figures.draw_hbm(ax, hbm12, q, figures.HBM12 if q == "max" else None, "-", "k",
                         periods=(1,))
    figures.draw_hbm(ax, hbm1, prediction, f"delta_{prediction} prediction ({figures.HBM1})",
                     "--", "tab:blue", periods=(1,))
    if zoom:  # -b is off scale: draw_transitions' label there would break the layout
        ax.axhline(model.clearance.b_plus, color="0.5", lw=0.8, ls="-.", label="+b")
    else:
        figures.draw_transitions(ax, model.clearance.b_plus, model.clearance.b_minus)
    for k in ORDERS:
        ax.axvline(Omega_P / k, color="tab:green", lw=0.6, ls=":")
        ax.annotate(f"/{k}", (Omega_P / k, 1.0), xycoords=("data", "axes fraction"),
                    xytext=(2, -10), textcoords="offset points", fontsize=7, color="tab:green")
    if math.isfinite(H):
        ax.axvline(H, color="tab:red", lw=0.9)
        ax.annotate("H", (H, 0.0), xycoords=("data", "axes fraction"), xytext=(3, 3),
                    textcoords="offset points", color="tab:red", fontsize=9)
    ax.set_title(title + f", Omega_P = {Omega_P:g}", fontsize=9)


def run(study: runner.Study) -> None:
    Hs = TABLE4_H
    span = (0.15, 1.3)
    table_rows = (0.36, 0.56) if study.quick else Hs
    if study.quick:
        span = (0.36, 0.8)  # the primary peak must be inside: it is the largest

    # H of the stated cases, three ways
    fig14, fig15 = cases.fig14(), cases.fig15()
    p14, p15 = fig14.parameters(), fig15.parameters()
    study.describe("Fig. 14 (stated)", {"zeta": ZETA, "alpha": ALPHA, "b": B, "Fm": p14["Tm"],
                                        "Fp": p14["Tp"]}, inferred=False)
    study.describe("Fig. 15 (stated)", {"zeta": ZETA, "alpha": ALPHA, "b": B, "Fm": p15["Tm"],
                                        "Fp": p15["Tp"]}, inferred=False)
    h14 = {"literal": h_literal(p14["Tm"], p14["Tp"], ALPHA, B, 2),
           "one_regime": h_one_regime(p14["Tm"], p14["Tp"], ALPHA, B, ZETA, 2),
           "hbm1": h_hbm1(fig14, 2)}
    h15 = {"literal": h_literal(p15["Tm"], p15["Tp"], ALPHA, B, 1),
           "one_regime": h_one_regime(p15["Tm"], p15["Tp"], ALPHA, B, ZETA, 1),
           "hbm1": h_hbm1(fig15, 1, step=0.002)}
    for k, v in h14.items():
        study.report(f"fig14_stated_H_{k}", v, f"Fig. 14 stated (F_m 0.05): H, {k}")
    for k, v in h15.items():
        study.report(f"fig15_H_{k}", v, f"Fig. 15 stated (F_m 0.0035): H, {k}")
    study.note("Eqs. (28)-(29) as printed (f = alpha, delta_m = F_m/alpha, delta_p = delta_m - "
               "b for Fig. 14; f = 1, delta_p = b - delta_m for Fig. 15) give "
               f"no real H (negative radicand) for Fig. 14 and H = "
               f"{h15['literal']:.4g} for Fig. 15, above its Omega_P = 0.5 although the paper "
               "finds its Omega_P/2 peak. The consistent reading takes f = the stiffness of the "
               "stage holding the mean point (1 for Fig. 14, alpha for Fig. 15, i.e. the two "
               "f's of the text swapped) and delta_m from that stage's static equilibrium; with "
               "damping it coincides with the n_max = 1 HBM crossover (the orbit is linear "
               "below H).")
    study.note(f"With Fig. 14's stated F_m = 0.05 the mean point is only F_m - alpha b = "
               f"{p14['Tm'] - ALPHA * B:.4f} rad above b, less than F_p/K = 0.01: delta_min < b "
               "at every frequency, so no H exists; Table 4's rows must differ in a parameter, "
               "and F_m (the one parameter its caption omits) is solved for each row's H.")

    # Table 4: F_m for each H, the HBM n_max = 1 check, HBM n_max = 12 peaks
    harmonics = 6 if study.quick else 12  # 6 resolve the /2 peak; the quick run must be short
    rows: dict[str, list] = {k: [] for k in (
        "H_target", "Fm", "H_literal", "H_one_regime", "H_hbm1", *(
            f"{w}_{k}" for k in ORDERS for w in ("predicted", "found", "Omega", "span_hi",
                                                 "span_lo", "p2p", "prominence")),
        *(f"paper_{k}" for k in ORDERS))}
    curves: dict[float, tuple] = {}
    peak_table: list[Peak] = []
    checks: list[dict] = []
    for H in Hs:
        model = fig14_row(H)
        Fm = model.parameters()["Tm"]
        h1 = h_hbm1(model, 2)
        rows["H_target"].append(H)
        rows["Fm"].append(Fm)
        rows["H_literal"].append(h_literal(Fm, FIG14_FP, ALPHA, B, 2))
        rows["H_one_regime"].append(h_one_regime(Fm, FIG14_FP, ALPHA, B, ZETA, 2))
        rows["H_hbm1"].append(h1)
        study.report(f"row{H}_Fm", Fm, f"Table 4 row H = {H}: F_m")
        study.report(f"row{H}_H_hbm1", h1, f"Table 4 row H = {H}: H from HBM n_max = 1")
        found: dict[int, Peak | None] = {k: None for k in ORDERS}
        if H in table_rows:
            study.log(f"Table 4 row H = {H}: HBM n_max = {harmonics}")
            hbm12 = hbm_curve(model, span[1], span[0], harmonics=harmonics, switching=False,
                              log=study.log)
            hbm1 = hbm_curve(model, span[1], span[0], harmonics=1, switching=False,
                             stability=False)
            curves[H] = (model, hbm12, hbm1)
            peaks = peaks_of(hbm12.branches[0])
            peak_table += peaks
            found = {k: strongest(peaks, k) for k in ORDERS}
            if H == min(table_rows):  # the row with the most peaks: check them by simulation
                for k in ORDERS:
                    if found[k] is not None:
                        check = simulate_peak(model, hbm12.branches[0], found[k])
                        checks.append({"case": f"Fig14 H={H}", "order": k, **check})
        for k, paper in zip(ORDERS, TABLE4_PEAKS[H]):
            pk = found[k]
            computed = H in table_rows
            rows[f"predicted_{k}"].append(bool(h1 < 1.0 / k))
            rows[f"found_{k}"].append(None if not computed else pk is not None)
            rows[f"Omega_{k}"].append(pk.Omega if pk else math.nan)
            rows[f"span_hi_{k}"].append(pk.span[0] if pk else math.nan)
            rows[f"span_lo_{k}"].append(pk.span[1] if pk else math.nan)
            rows[f"p2p_{k}"].append(pk.p2p if pk else math.nan)
            rows[f"prominence_{k}"].append(pk.prominence if pk else math.nan)
            rows[f"paper_{k}"].append("none" if paper is None else f"{paper[0]}-{paper[1]}")
            if computed:
                study.report(f"row{H}_peak{k}", None if pk is None else pk.Omega,
                             f"Table 4 row H = {H}: Omega_P/{k} peak at Omega (None: no peak; "
                             f"predicted {'yes' if h1 < 1.0 / k else 'no'}, paper "
                             f"{'none' if paper is None else f'{paper[0]}-{paper[1]}'})")
    study.write_csv("table4.csv", rows)
    computed = [i for i, H in enumerate(Hs) if H in table_rows]
    agree = sum(rows[f"predicted_{k}"][i] == rows[f"found_{k}"][i]
                for i in computed for k in ORDERS)
    study.report("table4_prediction_agrees", f"{agree}/{3 * len(computed)}",
                 "Table 4: cells where 'H < Omega_P/k' matches a found peak (HBM n_max = "
                 f"{harmonics})")
    paper_agree = sum((TABLE4_PEAKS[Hs[i]][j] is not None) == rows[f"found_{k}"][i]
                      for i in computed for j, k in enumerate(ORDERS))
    study.report("table4_paper_agrees", f"{paper_agree}/{3 * len(computed)}",
                 "Table 4: cells where our found / not found matches the paper's")

    # Fig. 15 (stated): stiffening, Omega_P = 0.5
    if not study.quick:
        study.log(f"Fig. 15: HBM n_max = {harmonics}")
        f15 = hbm_curve(fig15, 1.3, 0.1, harmonics=harmonics, switching=False, log=study.log)
        f15_1 = hbm_curve(fig15, 1.3, 0.1, harmonics=1, switching=False, stability=False)
        peaks15 = peaks_of(f15.branches[0])
        for k in ORDERS:
            pk = strongest(peaks15, k)
            study.report(f"fig15_peak{k}", None if pk is None else pk.Omega,
                         f"Fig. 15: Omega_P/{k} = {0.5 / k:.3f} peak at Omega (None: no peak)")
        pk2 = strongest(peaks15, 2)
        if pk2 is not None:
            checks.append({"case": "Fig15", "order": 2,
                           **simulate_peak(fig15, f15.branches[0], pk2)})
        primary = strongest(peaks15, 1)
        if primary is not None:
            study.report("fig15_primary_Omega", primary.Omega,
                         "Fig. 15: primary peak (stiffened from Omega_P = 0.5) at Omega")
        study.write_csv("fig15_hbm.csv", concat(response_columns(f15, "HBM n_max=12"),
                                                response_columns(f15_1, "HBM n_max=1")))
        fig, axes = figures.figure(2, 1, size=(7.5, 7.5))
        for ax, ylim in zip(axes, (None, (0.12, 0.3))):
            draw_case(ax, fig15, f15, f15_1, 1, h15["hbm1"], 0.5,
                      "Fig. 15: F_m 0.0035, F_p 0.04, mean point in the first stage"
                      + ("" if ylim is None else " (zoom on +b)"), zoom=ylim is not None)
            if ylim:
                ax.set_ylim(*ylim)
            figures.finish_axes(ax, ylabel="delta (rad)", xlabel=ax is axes[-1],
                                legend=ax is axes[0])
        study.save_figure(fig, "fig15.png")

    # the Fig. 14-like figure: one panel per Table 4 row
    fig, axes = figures.figure(len(curves), 1, size=(7.5, 2.3 * len(curves) + 0.8))
    for ax, (H, (model, hbm12, hbm1)) in zip(axes, curves.items()):
        draw_case(ax, model, hbm12, hbm1, 2, rows["H_hbm1"][Hs.index(H)], 1.0,
                  f"Table 4 row H = {H}: F_m = {model.parameters()['Tm']:.5f}, F_p 0.01 "
                  "(primary off scale)", zoom=True)
        ax.set_ylim(0.12, 0.26)
        figures.finish_axes(ax, ylabel="delta (rad)", xlabel=ax is axes[-1],
                            legend=ax is axes[0])
    study.save_figure(fig, "fig14_table4.png")
    study.write_csv("fig14_hbm.csv", concat(*(
        response_columns(c[1], f"H={H} HBM n_max=12") for H, c in curves.items()), *(
        response_columns(c[2], f"H={H} HBM n_max=1") for H, c in curves.items())))
    study.write_csv("peaks.csv", {
        "order": [p.order for p in peak_table], "Omega": [p.Omega for p in peak_table],
        "p2p": [p.p2p for p in peak_table], "prominence": [p.prominence for p in peak_table],
        "max": [p.maximum for p in peak_table], "min": [p.minimum for p in peak_table],
        "stable": [p.stable for p in peak_table]})
    if checks:
        study.write_csv("simulation_checks.csv", {k: [c[k] for c in checks] for k in checks[0]})
        errs = [c["error"] for c in checks]
        study.report("simulation_max_error", float(np.nanmax(errs)) if np.isfinite(
            errs).any() else math.nan,
            f"largest |NS - HBM(n_max = {harmonics})| of max/min at {len(checks)} "
            "super-harmonic peaks "
            "(stable point of largest p2p near each peak; simulation started on the HBM orbit)")
        study.report("simulation_checked", int(np.isfinite(errs).sum()),
                     "super-harmonic peaks checked by simulation (period-1 steady state found)")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
