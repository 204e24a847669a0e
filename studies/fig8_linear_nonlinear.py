"""Fig. 8: linear versus nonlinear frequency response, delta_rms (about the mean) against Omega,
Case 2 with alpha = 0.25; nonlinear HBM (n_max = 12) stable and unstable, including the
sub-harmonic (period 2 tau_p) branch, and the linear response.

The paper: the fundamental peak starts at Omega = 1.00 (the linear, no-impact system), reduces
to Omega ~ 0.65 with single-sided impacts and saturates to Omega ~ 0.80 with double-sided
impacts; several super-harmonic responses appear below Omega = 0.40 and a sub-harmonic response
(period 2 tau_p, peak near Omega = 1.4) above Omega = 1.20; the linear curve cannot predict these
and its amplitudes are lower than the nonlinear ones, especially below Omega = 0.9.

The linear curve is Eq. (6) with alpha = 1 (f_s(delta) = delta, Section 1.1) in closed form:
delta_rms = T_p / sqrt(2 ((K - I w^2)^2 + (C w)^2)). The HBM points are checked against time
simulations started on the HBM orbit (an independent method), the linear closed form against a
simulation of the alpha = 1 model started from rest.
"""

from __future__ import annotations

import math
import sys
from typing import Sequence

import numpy as np
from scipy.signal import peak_prominences

from clearance_hbm.branch import FOLD, PERIOD_DOUBLING, Branch, FrequencyResponse
from clearance_hbm.peaks import branch_peaks
from clearance_hbm.plots import stability_runs
from formulation import cases
from formulation.models import SdofModel
from simulation.timedomain import simulate

from . import figures, runner
from .curves import branch_spans, largest_stable, special_omegas
from .sweeps import SWEEP_SIMULATION, concat, hbm_curve, response_columns

NAME = "fig8"
TITLE = "Fig. 8: linear vs nonlinear rms response, Case 2 (alpha = 0.25), HBM n_max = 12"
STABLE = "nonlinear HBM (stable solution)"
UNSTABLE = "nonlinear HBM (unstable solution)"
LINEAR = "linear analysis (alpha = 1)"
#: a simulation started on an HBM orbit converges like |mu|^k; points closer to a bifurcation
#: than this would take thousands of periods to settle
CHECK_MULTIPLIER = 0.9


def linear_rms(model: SdofModel, Omega: np.ndarray) -> np.ndarray:
    """delta_rms of Eq. (6) with alpha = 1 (a linear oscillator) at Omega = w / w_r, closed form."""
    (harmonic,) = model.excitation.harmonics
    w = np.asarray(Omega, dtype=float) * model.reference_frequency()
    return harmonic.amplitude / np.sqrt(2.0 * ((model.K - model.I * w**2) ** 2
                                               + (model.C * w) ** 2))


def linear_model(model: SdofModel) -> SdofModel:
    """The same model with alpha = 1: the clearance disappears (f_s(delta) = delta)."""
    return model.with_parameters(alpha=1.0)


def simulate_from_hbm(model, branch: Branch, i: int) -> dict:
    """Time simulation started on HBM point i of ``branch``: the orbit it settles on (period in
    excitation periods) and its differences to the HBM point in max, min, mean and rms."""
    sol = branch.solution(i)
    r = simulate(model, float(sol.omega), sol.state(0.0), options=SWEEP_SIMULATION)
    s = sol.summary()
    out = {"Omega": float(sol.omega / model.reference_frequency()), "q": branch.q,
           "sim_period": r.period or 0, "hbm_rms": s.rms, "sim_rms": r.summary.rms}
    for k in ("max", "min", "mean", "rms"):
        out[f"d_{k}"] = abs(getattr(r.summary, k) - getattr(s, k))
    return out


def report_peak(study: runner.Study, name: str, where: tuple[Branch, int] | None, q: int,
                w_r: float) -> None:
    """Report Omega and delta_rms of the peak found by largest_stable (nothing if none)."""
    if where is None:
        return
    b, i = where
    label = name.replace("subharmonic", "sub-harmonic")
    study.report(f"{name}_peak_Omega", float(b.omega[i] / w_r),
                 f"{label} peak (largest stable rms, period {q}) at Omega")
    study.report(f"{name}_peak_rms", float(b.column("rms")[i]), f"{label} peak delta_rms (rad)")


def draw_rms(ax, response: FrequencyResponse, model: SdofModel, span: tuple[float, float]) -> None:
    w_r = response.reference_frequency
    colours = {1: "k", 2: "tab:red"}
    labelled: set[str] = set()
    for b in response.branches:
        if not len(b):
            continue
        x, y = b.omega / w_r, b.column("rms")
        c = colours.get(b.q, "tab:purple")
        for start, stop, flag in stability_runs(b.stable):
            key = STABLE if flag == 1 else UNSTABLE
            label = key if b.q == 1 else f"{key.replace('HBM', 'HBM, period 2 tau_p')}"
            ax.plot(x[start:stop], y[start:stop], "-" if flag == 1 else "--", color=c,
                    lw=1.3 if flag == 1 else 0.9,
                    label=None if label in labelled else label)
            labelled.add(label)
    Om = np.linspace(span[0], span[1], 800)
    ax.plot(Om, linear_rms(model, Om), ":", color="tab:blue", lw=1.4, label=LINEAR)
    for kind, marker in ((FOLD, "o"), (PERIOD_DOUBLING, "s")):
        pts = [(s.omega / w_r, b.solution(s.index).summary().rms) for b in response.branches
               for s in b.special if s.kind == kind]
        if pts:
            ax.plot(*zip(*pts), marker, ms=4, mfc="none", mec="0.3", ls="none",
                    label="fold" if kind == FOLD else "period doubling")


def run(study: runner.Study) -> None:
    model = cases.case2(0.25)
    study.describe("Case 2", model.parameters(), inferred=True)
    span = (1.1, 1.6) if study.quick else (0.2, 1.6)
    response = hbm_curve(model, *span, harmonics=12, log=study.log)
    w_r = response.reference_frequency

    lin_cols = {"Omega": np.linspace(*span, 281)}
    lin_cols["rms"] = linear_rms(model, lin_cols["Omega"])
    study.write_csv("hbm.csv", concat(response_columns(response, "HBM n_max=12")))
    study.write_csv("linear.csv", lin_cols)
    if not study.quick:
        study.save_response(response, "response")

    fig, axes = figures.figure(2, 1, size=(7.0, 7.0))
    for ax, log in zip(axes, (False, True)):
        draw_rms(ax, response, model, span)
        if log:
            ax.set_yscale("log")
        figures.finish_axes(ax, "rms", xlabel=ax is axes[-1], legend=ax is axes[0])
    axes[0].set_title("Case 2, alpha = 0.25 (inferred parameters), HBM n_max = 12", fontsize=10)
    axes[1].set_title("the same, logarithmic ordinate", fontsize=9)
    study.save_figure(fig, "fig8.png")

    # -- where the curve's features are ---------------------------------------------------------
    study.report("folds_period1", special_omegas(response, FOLD, 1), "folds (period 1) at Omega")
    study.report("period_doublings", special_omegas(response, PERIOD_DOUBLING, 1),
                 "period doublings of the period-1 branch at Omega")
    study.report("period2_branches", branch_spans(response, 2),
                 "period-2 branches reached by switching (Omega range)")
    main = response.branches[0]
    Om, rms, stable = main.omega / w_r, main.column("rms"), main.stable
    if not study.quick:
        report_peak(study, "fundamental", largest_stable(response, 1, (0.5, 1.2)), 1, w_r)
        regimes = np.array([main.solution(i).regime().regime for i in range(len(main))])
        double = Om[regimes == "double_sided"]
        study.report("double_sided_Omega_range",
                     [float(double.min()), float(double.max())] if double.size else [],
                     "period-1 points with double-sided impacts span Omega")
        study.report("regimes_period1", sorted(set(regimes.tolist())),
                     "impact regimes met on the period-1 branch")
        # peaks located on the branch (clearance_hbm.peaks), kept where they stand 2e-3 rad
        # above the lower of the minima around them
        supers = [(p.Omega, p.value) for p in branch_peaks(main, "rms", w_r)
                  if span[0] <= p.Omega <= 0.4
                  and peak_prominences(rms, [p.index])[0][0] >= 2e-3]
        study.report("superharmonic_peaks", [[o, y] for o, y in supers],
                     "super-harmonic rms peaks below Omega 0.4 [Omega, delta_rms]")
        lin = linear_rms(model, Om)
        below = (Om < 0.9) & (stable == 1)
        above = (Om >= 0.9) & (stable == 1)
        study.report("share_nonlinear_above_linear_below_0.9",
                     float(np.mean(rms[below] > lin[below])),
                     "share of stable period-1 points below Omega 0.9 where nonlinear rms > linear")
        study.report("median_db_nonlinear_over_linear_below_0.9",
                     float(np.median(20 * np.log10(rms[below] / lin[below]))),
                     "median 20 log10(nonlinear / linear rms), stable points below Omega 0.9 (dB)")
        study.report("share_nonlinear_above_linear_from_0.9",
                     float(np.mean(rms[above] > lin[above])),
                     "share of stable period-1 points from Omega 0.9 where nonlinear rms > linear")
    report_peak(study, "subharmonic", largest_stable(response, 2, (1.2, span[1])), 2, w_r)

    # -- independent checks: time simulation ------------------------------------------------------
    windows = [(2, (1.2, span[1]))]
    if not study.quick:
        windows += [(1, (0.2, 0.4)), (1, (0.5, 1.2)), (1, (1.1, 1.6))]
    checks = []
    for q, window in windows:
        where = largest_stable(response, q, window, margin=CHECK_MULTIPLIER)
        if where is None:
            continue
        checks.append(simulate_from_hbm(model, *where))
        study.log(f"simulation check at Omega {checks[-1]['Omega']:.4f} (period {q})")
    study.write_csv("simulation_checks.csv", {k: [c[k] for c in checks] for k in checks[0]})
    study.report("check_Omegas", [c["Omega"] for c in checks],
                 "stable HBM points re-simulated (largest rms per window, |mu| < "
                 f"{CHECK_MULTIPLIER}) at Omega")
    study.report("check_periods_match", bool(all(c["sim_period"] == c["q"] for c in checks)),
                 "simulation keeps the HBM period at every checked point")
    study.report("check_max_error", float(max(max(c[f"d_{k}"] for k in ("max", "min", "mean",
                                                                           "rms"))
                                              for c in checks)),
                 "largest |NS - HBM| in max/min/mean/rms at the checked points (rad)")

    lin_model = linear_model(model)
    errs = []
    for Om_check in ((0.6,) if study.quick else (0.6, 1.0, 1.4)):
        r = simulate(lin_model, Om_check * w_r, None, options=SWEEP_SIMULATION)
        errs.append(abs(r.summary.rms - float(linear_rms(model, np.array(Om_check)))))
    study.report("linear_closed_form_error", float(max(errs)),
                 "linear closed form vs simulation of the alpha = 1 model from rest, "
                 "largest |d rms| (rad)")

    study.note("Case 2 parameters are inferred (Table 3 of the paper is missing): zeta 0.025, "
               "alpha 0.25, b 0.1745 rad, F_m 0.05, F_p 0.03")
    study.note("lines instead of the paper's symbols: stable solid, unstable dashed (the paper: "
               "circles stable, asterisks unstable, dots linear); the period-2 branch is red")
    if study.quick:
        study.note("quick version: Omega 1.1-1.6 only (the period doubling and the period-2 "
                   "branch)")
    else:
        _compare(study, model)


def _compare(study: runner.Study, m: SdofModel) -> None:
    """Notes on what the inferred parameters reproduce of the paper's description."""
    n = study.numbers
    peak = n.get("fundamental_peak_Omega")
    if peak is not None and not math.isclose(peak, 0.80, abs_tol=0.03):
        study.note(f"the fundamental peak (double-sided impacts) is at Omega {peak:.3f}, not ~0.80 "
                   "as in the paper; the inferred F_p may differ from Table 3's")
    if "no_impact" not in n.get("regimes_period1", []) and n.get("double_sided_Omega_range"):
        gap = m.excitation.mean / m.K + (1.0 - m.clearance.alpha) * m.clearance.b_plus \
            - m.clearance.b_plus
        study.note("with these parameters the response impacts at every computed frequency "
                   f"(delta_m = F_m + (1 - alpha) b sits only {gap:.4f} rad above b), so the "
                   "curve has no no-impact part peaking at Omega 1.00 (only the linear curve "
                   "peaks there), and no separate single-sided peak near ~0.65: the period-1 "
                   "branch turns double-sided at Omega "
                   f"{n['double_sided_Omega_range'][0]:.3f} (a kink in the rms curve) on its way "
                   "to the peak")
    supers = n.get("superharmonic_peaks", [])
    study.note(f"{len(supers)} super-harmonic peak(s) below Omega 0.4 found on the period-1 "
               "branch (paper: 'several')")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
