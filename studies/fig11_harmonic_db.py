"""Fig. 11: relative amplitudes of the super-harmonics, 20 log10(A_k / A_1) in dB for k = 2, 3, 4,
against Omega, as predicted by the HBM: (a) Case 1 with alpha = 0, (b) Case 2 with alpha = 0.25.

The paper's caption: "The 0 dB line corresponding to the first harmonic is based on n_max = 12.
Key: -, 2nd harmonic (n_max = 2); -., 3rd harmonic (n_max = 3); --, 4th harmonic (n_max = 4)".
Its claims (Section 5): all higher harmonics play an active role in the super-harmonic regime
0 < Omega < 0.5; neither even nor odd harmonics are dominant for a clearance nonlinearity (unlike
the odd-only harmonics of a Duffing oscillator); in the primary regime 0.6 < Omega < 0.8 the
first three harmonics are dominant; at least 3 harmonics are needed when alpha ~ 0, even in the
primary regime.

Our reading of the caption (stated again in a note): the left-hand panels show harmonic k of
the n_max = k HBM solution (the period-1 curve continued with k harmonics) relative to the first
harmonic of the n_max = 12 solution on the same branch at the same Omega, the latter found by
Newton from the n_max = k solution padded with zeros; the right-hand panels show harmonics
2, 3, 4 of the n_max = 12 solution itself relative to its own first harmonic (the reading most
statements of the text need). Both use the period-1 branch, stable and unstable parts (unstable
parts faded). The independent check: the same dB values from the Fourier analysis of simulated
steady states (time integration from rest) at a few frequencies, against the n_max = 12 HBM
solved there from the simulated orbit.
"""

from __future__ import annotations

import sys
from typing import Sequence

import numpy as np

from clearance_hbm.branch import FOLD, FrequencyResponse
from clearance_hbm.point import PointOptions, solve_point
from continuation.newton import NewtonOptions
from formulation import cases, fourier
from formulation.equations import Model
from formulation.residual import HBSettings
from simulation.timedomain import simulate

from . import figures, runner
from .sweeps import SWEEP_SIMULATION, hbm_curve, samples_for

NAME = "fig11"
TITLE = "Fig. 11: relative amplitudes (dB) of harmonics 2, 3, 4 against Omega, Cases 1 and 2"
ORDERS = (2, 3, 4)
STYLES = {2: "-", 3: "-.", 4: "--"}
COLOURS = {2: "tab:blue", 3: "tab:orange", 4: "tab:green"}
SUPER = (0.0, 0.5)      # the paper's super-harmonic regime
PRIMARY = (0.6, 0.8)    # the paper's primary-resonance regime
ACTIVE_DB = -20.0       # "active": within 20 dB of the first harmonic
#: below this a harmonic is numerical noise (a response in one stiffness stage is linear and has
#: none); dB values are clipped here so that noise does not pass for a number
DB_FLOOR = -150.0
#: delta_max of n_max = k against n_max = 12 is compared at the same Omega only this far
#: (relative) from the n_max = k curve's folds (see low_order_against_12)
FOLD_MARGIN = 1e-3
#: plain Newton from a close guess; where it fails the point is left out (no slow fallbacks)
NEWTON = PointOptions(newton=NewtonOptions(fallback=False), homotopy=None,
                      simulation_guess=False)


def db(amplitudes: np.ndarray, reference: np.ndarray | float) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        value = 20.0 * np.log10(np.asarray(amplitudes) / reference)
    return np.where(np.isnan(value), np.nan, np.maximum(value, DB_FLOOR))


def curve_amplitudes(response: FrequencyResponse) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Omega, stability flag and harmonic amplitudes (points x H) of the period-1 branch."""
    b = next(b for b in response.branches if b.q == 1)
    amps = np.array([b.solution(i).harmonic_amplitudes() for i in range(len(b))])
    return b.omega / response.reference_frequency, b.stable, amps


def low_order_against_12(model: Model, response: FrequencyResponse, k: int
                         ) -> dict[str, np.ndarray]:
    """Along the n_max = k curve: harmonic k relative to the n_max = 12 first harmonic of the
    same branch (Newton from the padded n_max = k solution), and both curves' delta_max, with
    ``near_fold``: points within FOLD_MARGIN of a fold of the n_max = k curve, where the two
    truncations' folds lie apart and Newton at that Omega can land on the n_max = 12 branch's
    other side (Case 2 at n_max 4, Omega 0.87426, 1.1e-4 below the fold: delta_max 0.7472
    against 0.7366, where the neighbours differ by 1e-3 to 2e-3): a comparison of fold
    positions, not of harmonic content."""
    b = next(b for b in response.branches if b.q == 1)
    settings = HBSettings(12, samples_for(12), 1)
    n = len(b)
    out = {k_: np.full(n, np.nan) for k_ in ("Omega", "A_k", "A1_12", "A1_k", "max_k", "max_12")}
    folds = np.array([sp.omega for sp in b.special if sp.kind == FOLD])
    out["near_fold"] = np.array([folds.size > 0 and bool(np.min(np.abs(folds - w)) <=
                                                         FOLD_MARGIN * w) for w in b.omega])
    for i in range(n):
        sol = b.solution(i)
        out["Omega"][i] = sol.omega / response.reference_frequency
        out["A_k"][i] = sol.harmonic_amplitudes()[k - 1]
        out["A1_k"][i] = sol.harmonic_amplitudes()[0]
        out["max_k"][i] = sol.summary().max
        ref = solve_point(model, sol.omega, settings, NEWTON,
                          initial=fourier.pad(sol.coefficients, 12))
        if ref.converged:
            out["A1_12"][i] = ref.harmonic_amplitudes()[0]
            out["max_12"][i] = ref.summary().max
    out["dB"] = db(out["A_k"], out["A1_12"])
    return out


def simulated_check(model: Model, Omegas: Sequence[float]) -> dict[str, list]:
    """dB of harmonics 2..4 from simulated period-1 steady states and from the n_max = 12 HBM
    solved at the same frequency from the simulated orbit."""
    rows: dict[str, list] = {"Omega": [], "period": []}
    for k in ORDERS:
        rows[f"sim_dB{k}"] = []
        rows[f"hbm_dB{k}"] = []
    settings = HBSettings(12, samples_for(12), 1)
    for Om in Omegas:
        w = Om * model.reference_frequency()
        sim = simulate(model, w, options=SWEEP_SIMULATION)
        rows["Omega"].append(float(Om))
        rows["period"].append(sim.period or 0)
        if sim.period != 1:
            for k in ORDERS:
                rows[f"sim_dB{k}"].append(np.nan)
                rows[f"hbm_dB{k}"].append(np.nan)
            continue
        c = sim.coefficients(48)
        a_sim = fourier.amplitudes(c)
        hbm = solve_point(model, w, settings, NEWTON, initial=c[None, :settings.size])
        a_hbm = hbm.harmonic_amplitudes() if hbm.converged else np.full(12, np.nan)
        for k in ORDERS:
            rows[f"sim_dB{k}"].append(float(db(a_sim[k - 1], a_sim[0])))
            rows[f"hbm_dB{k}"].append(float(db(a_hbm[k - 1], a_hbm[0])))
    return rows


def window(Omega: np.ndarray, span: tuple[float, float]) -> np.ndarray:
    return (Omega > span[0]) & (Omega < span[1])


def claims(study: runner.Study, tag: str, label: str, Omega: np.ndarray, amps: np.ndarray,
           low: dict[int, dict[str, np.ndarray]]) -> None:
    """The paper's statements, measured on the n_max = 12 period-1 curve (and the n_max = k
    curves for the number of harmonics needed)."""
    rel = db(amps, amps[:, :1])  # column j: harmonic j + 1
    # points in one stiffness stage are linear: no harmonics to rank, so they are left out
    nonlinear = np.max(rel[:, 1:], axis=1) > DB_FLOOR
    lowest = float(Omega[nonlinear].min()) if nonlinear.any() else float("nan")
    study.report(f"{tag}_lowest_Omega_with_harmonics", lowest,
                 f"{label}: lowest Omega where any harmonic 2-12 is above {DB_FLOOR:g} dB "
                 "(below it the response stays in one stiffness stage: linear)")
    sup = window(Omega, SUPER) & nonlinear
    if not sup.any():
        study.note(f"{label}: with the inferred parameters the response stays in one "
                   f"stiffness stage (linear, no higher harmonics) for Omega < {lowest:.3g}, so "
                   f"the super-harmonic activity the paper describes for Omega < {SUPER[1]} "
                   "does not appear in this case.")
    else:
        for k in ORDERS:
            study.report(f"{tag}_super_max_dB{k}", float(np.max(rel[sup, k - 1])),
                         f"{label}: largest dB of harmonic {k} for Omega < {SUPER[1]}")
            study.report(f"{tag}_super_active_share{k}",
                         float(np.mean(rel[sup, k - 1] > ACTIVE_DB)),
                         f"{label}: share of the Omega < {SUPER[1]} points where harmonic {k} "
                         f"is above {ACTIVE_DB:g} dB")
        top = np.argmax(amps[sup][:, [k - 1 for k in ORDERS]], axis=1)
        study.report(f"{tag}_super_even_dominant_share",
                     float(np.mean(np.isin(np.array(ORDERS)[top], (2, 4)))),
                     f"{label}: share of the Omega < {SUPER[1]} points where the largest of "
                     "harmonics 2-4 is even (0 for a Duffing oscillator, which has odd only)")
        odd = amps[sup][:, 2::2]   # harmonics 3, 5, ...
        even = amps[sup][:, 1::2]  # harmonics 2, 4, ...
        e_even, e_odd = np.sum(even**2, axis=1), np.sum(odd**2, axis=1)
        study.report(f"{tag}_super_even_energy_share",
                     float(np.median(e_even / (e_even + e_odd))),
                     f"{label}: median share of the higher-harmonic energy (k >= 2) in even "
                     f"harmonics, Omega < {SUPER[1]}")
    pri = window(Omega, PRIMARY) & nonlinear
    if pri.any():
        energy = amps[pri] ** 2
        study.report(f"{tag}_primary_first3_energy_min",
                     float(np.min(energy[:, :3].sum(1) / energy.sum(1))),
                     f"{label}: smallest share of the oscillation energy in harmonics 1-3, "
                     f"{PRIMARY[0]} < Omega < {PRIMARY[1]} (impacting points)")
        study.report(f"{tag}_primary_max_dB_above3", float(np.max(rel[pri, 3:])),
                     f"{label}: largest dB of harmonics 4-12, {PRIMARY[0]} < Omega < "
                     f"{PRIMARY[1]}")
        for k in (2, 3):
            study.report(f"{tag}_primary_max_dB{k}", float(np.max(rel[pri, k - 1])),
                         f"{label}: largest dB of harmonic {k}, {PRIMARY[0]} < Omega < "
                         f"{PRIMARY[1]}")
    # the primary resonance itself, wherever it is: what the harmonics are at the peak
    peak = int(np.argmax(amps[:, 0]))
    study.report(f"{tag}_peak_Omega", float(Omega[peak]),
                 f"{label}: Omega of the largest first harmonic (primary peak)")
    study.report(f"{tag}_peak_dB", [float(rel[peak, k - 1]) for k in ORDERS],
                 f"{label}: dB of harmonics 2, 3, 4 at the primary peak")
    for k, d in low.items():
        sel = window(d["Omega"], (PRIMARY[0], 1.0)) & ~d["near_fold"]
        err = np.abs(d["max_k"] - d["max_12"])[sel]
        if err.size and np.any(np.isfinite(err)):
            study.report(f"{tag}_primary_delta_max_error_nmax{k}", float(np.nanmax(err)),
                         f"{label}: largest |delta_max(n_max = {k}) - delta_max(n_max = 12)| "
                         f"for {PRIMARY[0]} < Omega < 1.0 (rad), points within "
                         f"{FOLD_MARGIN:g} of its folds left out")


def one_case(study: runner.Study, axes, label: str, tag: str, model: Model,
             span: tuple[float, float], check: Sequence[float], max_step: float) -> None:
    study.describe(label, model.parameters(), inferred=True)
    lo, hi = span
    curve = hbm_curve(model, hi, lo, 12, switching=False, max_step=max_step, log=study.log)
    Omega, stable, amps = curve_amplitudes(curve)
    low = {}
    for k in ORDERS:
        r = hbm_curve(model, hi, lo, k, stability=False, switching=False, max_step=max_step)
        low[k] = low_order_against_12(model, r, k)
        failed = int(np.sum(~np.isfinite(low[k]["A1_12"])))
        if failed:
            study.note(f"{label}: the n_max = 12 Newton from the n_max = {k} curve failed at "
                       f"{failed} of {low[k]['Omega'].size} points (left out)")
    sim = simulated_check(model, check)

    cols: dict[str, list] = {"Omega": list(Omega), "stable": list(stable)}
    for j in range(amps.shape[1]):
        cols[f"A{j + 1}"] = list(amps[:, j])
    study.write_csv(f"{tag}_hbm12_harmonics.csv", cols)
    lows: dict[str, list] = {"n_max": [], "Omega": [], "A_k": [], "A1_nmax12": [], "dB": [],
                             "A1_own": [], "delta_max": [], "delta_max_nmax12": []}
    for k, d in low.items():
        lows["n_max"] += [k] * d["Omega"].size
        for key, src in (("Omega", "Omega"), ("A_k", "A_k"), ("A1_nmax12", "A1_12"),
                         ("dB", "dB"), ("A1_own", "A1_k"), ("delta_max", "max_k"),
                         ("delta_max_nmax12", "max_12")):
            lows[key] += list(d[src])
    study.write_csv(f"{tag}_nmax_k.csv", lows)
    study.write_csv(f"{tag}_simulation_check.csv", sim)

    rel = db(amps, amps[:, :1])
    left, right = axes
    for k in ORDERS:
        d = low[k]
        left.plot(d["Omega"], d["dB"], STYLES[k], color=COLOURS[k], lw=1.2,
                  label=f"{k}{'nd' if k == 2 else 'rd' if k == 3 else 'th'} harmonic "
                        f"(n_max = {k})")
        st = stable == 1
        right.plot(Omega, np.where(st, rel[:, k - 1], np.nan), STYLES[k], color=COLOURS[k],
                   lw=1.2, label=f"harmonic {k} (n_max = 12)")
        right.plot(Omega, np.where(st, np.nan, rel[:, k - 1]), STYLES[k], color=COLOURS[k],
                   lw=0.8, alpha=0.4, label=f"harmonic {k}, unstable" if k == 2 else None)
        ok = np.isfinite(sim[f"sim_dB{k}"])
        if np.any(ok):
            right.plot(np.array(sim["Omega"])[ok], np.array(sim[f"sim_dB{k}"])[ok], "o",
                       ms=5, mfc="none", mec=COLOURS[k],
                       label="NS (Fourier analysis)" if k == 2 else None)
    for ax, what in ((left, "harmonic k of n_max = k vs first of n_max = 12"),
                     (right, "harmonics of the n_max = 12 solution")):
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylim(-80, 10)
        ax.set_title(f"{label}: {what}", fontsize=9)
        figures.finish_axes(ax, ylabel="20 log10(A_k / A_1) (dB)", xlabel=ax in axes)
    claims(study, tag, label, Omega, amps, low)

    # a harmonic that is noise in both (at the floor) agrees trivially and is not counted
    diffs = [abs(a - b) for k in ORDERS for a, b in zip(sim[f"sim_dB{k}"], sim[f"hbm_dB{k}"])
             if np.isfinite(a) and np.isfinite(b) and max(a, b) > DB_FLOOR]
    study.report(f"{tag}_sim_check_points", int(sum(p == 1 for p in sim["period"])),
                 f"{label}: simulated frequencies with a period-1 steady state "
                 f"(of {len(sim['Omega'])}: {', '.join(f'{v:g}' for v in sim['Omega'])})")
    if diffs:
        study.report(f"{tag}_sim_check_max_dB_error", float(max(diffs)),
                     f"{label}: largest |dB(HBM n_max = 12) - dB(NS)| over harmonics 2-4 at "
                     "those frequencies")


def run(study: runner.Study) -> None:
    if study.quick:
        spans = {"case1": (0.9, 1.0), "case2": (0.6, 0.9)}
        max_step = 0.1
        check = {"case1": (0.98,), "case2": (0.7,)}
    else:
        spans = {"case1": (0.1, 1.6), "case2": (0.1, 1.6)}
        max_step = 0.02
        check = {"case1": (0.2, 0.45, 0.7, 0.9, 0.98, 1.0, 1.2),
                 "case2": (0.2, 0.3, 0.38, 0.55, 0.7, 0.9, 1.2)}
    fig, axes = figures.figure(2, 2, size=(12.0, 7.5), sharex=False)
    one_case(study, axes[0:2], "(a) Case 1, alpha = 0", "case1", cases.case1(0.0),
             spans["case1"], check["case1"], max_step)
    one_case(study, axes[2:4], "(b) Case 2, alpha = 0.25", "case2", cases.case2(0.25),
             spans["case2"], check["case2"], max_step)
    study.save_figure(fig, "fig11.png")
    study.note("Case 1 and Case 2 parameters are inferred (Table 3 of the paper is missing).")
    study.note("Reading of the caption: left panels, harmonic k of the n_max = k solution "
               "relative to the first harmonic of the n_max = 12 solution on the same branch at "
               "the same Omega (Newton from the padded n_max = k solution); right panels, "
               "harmonics 2-4 of the n_max = 12 solution relative to its own first harmonic. "
               "The claims are measured on the n_max = 12 period-1 curve, stable and unstable "
               "parts together.")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
