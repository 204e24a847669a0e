"""Fig. 13: mean, max and min of delta against Omega for alpha = 0.25, 0.15 and 0 (F_m = F_p =
0.25, b = 1, zeta = 0.015, stated in the caption), and the paper's criterion for a sub-harmonic
resonance.

The paper (Section 6): the mean operating point delta_m "migrates back and forth from the
second stage of the stiffness to the first stage during the frequency sweep"; "an appearance of
sub-harmonic resonances would depend upon the separation l between the primary harmonic of the
compliant side (Omega_P1) and the mean operating point crossover position (G) ... When
l >= Omega_P1, a sub-harmonic resonance will appear." alpha = 0.25: Omega_P1 = 0.67, G "at
infinity" since delta_m stays in the first stage, a sub-harmonic around Omega = 1.34; alpha =
0.15: G = 1.2, Omega_P1 = 0.6, l >= Omega_P1 and an active sub-harmonic; alpha = 0: no
sub-harmonic.

Definitions used here (the paper gives none in formulas):

- G: every Omega where delta_m of the period-1 HBM branch (n_max = 12) crosses +b or -b, found by
  Brent's method in Omega with the HBM Newton-solved at each trial from the interpolated
  neighbouring coefficients (so it stays on that part of the branch). G of the criterion is the
  highest such crossing (coming down from high Omega, where delta_m sits at its static value,
  the first stage change); infinity if there is none.
- Omega_P1: the Omega of the largest delta_max on the period-1 branch (the primary resonance,
  which lies below the stiff stage's Omega = 1, on the compliant side).
- l = G - Omega_P1 (the alpha = 0.15 sentence: G = 1.2, Omega_P1 = 0.6, "l >= Omega_P1").
- "the HBM finds a sub-harmonic resonance": a period doubling of the period-1 branch above
  Omega_P1 from which a period-2 branch (genuine: sub-harmonic content > 1e-3) was switched.
"""

from __future__ import annotations

import math
import sys
from typing import Sequence

import numpy as np
import scipy.optimize

from clearance_hbm.branch import Branch, FrequencyResponse
from clearance_hbm.point import PointOptions, solve_point
from formulation import cases
from formulation.equations import Model
from simulation.timedomain import simulate

from . import figures, runner
from .sweeps import SWEEP_SIMULATION, concat, hbm_curve, response_columns

NAME = "fig13"
TITLE = "Fig. 13: delta_m, delta_max, delta_min for alpha = 0.25, 0.15, 0; crossover G and l"
ALPHAS = (0.25, 0.15, 0.0)
#: the paper's stated values (Section 6), for the same criterion with its own numbers
PAPER_OMEGA_P1 = {0.25: 0.67, 0.15: 0.6, 0.0: math.nan}
PAPER_G = {0.25: math.inf, 0.15: 1.2, 0.0: math.nan}
PAPER_SUBHARMONIC = {0.25: True, 0.15: True, 0.0: False}
MIN_SUBHARMONIC_CONTENT = 1e-3
COLOURS = {"mean": "k", "max": "tab:red", "min": "tab:blue"}
STYLES = {"mean": "-", "max": "-", "min": "-"}


def _mean_offset(branch: Branch, a, b, w: float, level: float):
    """The HBM at w (rad/s) by Newton from the coefficients interpolated between the branch
    points a and b, and its delta_m - level (NaN if Newton failed)."""
    t = (w - a.omega) / (b.omega - a.omega)
    guess = (1 - t) * a.coefficients + t * b.coefficients
    sol = solve_point(branch.model, float(w), branch.settings,
                      PointOptions(homotopy=None, simulation_guess=False), initial=guess)
    return sol, (sol.summary().mean - level if sol.converged else math.nan)


def _refine(branch: Branch, a, b, fa: float, fb: float, level: float):
    """(w, solution) where delta_m - level (fa, fb at the branch points a, b) vanishes between
    them, by Brent's method (scipy.optimize.brentq) in w to 1e-12 of w_r, the HBM
    Newton-solved at each trial; solution None if a corrector failed."""
    known = {a.omega: fa, b.omega: fb}
    solved = {}

    def offset(w: float) -> float:
        if w in known:
            return float(known[w])
        sol, f = _mean_offset(branch, a, b, w, level)
        if not math.isfinite(f):
            raise ArithmeticError  # the corrector failed
        solved[w] = sol
        return f

    try:
        w = scipy.optimize.brentq(offset, a.omega, b.omega,
                                  xtol=1e-12 * branch.model.reference_frequency(),
                                  full_output=True, disp=False)[0]
    except ArithmeticError:
        return math.nan, None
    return w, solved.get(w)


def crossings(branch: Branch, level: float) -> list[dict]:
    """Every Omega where delta_m of ``branch`` crosses ``level``, refined between the two
    bracketing branch points (:func:`_refine`)."""
    w_r = branch.model.reference_frequency()
    mean = branch.column("mean") - level
    out = []
    for i in np.flatnonzero(np.sign(mean[:-1]) * np.sign(mean[1:]) < 0):
        a, b = branch.points[i], branch.points[i + 1]
        w, sol = _refine(branch, a, b, mean[i], mean[i + 1], level)
        if sol is None:  # the corrector failed: linear interpolation between the two points
            w = a.omega + (b.omega - a.omega) * mean[i] / (mean[i] - mean[i + 1])
        flags = {int(branch.stable[i]), int(branch.stable[i + 1])}
        upper = mean[i] if a.omega > b.omega else mean[i + 1]  # delta_m - level above in Omega
        out.append({"Omega": float(w / w_r), "level": level, "index": int(i),
                    "located": sol is not None, "solution": sol,
                    "stable": 1 if flags == {1} else 0 if flags == {0} else -1,
                    "above": "second" if (upper > 0) == (level > 0) else "first"})
    return out


def primary_peak(branch: Branch) -> tuple[float, float, int]:
    """(Omega, delta_max, index) of the largest delta_max on the branch."""
    y = branch.column("max")
    i = int(np.argmax(y))
    return float(branch.omega[i] / branch.model.reference_frequency()), float(y[i]), i


def subharmonic_branches(response: FrequencyResponse, above: float) -> list[Branch]:
    """Genuine period-2 branches switched from the period-1 branch at a doubling above
    ``above`` (Omega)."""
    w_r = response.reference_frequency
    parent = response.branches[0]
    found = []
    for b in response.branches:
        if b.q != 2 or b.parent != parent.index or not len(b) or b.origin is None:
            continue
        sp = parent.special[b.origin]
        content = max(b.solution(i).subharmonic_content() for i in range(len(b)))
        if sp.omega / w_r > above and content > MIN_SUBHARMONIC_CONTENT:
            found.append(b)
    return found


def validate(model: Model, sol, label: str) -> dict:
    """Simulate from the HBM orbit's state: the orbit the integrator settles on (period, mean,
    max, min) against the HBM's; an unstable or wrong HBM orbit would drift away."""
    r = simulate(model, sol.omega, sol.state(0.0), options=SWEEP_SIMULATION)
    s, h = r.summary, sol.summary()
    return {"what": label, "Omega": sol.omega / model.reference_frequency(),
            "q_hbm": sol.q, "period_ns": r.period or 0,
            "mean_hbm": h.mean, "mean_ns": s.mean, "max_hbm": h.max, "max_ns": s.max,
            "min_hbm": h.min, "min_ns": s.min,
            "error": max(abs(s.mean - h.mean), abs(s.max - h.max), abs(s.min - h.min)),
            "max_multiplier_ns": float(np.abs(r.multipliers).max()) if r.multipliers is not None
            else math.nan}


def one_alpha(study: runner.Study, alpha: float, span: tuple[float, float], H: int, ax,
              quick: bool = False) -> tuple[dict, list[dict], list[dict], FrequencyResponse]:
    model = cases.fig12(alpha)
    study.describe(f"alpha {alpha:g}", model.parameters(), inferred=False)
    response = hbm_curve(model, span[1], span[0], harmonics=H, max_period=2, log=study.log)
    main = response.branches[0]
    b = model.clearance.b_plus
    cross = sorted(crossings(main, b) + crossings(main, -model.clearance.b_minus),
                   key=lambda c: -c["Omega"])
    G = cross[0]["Omega"] if cross else math.inf
    P1, P1_max, _ = primary_peak(main)
    ell = G - P1
    predicted = bool(ell >= P1)
    subs = subharmonic_branches(response, P1)
    w_r = response.reference_frequency
    if subs:
        pd = [main.special[s.origin].omega / w_r for s in subs]
        back = [s.rejoin[0] / w_r if s.rejoin else math.nan for s in subs]
        window = (min(pd + back), max(pd + back))
        top = max(subs, key=lambda s: float(s.column("max").max()))
        j = int(np.argmax(top.column("max")))
        sub_peak = float(top.omega[j] / w_r)
    else:
        window, sub_peak = (math.nan, math.nan), math.nan
    found = bool(subs)
    row = {"alpha": alpha, "G": G, "G_crossings": len(cross), "Omega_P1": P1,
           "delta_max_P1": P1_max, "l": ell, "predicted": predicted, "found": found,
           "agree": predicted == found, "pd_window_lo": window[0], "pd_window_hi": window[1],
           "subharmonic_peak_Omega": sub_peak,
           "two_Omega_P1_in_window": bool(window[0] <= 2 * P1 <= window[1]) if found else False,
           "paper_Omega_P1": PAPER_OMEGA_P1[alpha], "paper_G": PAPER_G[alpha],
           "paper_subharmonic": PAPER_SUBHARMONIC[alpha],
           "predicted_with_paper_Omega_P1": bool(G - PAPER_OMEGA_P1[alpha] >=
                                                 PAPER_OMEGA_P1[alpha])
           if math.isfinite(PAPER_OMEGA_P1[alpha]) else None}

    # by simulation: the mean point at every crossover (G only in the quick version; not where
    # both neighbours on the branch are unstable; their flags disagree where a crossover is
    # close to a bifurcation) and the stable period-2 orbit of largest delta_max
    checks = []
    for c in cross[:1] if quick else cross:
        if c["solution"] is not None and c["stable"] != 0:
            checks.append(validate(model, c["solution"], f"mean point at G = {c['Omega']:.4f}"))
    for s in subs[:1]:
        stable = np.flatnonzero(s.stable == 1)
        if stable.size and not (quick and checks):
            j = stable[int(np.argmax(s.column("max")[stable]))]
            checks.append(validate(model, s.solution(int(j)), "period-2 orbit"))

    # the figure panel
    for q in ("max", "mean", "min"):
        figures.draw_hbm(ax, response, q, f"delta_{'m' if q == 'mean' else q}", STYLES[q],
                         COLOURS[q], periods=(1,))
        figures.draw_hbm(ax, response, q, "period 2" if q == "mean" and subs else None, "-",
                         "tab:green", lw=0.9, periods=(2,))
    figures.draw_transitions(ax, model.clearance.b_plus, model.clearance.b_minus)
    for c in cross:
        ax.plot(c["Omega"], c["level"], "kD", ms=4)
    if math.isfinite(G):
        ax.axvline(G, color="0.3", lw=0.8, ls=":")
        ax.annotate("G", (G, 0.02), xycoords=("data", "axes fraction"), fontsize=9,
                    xytext=(3, 0), textcoords="offset points")
    ax.axvline(P1, color="0.3", lw=0.8, ls=":")
    ax.annotate("Omega_P1", (P1, 0.02), xycoords=("data", "axes fraction"), fontsize=8,
                xytext=(-48, 0), textcoords="offset points")
    for v in checks:
        ax.plot([v["Omega"]] * 3, [v["mean_ns"], v["max_ns"], v["min_ns"]], "*", mec="k",
                mfc="none", ms=8, label="NS check" if v is checks[0] else None)
    ax.set_ylim(-4.0, 4.0)
    ax.set_title(f"alpha = {alpha:g}: G = {G:.4g}, Omega_P1 = {P1:.4g}, l = {ell:.4g} "
                 f"(delta_max peak {P1_max:.3g} rad, clipped)", fontsize=8)
    figures.finish_axes(ax, ylabel="delta (rad)", xlabel=False, legend=True)
    return row, cross, checks, response


def subharmonic_region(study: runner.Study, H: int) -> None:
    """Where sub-harmonics exist over alpha: the period-doubling locus of the alpha = 0.25
    curve continued in (alpha, Omega) down to alpha = 0 (its turning point in alpha is where
    the period-doubling interval, and so the period-2 region, closes)."""
    from clearance_hbm.frf import FRFOptions
    from clearance_hbm.loci import LocusOptions, locus, plot_loci
    from formulation.residual import HBSettings

    result = locus(cases.fig12(0.25), "period-doubling", "alpha", 0.0, 0.25, 1.0, 2.6,
                   HBSettings(H, max(256, 20 * (2 * H + 1))),
                   LocusOptions(frf=FRFOptions(branch_switching=False)))
    fig, ax = figures.figure(1, 1, size=(6.5, 4.5))
    ax = ax[0] if isinstance(ax, (list, tuple, np.ndarray)) else ax
    plot_loci(result, None, ax=ax)
    for alpha in ALPHAS:
        ax.axvline(alpha, color="0.6", lw=0.8, ls=":")
    ax.set_title("Fig. 13 case: period-doubling locus (boundary of the period-2 region)",
                 fontsize=10)
    study.save_figure(fig, "fig13_subharmonic_region.png")
    pts = [p for lc in result.loci for p in lc.points]
    study.write_csv("fig13_subharmonic_region.csv", {
        "alpha": [p.parameter for p in pts], "Omega": [p.omega for p in pts],
        "locus": [lc.index for lc in result.loci for _ in lc.points]})
    ends = [e for e in result.events if e.kind == "doubling_interval_end"]
    closes = min((e.parameter for e in ends), default=float("nan"))
    study.report("subharmonic_region_closes_at_alpha", closes, "alpha below which the "
                 "period-doubling locus (the period-2 region's boundary) has no point")
    if ends:
        study.report("subharmonic_region_closes_at_Omega", ends[0].omega,
                     "Omega where the two doublings meet")
    study.report("subharmonic_region_loci", [lc.messages for lc in result.loci],
                 "how each locus ended")
    study.note(f"Period-doubling locus (n_max = {H}): the doublings of the alpha = 0.25 curve "
               f"at Omega {', '.join(f'{lc.start.omega:.4g}' for lc in result.loci)} lie on one "
               f"locus that closes at alpha = {closes:.4g}; below it no period doubling, hence "
               "no period-2 branch, exists in Omega 1.0-2.6 (the paper: none at alpha = 0).")


def run(study: runner.Study) -> None:
    span, H = ((0.6, 2.0), 4) if study.quick else ((0.25, 2.0), 12)
    subharmonic_region(study, H)
    fig, axes = figures.figure(3, 1, size=(7.5, 9.0))
    rows, all_cross, all_checks, tables = [], [], [], []
    for alpha, ax in zip(ALPHAS, axes):
        row, cross, checks, response = one_alpha(study, alpha, span, H, ax, study.quick)
        rows.append(row)
        all_cross += [{"alpha": alpha, **{k: c[k] for k in ("Omega", "level", "stable",
                                                             "located", "above")}}
                      for c in cross]
        all_checks += [{"alpha": alpha, **v} for v in checks]
        tables.append(response_columns(response, f"alpha={alpha:g}"))
        tables[-1]["alpha"] = [alpha] * len(tables[-1]["Omega"])
    axes[-1].set_xlabel("Omega")
    study.save_figure(fig, "fig13.png")
    study.write_csv("fig13_hbm.csv", concat(*tables))
    study.write_csv("fig13_criterion.csv", {k: [r[k] for r in rows] for k in rows[0]})
    if all_cross:
        study.write_csv("fig13_crossings.csv", {k: [c[k] for c in all_cross]
                                                for k in all_cross[0]})
    if all_checks:
        study.write_csv("fig13_simulation_checks.csv", {k: [c[k] for c in all_checks]
                                                        for k in all_checks[0]})

    study.say(f"  {'alpha':>5} {'G':>8} {'Omega_P1':>8} {'l':>8} {'l>=P1':>6} {'found':>6} "
              f"{'agree':>6}  PD window / sub-harmonic peak")
    for r in rows:
        study.say(f"  {r['alpha']:5.2f} {r['G']:8.4f} {r['Omega_P1']:8.4f} {r['l']:8.4f} "
                  f"{str(r['predicted']):>6} {str(r['found']):>6} {str(r['agree']):>6}  "
                  f"{r['pd_window_lo']:.4f}-{r['pd_window_hi']:.4f} / "
                  f"{r['subharmonic_peak_Omega']:.4f}")
    for r in rows:
        tag = f"alpha{r['alpha']:g}"
        study.report(f"{tag}_crossings", [[round(c["Omega"], 5), "+b" if c["level"] > 0
                                           else "-b", c["above"]]
                                          for c in all_cross if c["alpha"] == r["alpha"]],
                     f"alpha {r['alpha']:g}: delta_m crosses +-b at Omega (level, stage of "
                     "delta_m just above in Omega)")
        for k in ("G", "Omega_P1", "l", "predicted", "found", "agree", "pd_window_lo",
                  "pd_window_hi", "subharmonic_peak_Omega", "two_Omega_P1_in_window",
                  "predicted_with_paper_Omega_P1"):
            study.report(f"{tag}_{k}", r[k], f"alpha {r['alpha']:g}: {k}")
    study.report("criterion_agrees", [r["agree"] for r in rows],
                 "criterion l >= Omega_P1 agrees with the HBM, alpha 0.25 / 0.15 / 0")
    errs = [c["error"] for c in all_checks if c["period_ns"] == c["q_hbm"]]
    study.report("simulation_checks", len(all_checks), "simulation checks (started on the HBM "
                 "orbit)")
    study.report("simulation_checks_same_period", len(errs), "of them settling on an orbit of "
                 "the HBM's period")
    study.report("simulation_max_error", float(max(errs)) if errs else float("nan"),
                 "largest |NS - HBM| in mean/max/min at those checks")
    study.note("Omega_P1 is taken as the peak of delta_max of the period-1 curve: "
               + ", ".join(f"{r['Omega_P1']:.3f} (delta_max {r['delta_max_P1']:.2f} rad) for "
                           f"alpha {r['alpha']:g}" for r in rows)
               + "; the paper reads 0.67 (alpha 0.25) and 0.6 (alpha 0.15). The figure is "
               "clipped at +-4 rad.")
    study.note("The simulation checks start on the HBM orbit (its state at t = 0) and integrate "
               "until periodic: they test that the HBM orbit is a stable periodic solution of "
               "the equation of motion, not that it is reached from rest.")
    if study.quick:
        study.note(f"quick version: n_max = {H}, Omega {span[0]}-{span[1]}, one simulation check "
                   "per alpha")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
