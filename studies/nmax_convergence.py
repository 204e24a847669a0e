"""Number of harmonics (the paper's Section 5 question, answered with numbers): convergence of the
primary resonance peak and of the super-harmonic peaks near Omega_P/2, /3, /4 with n_max = 1 ...
24, for the Fig. 8/9 case (Case 2, alpha = 0.25, inferred parameters) and Fig. 14 (stated).

The paper uses n_max = 12 throughout; it says the n_max = 1 and 12 curves differ by 10-15 dB in
the super-harmonic regime (0 < Omega < 0.5), that "the number of super-harmonic peaks that could
be calculated by the HBM code depend strictly upon n_max", that the first three harmonics
dominate the primary resonance and that "one must include at least 3 harmonics".

Per n_max: the HBM curve (period 1, AFT with N = samples_for(n_max) >= 10 (2 n_max + 1)), its
primary peak (largest delta_max and its Omega) and its super-harmonic peaks (local maxima of
delta_p2p along the branch with prominence >= 5e-4 rad, each assigned the order of its largest
harmonic k >= 2; the detector of studies/fig14_15_crossover_h.py), and their differences to
n_max = 24. The independent check: at the stable n_max = 24 point of largest p2p near each peak,
a time simulation (started on that orbit) gives the steady state's max/min; the HBM with each
n_max is then solved by Newton at that frequency from the simulated orbit's own Fourier
coefficients, and its max/min compared with the simulation's.
"""

from __future__ import annotations

import math
import sys
from typing import Sequence

import numpy as np

from formulation import cases

from . import figures, runner
from .curves import extreme
from .fig14_15_crossover_h import Peak, peaks_of, strongest
from .sweeps import SimulationSweep, hbm_at_sweep, hbm_curve, response_columns, concat
from .sweeps import SWEEP_SIMULATION, COEFFICIENT_HARMONICS
from simulation.timedomain import simulate

NAME = "nmax"
TITLE = "Number of harmonics: convergence of the primary and super-harmonic peaks, n_max 1..24"

NMAX = (1, 2, 3, 4, 6, 8, 12, 16, 20, 24)
ORDERS = (2, 3, 4)
#: check points keep this distance from |mu| = 1 (see check_points)
CHECK_MARGIN = 0.1
#: a simulation whose p2p differs from the HBM orbit it started on by more than this share
#: has left it for another orbit (see check_points), and of how many candidates in a peak
STAYED, CANDIDATES = 0.1, 4
#: the tolerances "how many harmonics are needed" is answered for
TOLERANCES = {"1e-3 rad": lambda err, ref: err < 1e-3, "1 %": lambda err, ref: err < 0.01 * ref}


def smallest_nmax(nmax: Sequence[int], errors: Sequence[float], reference: float,
                  test) -> int | None:
    """Smallest n_max from which on every larger n_max's error passes ``test``."""
    answer = None
    for n, e in zip(reversed(nmax), reversed(errors)):
        if not (np.isfinite(e) and test(e, abs(reference))):
            break
        answer = n
    return answer


def check_points(model, branch, peaks: list[Peak]) -> tuple[SimulationSweep, list[int]]:
    """Simulated steady states at the stable reference-branch point of largest p2p within each
    peak's half-prominence width, started on the HBM orbit there (a SimulationSweep, so that
    hbm_at_sweep applies), and the indices in ``peaks`` of the peaks checked. Points within
    CHECK_MARGIN of |mu| = 1 are passed over: at a fold tip the orbit exists only for n_max
    whose fold lies beyond that frequency, which would turn a comparison of accuracy into one
    of fold positions. So are points whose simulation leaves the orbit it started on (its
    p2p off by more than STAYED): the ODE's own fold lies on the near side of the point
    (Fig. 14's Omega_P/2 peak at n_max 4, Omega 0.37404, |mu| 0.85: the simulation settled
    at p2p 0.082 against the HBM's 0.115), and the next candidate of largest p2p is taken,
    up to CANDIDATES of them."""
    Om, period, coefficients, checked = [], [], [], []
    values = {k: [] for k in ("mean", "max", "min", "rms", "p2p")}
    stable, p2p = branch.stable, branch.column("p2p")
    for j, pk in enumerate(peaks):
        lo, hi = pk.points[0], min(len(branch), pk.points[1] + 1)
        mu = np.array([np.abs(pt.multipliers).max() for pt in branch.points[lo:hi]])
        cand = np.where((stable[lo:hi] == 1) & (mu < 1.0 - CHECK_MARGIN), p2p[lo:hi], -np.inf)
        order = [lo + int(k) for k in np.argsort(-cand, kind="stable")[:CANDIDATES]
                 if np.isfinite(cand[k])]
        got = _staying(model, branch, order, p2p)
        if got is None:
            continue
        i, r = got
        checked.append(j)
        Om.append(float(branch.omega[i] / model.reference_frequency()))
        period.append(r.period or 0)
        coefficients.append(r.coefficients(COEFFICIENT_HARMONICS) if r.period else None)
        for k in values:
            values[k].append(getattr(r.summary, k))
    return SimulationSweep("NS", np.array(Om), np.array(period, dtype=int),
                           {k: np.array(v) for k, v in values.items()}, None, 0.0,
                           coefficients), checked


def _staying(model, branch, order: list[int], p2p: np.ndarray):
    """(i, simulation) at the first point i of ``order`` whose simulation started on the HBM
    orbit stays on it (p2p within STAYED), or None."""
    for i in order:
        r = simulate(model, float(branch.omega[i]), branch.solution(i).state(0.0),
                     options=SWEEP_SIMULATION)
        if abs(r.summary.p2p - p2p[i]) <= STAYED * p2p[i]:
            return i, r
    return None


def one_case(study: runner.Study, label: str, tag: str, model, span: tuple[float, float],
             nmax: Sequence[int], inferred: bool) -> None:
    p = model.parameters()
    study.describe(label, {"zeta": p["C"] / 2.0, "alpha": p["alpha"], "b": p["b"],
                           "Fm": p["Tm"], "Fp": p["Tp"]}, inferred=inferred)
    curves, peaks = {}, {}
    for n in nmax:
        # stability only where it is used: the reference curve's stable points for simulation
        curves[n] = hbm_curve(model, span[1], span[0], harmonics=n, switching=False,
                              stability=n == nmax[-1], log=study.log)
        peaks[n] = peaks_of(curves[n].branches[0])
    ref_n = nmax[-1]
    table: dict[str, list] = {"n_max": list(nmax), "primary_Omega": [], "primary_max": [],
                              "primary_diff": []}
    for k in ORDERS:
        table |= {f"peak{k}_Omega": [], f"peak{k}_p2p": [], f"peak{k}_diff": []}
    ref_primary = extreme(curves[ref_n], "max")
    ref_peaks = {k: strongest(peaks[ref_n], k) for k in ORDERS}
    for n in nmax:
        Om, value = extreme(curves[n], "max")
        table["primary_Omega"].append(Om)
        table["primary_max"].append(value)
        table["primary_diff"].append(abs(value - ref_primary[1]))
        for k in ORDERS:
            pk, ref = strongest(peaks[n], k), ref_peaks[k]
            table[f"peak{k}_Omega"].append(pk.Omega if pk else math.nan)
            table[f"peak{k}_p2p"].append(pk.p2p if pk else math.nan)
            table[f"peak{k}_diff"].append(abs(pk.p2p - ref.p2p) if pk and ref else math.nan)
    study.write_csv(f"{tag}_peaks.csv", table)
    study.write_csv(f"{tag}_hbm.csv", concat(*(response_columns(curves[n], f"HBM n_max={n}")
                                               for n in nmax)))
    study.report(f"{tag}_primary_nmax{ref_n}", list(ref_primary),
                 f"{label}: primary peak (Omega, delta_max) with n_max = {ref_n}")
    study.report(f"{tag}_primary_diff", dict(zip(map(str, nmax), table["primary_diff"])),
                 f"{label}: |primary peak delta_max - n_max {ref_n}| per n_max")
    for test, fn in TOLERANCES.items():
        study.report(f"{tag}_primary_nmax_needed_{test.replace(' ', '')}",
                     smallest_nmax(nmax, table["primary_diff"], ref_primary[1], fn),
                     f"{label}: smallest n_max with primary peak within {test} of n_max "
                     f"{ref_n} (and every larger n_max too)")
    for k in ORDERS:
        present = [n for n, pk in zip(nmax, table[f"peak{k}_Omega"]) if np.isfinite(pk)]
        study.report(f"{tag}_peak{k}_present", present,
                     f"{label}: n_max whose curve has an Omega_P/{k} super-harmonic peak")
        if ref_peaks[k] is not None:
            study.report(f"{tag}_peak{k}_nmax{ref_n}", [ref_peaks[k].Omega, ref_peaks[k].p2p],
                         f"{label}: Omega_P/{k} peak (Omega, p2p) with n_max = {ref_n}")
            study.report(f"{tag}_peak{k}_nmax_needed_1%",
                         smallest_nmax(nmax, table[f"peak{k}_diff"], ref_peaks[k].p2p,
                                       TOLERANCES["1 %"]),
                         f"{label}: smallest n_max with the Omega_P/{k} peak's p2p within 1 % "
                         f"of n_max {ref_n}")

    # independent check by simulation at the reference peaks' frequencies
    # named by the peak, not by the check point's Omega (which moves with the recorded points)
    targets = [(name, pk) for name, pk in [("primary", strongest(peaks[ref_n], 1)),
                                           *((f"peak{k}", ref_peaks[k]) for k in ORDERS)] if pk]
    sims, checked = check_points(model, curves[ref_n].branches[0], [pk for _, pk in targets])
    peak_names = [targets[j][0] for j in checked]
    errors = {}
    for n in nmax:
        hb = hbm_at_sweep(model, sims, n)
        errors[n] = np.maximum(np.abs(hb["max"] - sims["max"]), np.abs(hb["min"] - sims["min"]))
    names = [f"Omega {Om:.4f} ({'NS period ' + str(q) if q else 'NS not periodic'})"
             for Om, q in zip(sims.Omega, sims.period)]
    cols = {"n_max": list(nmax)}
    for j, name in enumerate(names):
        cols[name] = [errors[n][j] for n in nmax]
    study.write_csv(f"{tag}_simulation_errors.csv", cols)
    failed = sorted({n for n in nmax for e in errors[n] if not np.isfinite(e)})
    if failed:
        study.note(f"{label}: at some check points Newton from the simulated orbit found no "
                   f"solution for n_max {failed} (NaN in the tables): near a super-harmonic "
                   "peak's fold the truncated system's branch sits at another frequency, so "
                   "there is no solution of that n_max near the simulated orbit there")
    for j, (Om, peak) in enumerate(zip(sims.Omega, peak_names)):
        if sims.period[j] != 1:
            continue
        errs = [errors[n][j] for n in nmax]
        study.report(f"{tag}_sim_error_{peak}", dict(zip(map(str, nmax), errs)),
                     f"{label}: |HBM - NS| of max/min at Omega {Om:.4f} ({peak} peak) per "
                     "n_max")
        study.report(f"{tag}_sim_nmax_needed_{peak}",
                     smallest_nmax(nmax, errs, sims["p2p"][j], TOLERANCES["1e-3 rad"]),
                     f"{label}: smallest n_max with |HBM - NS| < 1e-3 rad at Omega {Om:.4f}")

    # figures: convergence and overlaid curves
    fig, axes = figures.figure(1, 2, size=(11.0, 4.3), sharex=False)
    ax = axes[0]
    ax.semilogy(nmax[:-1], np.maximum(table["primary_diff"][:-1], 1e-12), "k-o", ms=4,
                label=f"primary peak vs n_max {ref_n}")
    for k, c in zip(ORDERS, ("tab:blue", "tab:orange", "tab:green")):
        ax.semilogy(nmax[:-1], table[f"peak{k}_diff"][:-1], "-s", color=c, ms=3,
                    label=f"Omega_P/{k} peak p2p vs n_max {ref_n}")
    for j, name in enumerate(names):
        if sims.period[j] == 1:
            ax.semilogy(nmax, [max(errors[n][j], 1e-12) for n in nmax], ":^", ms=3,
                        label=f"|HBM - NS| at {name.split(' (')[0]}")
    ax.axhline(1e-3, color="0.5", lw=0.7, ls="--")
    ax.set_xlabel("n_max")
    ax.set_ylabel("error (rad)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=6)
    ax.set_title(f"{label}: convergence", fontsize=9)
    ax = axes[1]
    shown = [n for n in (1, 2, 4, 12, ref_n) if n in curves]
    for n, c in zip(shown, ("tab:blue", "tab:orange", "tab:green", "k", "tab:red")):
        figures.draw_hbm(ax, curves[n], "max", f"HBM (n_max = {n})", "-", c, lw=1.0,
                         periods=(1,))
    ok = sims.period == 1
    ax.plot(sims.Omega[ok], sims["max"][ok], "o", mfc="none", mec="k", label="NS (check)")
    figures.draw_transitions(ax, model.clearance.b_plus, model.clearance.b_minus)
    figures.finish_axes(ax, "max")
    ax.set_title(f"{label}: delta_max for several n_max", fontsize=9)
    study.save_figure(fig, f"{tag}_convergence.png")


def run(study: runner.Study) -> None:
    if study.quick:
        one_case(study, "Fig. 14", "fig14", cases.fig14(), (0.36, 0.8), (1, 2, 4), False)
    else:
        one_case(study, "Case 2 (alpha 0.25)", "case2", cases.case2(0.25), (0.2, 1.6), NMAX,
                 True)
        study.note("Case 2 parameters are inferred (Table 3 of the paper is missing): zeta "
                   "0.025, alpha 0.25, b 0.1745 rad, F_m 0.05, F_p 0.03")
        one_case(study, "Fig. 14", "fig14", cases.fig14(), (0.15, 1.3), NMAX, False)
    study.note("Only period-1 branches are followed (no switching at period doublings): the "
               "sub-harmonic branches are not part of this convergence study.")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
