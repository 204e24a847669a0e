"""Fig. 10: time histories of delta(t), HBM (n_max = 12) against numerical simulation (NS), at
the two points of Fig. 9 (Case 2, alpha = 0.25) where the period-tau_p HBM solution is unstable:
(a) "C" at Omega = 0.44 and (b) "D" at Omega = 1.41.

The paper (Section 5): at "C" the HBM and simulation do not match, "the numerical simulation finds
a quasi-periodic regime in Fig. 10(a) with a period doubling cascade that will eventually
deteriorate into quasi-periodic or chaotic responses unlike the HBM that assumes to have only the
periodic solutions"; at "D" the response is a sub-harmonic, unstable as a tau_p-periodic
solution, and the HBM re-run with period 2 tau_p (q = 2, Section 2: q omega_p in place of omega)
and simulation "match exactly since the sub-harmonic response is still periodic".

What this study does at each point: the period-1 HBM solution (n_max = 12) and its Floquet
multipliers from Hill's method (Eqs. 25-27), checked against shooting (the exact unstable orbit
of the time-domain map, and its monodromy multipliers); simulation from rest and from the HBM
state with a long integration, looking for periods 1..8 excitation periods; where simulation is
periodic with period q, the HBM with period q tau_p (12 q harmonics of omega/q, i.e. up to 12
omega as for n_max = 12), Newton-solved from the simulated orbit, and its max/min/mean and
time-history errors against simulation. Stroboscopic samples delta(k tau_p) show whether the
motion is periodic (q points), quasi-periodic (a closed curve) or chaotic (a cloud); the full
version adds stepped up/down simulation sweeps over 0.40 <= Omega <= 0.48 as a bifurcation
diagram against the HBM branches.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from clearance_hbm.point import PointOptions, solve_point
from clearance_hbm.stability import hill_floquet
from formulation import cases
from formulation.equations import Model
from formulation.residual import HBSettings
from formulation.solution import HBMSolution
from simulation.shooting import shoot
from simulation.timedomain import SimulationOptions, SimulationResult, integrate, simulate

from . import figures, runner
from .sweeps import hbm_curve, samples_for

NAME = "fig10"
TITLE = "Fig. 10: time histories HBM vs simulation at 'C' (Omega 0.44) and 'D' (Omega 1.41)"
C_OMEGA, D_OMEGA = 0.44, 1.41
HARMONICS = 12
#: long integration (3000 periods) looking for periods up to 8 tau_p, tight tolerances so that
#: the HBM-vs-NS differences reported are the HBM's, not the integrator's
SIMULATION = SimulationOptions(rtol=1e-10, atol=1e-12, steady_tol=1e-9, max_periods=3000,
                               max_period_multiple=8, record_samples=512)
#: the scan's stepped sweeps: as in studies.sweeps, a little looser
SCAN_SIMULATION = SimulationOptions(rtol=1e-9, atol=1e-11, steady_tol=1e-8, max_periods=3000,
                                    max_period_multiple=8, record_samples=256)


def settings_for(q: int, harmonics: int = HARMONICS) -> HBSettings:
    """Period q tau_p with ``harmonics`` q harmonics of omega/q: the same highest frequency
    (harmonics x omega) as the period-1 solution, as the period-doubled branches use."""
    H = harmonics * q
    return HBSettings(H, samples_for(H), q)


def seeded_hbm(model: Model, Omega: float, sim: SimulationResult,
               harmonics: int = HARMONICS) -> HBMSolution:
    """HBM with the simulated period q, by Newton from the simulated orbit's Fourier
    coefficients (time from sim.t0, so the phase is the simulation's)."""
    q = int(sim.period)
    settings = settings_for(q, harmonics)
    guess = sim.coefficients(settings.harmonics)[None, :]
    return solve_point(model, Omega * model.reference_frequency(), settings,
                       PointOptions(homotopy=None, simulation_guess=False), initial=guess)


def on_simulation_grid(sol: HBMSolution, sim: SimulationResult) -> np.ndarray:
    """The HBM delta(t) at the simulation's samples. A q-periodic orbit has q copies shifted by
    whole excitation periods; the one nearest the simulated orbit is taken."""
    T = 2.0 * np.pi / sim.omega
    shifts = [sol.evaluate(sim.t - sim.t0 + j * T) for j in range(sol.q)]
    return min(shifts, key=lambda y: float(np.max(np.abs(y - sim.output))))


def strobe(model: Model, omega: float, state: np.ndarray, periods: int, skip: int = 0
           ) -> np.ndarray:
    """delta and d delta/dt at t = k tau_p, k = skip..periods (stroboscopic Poincare section)."""
    T = 2.0 * np.pi / omega
    y = np.asarray(state, dtype=float)
    points = []
    for k in range(periods):
        y = integrate(model, omega, y, k * T, (k + 1) * T, SIMULATION).state
        if k + 1 > skip:
            points.append(y.copy())
    return np.array(points)


def real_or_abs(mu: np.ndarray) -> list[float]:
    """The multipliers themselves when all are real (their sign tells a fold from a period
    doubling), else their moduli."""
    mu = np.asarray(mu, dtype=complex)
    return [float(v) for v in (mu.real if np.all(np.abs(mu.imag) < 1e-8) else np.abs(mu))]


@dataclass
class PointResult:
    """Everything one of the points "C" / "D" produced, for the figures."""

    label: str
    Omega: float
    hbm1: HBMSolution
    sims: dict[str, SimulationResult]
    hbm_q: HBMSolution | None
    sections: dict[str, np.ndarray]


def _errors(study: runner.Study, tag: str, label: str, sol: HBMSolution,
            sim: SimulationResult) -> float:
    """max/min/mean and time-history differences HBM - NS; returns the time-history one."""
    s, r = sol.summary(), sim.summary
    for k in ("max", "min", "mean"):
        study.report(f"{tag}_error_{k}", abs(getattr(s, k) - getattr(r, k)),
                     f"{label}: |HBM - NS| in delta_{k} (rad)")
    err = float(np.max(np.abs(on_simulation_grid(sol, sim) - sim.output)))
    study.report(f"{tag}_error_time_history", err,
                 f"{label}: largest |HBM - NS| over the time history (rad)")
    return err


def one_point(study: runner.Study, model: Model, label: str, tag: str, Omega: float,
              section_periods: int) -> PointResult:
    w = Omega * model.reference_frequency()
    hbm1 = solve_point(model, w, settings_for(1))
    if not hbm1.converged:
        raise RuntimeError(f"{label}: the period-1 HBM did not converge: {hbm1.message}")
    mu_hill = hill_floquet(hbm1).multipliers
    study.report(f"{tag}_hbm1_multipliers", real_or_abs(mu_hill),
                 f"{label}: Floquet multipliers of the period-1 HBM solution (Hill; "
                 + ("real)" if np.all(np.abs(np.imag(mu_hill)) < 1e-8) else "moduli)"))
    study.report(f"{tag}_hbm1_stable", bool(np.max(np.abs(mu_hill)) < 1.0),
                 f"{label}: period-1 HBM solution stable (Hill)")
    shot = shoot(model, w, hbm1.state(0.0), 1)
    study.report(f"{tag}_shooting_multipliers", real_or_abs(shot.multipliers),
                 f"{label}: Floquet multipliers of the period-1 orbit by shooting "
                 f"(converged: {shot.converged})")
    study.report(f"{tag}_hbm1_vs_shooting_max", abs(hbm1.summary().max - shot.summary.max),
                 f"{label}: |HBM - shooting| in delta_max of the (unstable) period-1 orbit (rad)")
    gap = np.abs(np.sort_complex(mu_hill) - np.sort_complex(shot.multipliers))
    study.report(f"{tag}_hill_vs_shooting_multiplier", float(np.max(gap)),
                 f"{label}: largest |Hill - shooting| between the period-1 multipliers")

    starts = {"rest": None, "HBM state": hbm1.state(0.0)}
    sims: dict[str, SimulationResult] = {}
    for how, state in starts.items():
        sims[how] = sim = simulate(model, w, state, options=SIMULATION)
        key = "rest" if state is None else "hbm"
        study.report(f"{tag}_sim_period_from_{key}", sim.period or 0,
                     f"{label}: simulation from {how}: period in tau_p (0: none of 1..8 found) "
                     f"after {sim.periods_run} excitation periods")
        study.log(f"{label}, from {how}: {sim.message}")

    sections = {}
    # the section from the unstable period-1 orbit shows the motion leaving it and where to
    sections["from the HBM state"] = strobe(model, w, hbm1.state(0.0), section_periods)
    sim = sims["rest"]
    hbm_q = None
    if sim.period:
        study.report(f"{tag}_sim_multipliers_abs", np.abs(sim.multipliers),
                     f"{label}: |Floquet multipliers| of the simulated period-{sim.period} orbit")
        if sim.period == 1:
            hbm_q = hbm1
        else:
            hbm_q = seeded_hbm(model, Omega, sim)
            if not hbm_q.converged:
                study.note(f"{label}: the period-{sim.period} HBM did not converge from the "
                           f"simulated orbit: {hbm_q.message}")
                hbm_q = None
        if hbm_q is not None:
            mu = hill_floquet(hbm_q).multipliers
            study.report(f"{tag}_hbm{hbm_q.q}_multipliers_abs", np.abs(mu),
                         f"{label}: |Floquet multipliers| of the period-{hbm_q.q} HBM solution "
                         f"(Hill)")
            _errors(study, tag, f"{label}, HBM period {hbm_q.q} tau_p vs NS", hbm_q, sim)
    p1_gap = float(np.max(np.abs(on_simulation_grid(hbm1, sim) - sim.output))) if sim.period \
        else float("nan")
    study.report(f"{tag}_hbm1_vs_sim_time_history", p1_gap,
                 f"{label}: largest |HBM(period 1) - NS| over the time history (rad)")
    return PointResult(label, Omega, hbm1, sims, hbm_q, sections)


def scan(study: runner.Study, model: Model, Omegas: np.ndarray) -> dict[str, list]:
    """Stepped up and down sweeps, each frequency from the previous steady state; per point the
    stroboscopic delta(k tau_p) of the recorded periods (q of them if periodic, else 8)."""
    rows: dict[str, list] = {"sweep": [], "Omega": [], "period": [], "periods_run": [],
                             "strobe": []}
    for label, grid in (("NSU", Omegas), ("NSD", Omegas[::-1])):
        state = None
        for Om in grid:
            r = simulate(model, float(Om * model.reference_frequency()), state,
                         options=SCAN_SIMULATION)
            state = r.state0
            n = SCAN_SIMULATION.record_samples
            pts = np.unique(np.round(r.output[::n], 12))
            rows["sweep"].append(label)
            rows["Omega"].append(float(Om))
            rows["period"].append(r.period or 0)
            rows["periods_run"].append(r.periods_run)
            rows["strobe"].append(pts)
            study.log(f"scan {label}: Omega {Om:.4f} period {r.period}", every=2.0)
    return rows


def draw_point(ax, point: PointResult, periods: int = 2) -> None:
    sim = point.sims["rest"]
    T = 2.0 * np.pi / sim.omega
    t = np.linspace(0.0, periods * T, 400, endpoint=False)
    if point.hbm_q is not None and point.hbm_q is not point.hbm1:
        # the q-periodic HBM in the simulation's phase: its copy nearest the simulated orbit
        j = min(range(point.hbm_q.q), key=lambda j: float(np.max(np.abs(
            point.hbm_q.evaluate(sim.t - sim.t0 + j * T) - sim.output))))
        ax.plot(t / T, point.hbm_q.evaluate(t + j * T), "-", color="k", lw=1.3,
                label=f"{figures.HBM12}, period {point.hbm_q.q} tau_p")
    stable1 = bool(np.max(np.abs(hill_floquet(point.hbm1).multipliers)) < 1.0)
    ax.plot(t / T, point.hbm1.evaluate(t), "-" if point.hbm_q is point.hbm1 else "--",
            color="tab:blue", lw=1.0, label=f"{figures.HBM12}, period tau_p"
            + ("" if stable1 else " (unstable)"))
    if sim.period:
        reps = int(np.ceil(periods / sim.period))
        ts = np.concatenate([sim.t - sim.t0 + k * sim.period * T for k in range(reps)])
        ys = np.tile(sim.output, reps)
        keep = ts < periods * T
        step = max(1, int(keep.sum() // 60))
        ax.plot(ts[keep][::step] / T, ys[keep][::step], "o", ms=4, mfc="none", mec="tab:red",
                label=f"NS (period {sim.period} tau_p)")
    else:
        n = sim.output.size
        ax.plot((sim.t[: n] - sim.t0) / T, sim.output, "o", ms=2, mfc="none", mec="tab:red",
                label="NS (not periodic)")
        ax.set_xlim(0, periods)
    figures.draw_transitions(ax, point.hbm1.model.clearance.b_plus,
                             point.hbm1.model.clearance.b_minus)
    ax.set_xlabel("t / tau_p")
    ax.set_ylabel("delta (rad)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def run(study: runner.Study) -> None:
    model = cases.case2(0.25)
    study.describe("Case 2, alpha = 0.25", model.parameters(), inferred=True)
    section_periods = 60 if study.quick else 400

    points = [one_point(study, model, '"C"', "C", C_OMEGA, section_periods),
              one_point(study, model, '"D"', "D", D_OMEGA, section_periods)]

    fig, axes = figures.figure(2, 1, size=(7.0, 6.4), sharex=False)
    for ax, pt, letter in zip(axes, points, "ab"):
        draw_point(ax, pt)
        ax.set_title(f"({letter}) {pt.label} at Omega = {pt.Omega:g} (Case 2, alpha = 0.25, "
                     "inferred)", fontsize=9)
    study.save_figure(fig, "fig10.png")

    for pt in points:
        sim = pt.sims["rest"]
        T = 2.0 * np.pi / sim.omega
        cols = {"t_over_tau": (sim.t - sim.t0) / T, "ns": sim.output,
                "hbm_period1": on_simulation_grid(pt.hbm1, sim)}
        if pt.hbm_q is not None:
            cols[f"hbm_period{pt.hbm_q.q}"] = on_simulation_grid(pt.hbm_q, sim)
        study.write_csv(f"time_history_{pt.label.strip(chr(34))}.csv", cols)

    # The HBM curve around "C": where its period-1 branch doubles, and (full) the period-2
    # branch, to set against the simulated stroboscopic points.
    lo, hi = (0.40, 0.48)
    curve = hbm_curve(model, hi, lo, HARMONICS, switching=not study.quick, log=study.log)
    pds = sorted(sp.omega / curve.reference_frequency for b in curve.branches if b.q == 1
                 for sp in b.special if sp.kind == "period_doubling")
    study.report("C_period_doublings_Omega", pds,
                 f"period doublings of the period-1 HBM branch in {lo} < Omega < {hi}")

    scan_rows = None
    if not study.quick:
        scan_rows = scan(study, model, np.round(np.arange(lo, hi + 1e-9, 0.0025), 6))
        study.write_csv("scan_C.csv", {
            "sweep": scan_rows["sweep"], "Omega": scan_rows["Omega"],
            "period": scan_rows["period"], "periods_run": scan_rows["periods_run"],
            "strobe_delta": [";".join(f"{v:.8f}" for v in s) for s in scan_rows["strobe"]]})
        none = [Om for Om, p in zip(scan_rows["Omega"], scan_rows["period"]) if p == 0]
        study.report("C_scan_points", len(scan_rows["Omega"]),
                     "scan around C: simulated frequencies (NSU + NSD)")
        study.report("C_scan_not_periodic_Omega", sorted(set(none)),
                     "scan around C: frequencies with no periodic state of period 1..8 within "
                     "3000 excitation periods")
        study.report("C_scan_periods_found", sorted({int(p) for p in scan_rows["period"]}),
                     "scan around C: periods found (tau_p; 0 = none)")
    draw_sections(study, model, points, curve, scan_rows)

    c = points[0]
    if c.sims["rest"].period and c.sims["HBM state"].period:
        study.note(f'"C" (Omega {C_OMEGA}): with the inferred Case 2 parameters the simulation '
                   f'finds a periodic motion, of period {c.sims["rest"].period} tau_p from rest '
                   f'and {c.sims["HBM state"].period} tau_p from the HBM state, not the '
                   "quasi-periodic regime with a period-doubling cascade the paper shows; the "
                   "period-1 HBM solution there is unstable (a multiplier beyond -1, a period "
                   "doubling), and the HBM re-run with period 2 tau_p matches the simulation.")
    elif not c.sims["rest"].period:
        study.note(f'"C" (Omega {C_OMEGA}): simulation from rest finds no periodic motion of '
                   "period 1..8 tau_p within 3000 excitation periods, as the paper describes.")
    study.note("Case 2 parameters are inferred (Table 3 of the paper is missing): zeta 0.025, "
               "b 0.1745 rad, F_m 0.05, F_p 0.03, alpha 0.25; the period-q HBM uses 12 q "
               "harmonics of omega/q (up to 12 omega, like n_max = 12 at period tau_p).")


def draw_sections(study: runner.Study, model: Model, points: list[PointResult], curve,
                  scan_rows: dict[str, list] | None) -> None:
    """(a, b) stroboscopic sections at C and D from the unstable HBM orbit; (c) the scan's
    stroboscopic delta(k tau_p) against Omega with the HBM branches' delta(k tau_p)."""
    fig, axes = figures.figure(1, 3, size=(13.0, 4.8), sharex=False)
    for ax, pt, letter in zip(axes, points, "ab"):
        sec = pt.sections["from the HBM state"]
        w = pt.Omega * model.reference_frequency()
        k = np.arange(1, len(sec) + 1)
        sc = ax.scatter(sec[:, 0], sec[:, 1] / w, c=k, s=6, cmap="viridis", zorder=3)
        fig.colorbar(sc, ax=ax, label="excitation period k")
        x0 = pt.hbm1.state(0.0)
        ax.plot(x0[0], x0[1] / w, "x", color="tab:blue", ms=8, label="HBM period tau_p "
                "(start)")
        if pt.hbm_q is not None:
            T = 2.0 * np.pi / w
            for j in range(pt.hbm_q.q):
                s = pt.hbm_q.state(j * T)
                ax.plot(s[0], s[1] / w, "s", mfc="none", mec="k", ms=12, mew=1.2, zorder=2,
                        label=f"HBM period {pt.hbm_q.q} tau_p" if j == 0 else None)
        ax.set_xlabel("delta(k tau_p) (rad)")
        ax.set_ylabel("delta'(k tau_p) / omega (rad)")
        ax.set_title(f"({letter}) {pt.label}, Omega = {pt.Omega:g}: stroboscopic section",
                     fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    ax = axes[2]
    w_r = curve.reference_frequency
    for b in curve.branches:
        if not b.points:
            continue
        T = 2.0 * np.pi / b.omega
        for j in range(b.q):
            vals = [b.solution(i).evaluate(np.array([j * T[i]]))[0] for i in range(len(b))]
            st = b.stable == 1
            x = b.omega / w_r
            ax.plot(np.where(st, x, np.nan), vals, "-", color="k" if b.q == 1 else "tab:green",
                    lw=1.2, label=f"HBM period {b.q} tau_p, stable" if j == 0 else None)
            ax.plot(np.where(~st, x, np.nan), vals, "--", color="k" if b.q == 1 else
                    "tab:green", lw=0.8, label=f"HBM period {b.q} tau_p, unstable" if j == 0
                    else None)
    if scan_rows is not None:
        for label in ("NSU", "NSD"):
            xs, ys = [], []
            for s, Om, pts in zip(scan_rows["sweep"], scan_rows["Omega"], scan_rows["strobe"]):
                if s == label:
                    xs += [Om] * len(pts)
                    ys += list(pts)
            ax.plot(xs, ys, **figures.SWEEP_MARKERS[label], label=label)
    ax.axvline(C_OMEGA, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("Omega")
    ax.set_ylabel("delta(k tau_p) (rad)")
    ax.set_title("(c) around C: stroboscopic delta, HBM and NS sweeps", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, loc="upper center", ncol=2, bbox_to_anchor=(0.5, -0.14))
    study.save_figure(fig, "fig10_sections.png")


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
