"""Fig. 4/5 and Tables 1-2: the 3-dof clutch rig of Fig. 4(a) (spline welded, so linear k_s),
without friction: time histories of the third inertia's absolute acceleration theta3'' by
numerical simulation (NS) of the full model, by HBM of the full model and by HBM of the reduced
sdof model of Fig. 4(b), with their peak-to-peak values side by side.

The paper: NS, the mdof HBM (with friction) and the sdof HBM (without friction) all match the
measured theta3'' "precisely in peak-to-peak amplitudes" (Table 2, missing from our text), and
"the reduced model still captures the salient behavior of the actual system".

What is computed here:
- theta3'' of the full chain is exact from the I3 balance, theta3'' = (k_s (theta2 - theta3) -
  T_m) / I3 (only the spline and the drag act on I3); it is cross-checked by a second route,
  theta3'' = theta_c'' + S_3 r'' (rigid-body part from the total torque, elastic part from the
  relative coordinates r of formulation/chain.py, r'' differentiated spectrally).
- The reduced model lumps I2 and I3 behind the stiff spline: Eq. (5) with I = I1 (I2 + I3) /
  (I1 + I2 + I3), F_m = T_m / I and F_p = T_p / I1 (torque on I1 only, which is what Eq. (5)
  says and what the reduction of Eq. (4) gives); its theta3'' is that of the lumped I2 + I3,
  (K f_s(delta) + C delta' - T_m) / (I2 + I3).
- The linear natural frequencies of the chain with the clutch in its first stage (k_c1) and in
  its second (k_c2), of the reduced sdof model, and of a few readings of Table 1's w_1 = 45.8 Hz.
- The exact linear first-stage frequency response (complex amplitude), valid as long as |delta|
  stays inside +-b, as an analytical check.
- The sensitivity of the p2p values to the assumed damping (Table 1 gives none).
- Full version only, not in the paper: the same comparison at 1.5 times the T_p at which the
  clutch would first reach +b, since at Table 1's T_p the frictionless clutch stays linear.
"""

from __future__ import annotations

import math
import sys
from typing import Sequence

import numpy as np
import scipy.linalg

from clearance_hbm.point import solve_point
from formulation import cases
from formulation.chain import ClearanceSpring, Damper, Spring, TorsionalChain
from formulation.equations import numeric_equations
from formulation.excitation import Excitation
from formulation.models import SdofModel, TwoDofModel
from formulation.residual import HBSettings
from formulation.solution import HBMSolution
from simulation.timedomain import SimulationResult, simulate

from . import figures, runner
from .sweeps import SWEEP_SIMULATION, samples_for

NAME = "fig4-5"
TITLE = "Figs. 4-5, Tables 1-2: clutch rig (frictionless), theta3'' by NS, 3-dof HBM, sdof HBM"
#: Table 1's first natural frequency (Hz) and excitation frequency (Hz)
PAPER_F1_HZ = 45.8
EXCITATION_HZ = 15.0
ZETAS = (0.02, 0.05, 0.1)
ZETA = 0.05  # the assumed damping of the main comparison
SPLINE_HARMONICS = 160  # beyond the spline mode (~2000 Hz = harmonic ~133 of 15 Hz)


# -- the rig's pieces ---------------------------------------------------------------------------

def rig_parts(chain: TorsionalChain) -> dict[str, float]:
    """Inertias, stiffnesses, damping, clearance and torques of the rig, read off the chain."""
    clutch = next(e for e in chain.connections if isinstance(e, ClearanceSpring))
    damper = next(e for e in chain.connections if isinstance(e, Damper))
    spline = next(e for e in chain.connections if isinstance(e, Spring))
    engine = chain.torques[0].excitation
    I1, I2, I3 = chain.inertias
    return {"I1": I1, "I2": I2, "I3": I3, "K": clutch.K, "alpha": clutch.clearance.alpha,
            "b": clutch.clearance.b_plus, "C": damper.c, "ks": spline.k, "Tm": engine.mean,
            "Tp": engine.harmonics[0].amplitude, "clearance": clutch.clearance}


def reduced_model(chain: TorsionalChain) -> SdofModel:
    """Fig. 4(b): the sdof model of Eq. (5) with I2 and I3 lumped behind the stiff spline."""
    r = rig_parts(chain)
    two = TwoDofModel(r["I1"], r["I2"] + r["I3"], r["C"], r["K"], r["clearance"],
                      Excitation.single(r["Tm"], r["Tp"]), drag=r["Tm"])
    return two.reduce()


def stage_stiffness(chain: TorsionalChain, slope: float) -> tuple[np.ndarray, np.ndarray]:
    """(M, K) of the chain's relative coordinates with the clutch frozen at ``slope`` (alpha:
    first stage, 1: second stage)."""
    eq = numeric_equations(chain)
    K = eq.K.copy()
    for c in eq.couplings:
        K = K + slope * c.stiffness * np.outer(c.direction, c.selector)
    return eq.M, K


def natural_frequencies_hz(chain: TorsionalChain, slope: float) -> np.ndarray:
    M, K = stage_stiffness(chain, slope)
    lam = np.sort(scipy.linalg.eigvals(K, M).real)
    return np.sqrt(lam) / (2.0 * math.pi)


def linear_first_stage(chain: TorsionalChain, omega: float) -> dict[str, float]:
    """Exact steady state of the chain with the clutch linear in its first stage:
    mean X0 = K^-1 T_m, complex amplitude X = (K - w^2 M + i w C)^-1 (a - i b) for the load
    a cos + b sin. Valid while X0[0] +- |X[0]| stays inside +-b."""
    eq = numeric_equations(chain)
    r = rig_parts(chain)
    M, K = stage_stiffness(chain, r["alpha"])
    X0 = np.linalg.solve(K, eq.mean_load)
    (_, a, b), = eq.harmonics
    X = np.linalg.solve(K - omega**2 * M + 1j * omega * eq.C, a - 1j * b)
    return {"delta_mean": float(X0[0]), "delta_amp": float(abs(X[0])),
            "theta3_acc_p2p": 2.0 * r["ks"] / r["I3"] * float(abs(X[1]))}


def table1_readings(chain: TorsionalChain) -> list[tuple[str, float, float]]:
    """(reading, stiffness, inertia) pairs a reader might take w_1 = 45.8 Hz to mean."""
    r = rig_parts(chain)
    I1, I2, I3 = r["I1"], r["I2"], r["I3"]
    kc1, kc2, kd, ks = r["K"] * r["alpha"], r["K"], 6000.0, r["ks"]  # k_d: Table 1, not modelled
    red = I1 * (I2 + I3) / (I1 + I2 + I3)
    eq5 = I1 * I2 / (I1 + I2)
    return [
        ("k_c1 on I1 (I2, I3 held fixed)", kc1, I1),
        ("k_c1 on I1 + I2 (I3 held fixed)", kc1, I1 + I2),
        ("k_c1 on I1 (I2+I3)/(I1+I2+I3) (reduced sdof, first stage)", kc1, red),
        ("k_c2 on I1 (I2+I3)/(I1+I2+I3) (reduced sdof, second stage)", kc2, red),
        ("k_c1 on I1 I2/(I1+I2) (Eq. 5's I with the hub alone)", kc1, eq5),
        ("k_c1 + k_d (friction stuck) on the reduced inertia", kc1 + kd, red),
        ("k_c1 k_d/(k_c1 + k_d) (series) on the reduced inertia", kc1 * kd / (kc1 + kd), red),
        ("k_s on I2 I3/(I2+I3) (spline mode)", ks, I2 * I3 / (I2 + I3)),
    ]


# -- theta3'' from each method --------------------------------------------------------------------

def hbm_theta3(chain: TorsionalChain, sol: HBMSolution, t: np.ndarray) -> dict[str, np.ndarray]:
    """delta(t) and theta3''(t) of a full-chain HBM solution: the I3 balance, and the second
    route theta_c'' + S_3 r'' as a check."""
    r = rig_parts(chain)
    x = sol.evaluate(t, 0, coordinates=True)
    a = sol.evaluate(t, 2, coordinates=True)
    acc = (r["ks"] * x[1] - r["Tm"]) / r["I3"]
    alt = rigid_body_acc(chain, sol.omega, t) + chain.relative_basis()[2] @ a
    return {"delta": x[0], "acc": acc, "acc_route_b": alt}


def rigid_body_acc(chain: TorsionalChain, omega: float, t: np.ndarray) -> np.ndarray:
    """theta_c'' = (sum of torques) / (sum of inertias): the means cancel, T_p sin(w t) stays."""
    r = rig_parts(chain)
    return r["Tp"] * np.sin(omega * t) / sum(chain.inertias)


def simulated_theta3(chain: TorsionalChain, res: SimulationResult) -> dict[str, np.ndarray]:
    """theta3'' of the recorded simulated period, by the I3 balance and (as a check) by
    theta_c'' + S_3 r'' with r'' the spectral derivative of the simulated r'."""
    r = rig_parts(chain)
    acc = (r["ks"] * res.x[1] - r["Tm"]) / r["I3"]
    span = res.period * 2.0 * math.pi / res.omega
    k = np.fft.rfftfreq(res.t.size, d=span / res.t.size) * 2.0 * math.pi
    vdot = np.fft.irfft(1j * k * np.fft.rfft(res.v, axis=1), n=res.t.size, axis=1)
    alt = rigid_body_acc(chain, res.omega, res.t) + chain.relative_basis()[2] @ vdot
    return {"t": res.t - res.t0, "delta": res.x[0], "acc": acc, "acc_route_b": alt}


def reduced_theta3(chain: TorsionalChain, model: SdofModel, sol: HBMSolution,
                   t: np.ndarray) -> dict[str, np.ndarray]:
    """The lumped I2 + I3 of the reduced model: (K f_s(delta) + C delta' - T_m) / (I2 + I3)."""
    r = rig_parts(chain)
    d = sol.evaluate(t)
    dv = sol.evaluate(t, 1)
    acc = (model.K * model.clearance.force(d) + model.C * dv - r["Tm"]) / (r["I2"] + r["I3"])
    return {"delta": d, "acc": acc}


def truncated_p2p(values: np.ndarray, harmonics: int, points: int = 8192) -> float:
    """p2p of one sampled period after dropping every harmonic above ``harmonics``."""
    X = np.fft.rfft(values)[: harmonics + 1]
    return p2p(np.fft.irfft(X, n=points) * (points / len(values)))


def p2p(values: np.ndarray) -> float:
    """Peak-to-peak of uniform samples of one period, each extreme refined by the parabola
    through it and its neighbours (the grid alone would err by O(h^2))."""
    v = np.asarray(values, dtype=float)

    def peak(i: int, sign: float) -> float:
        a, b, c = sign * v[i - 1], sign * v[i], sign * v[(i + 1) % v.size]
        den = a - 2.0 * b + c
        return sign * (b - 0.125 * (c - a) ** 2 / den if den < 0 else b)

    return peak(int(np.argmax(v)), 1.0) - peak(int(np.argmin(v)), -1.0)


# -- the study ---------------------------------------------------------------------------------

def run(study: runner.Study) -> None:
    omega = cases.CLUTCH_RIG_OMEGA
    H_main, H_big = (12, 24) if study.quick else (12, 48)
    chain = cases.clutch_rig(ZETA)
    parts = rig_parts(chain)
    reduced = reduced_model(chain)
    study.describe("clutch rig (Table 1, frictionless)",
                   {k: v for k, v in parts.items() if k not in ("clearance", "C")},
                   inferred=False)
    study.report("C_assumed", parts["C"], f"assumed clutch damping C (Nm s/rad), zeta {ZETA}")
    study.note(f"Table 1 gives no damping: a viscous damper across the clutch with zeta = {ZETA} "
               "of its second-stage mode on I1 I2/(I1+I2) is an assumption (sensitivity to zeta "
               f"{', '.join(map(str, ZETAS))} below).")
    study.note("Friction is left out: the paper's rig and its mdof HBM had a stick-slip clutch "
               "(k_d = 6000 Nm/rad and T_f, plus a dummy inertia I4); ours is frictionless, so it "
               "cannot show the paper's 'slight transition from the stick-slip phenomena'.")
    study.note("Table 2 (the paper's p2p values) and Fig. 5 are missing from our text: there are "
               "no paper numbers to compare with, only the three methods among themselves.")

    # natural frequencies and the dimensionless excitation frequency
    first = natural_frequencies_hz(chain, parts["alpha"])
    second = natural_frequencies_hz(chain, 1.0)
    i_red = reduced.I
    f_red = [math.sqrt(parts["alpha"] * reduced.K / i_red) / (2 * math.pi),
             math.sqrt(reduced.K / i_red) / (2 * math.pi)]
    f_ref = chain.reference_frequency() / (2 * math.pi)
    study.report("f_3dof_first_stage_hz", first, "3-dof natural frequencies, clutch in first "
                 "stage (k_c1), Hz")
    study.report("f_3dof_second_stage_hz", second, "3-dof natural frequencies, clutch in second "
                 "stage (k_c2), Hz")
    study.report("f_sdof_hz", f_red, "reduced sdof natural frequencies, first / second stage, Hz")
    study.report("Omega_ours", EXCITATION_HZ / f_ref, f"Omega = 15 Hz / f_ref (f_ref = "
                 f"{f_ref:.4g} Hz, second stage, as in the paper's w_r)")
    study.report("Omega_first_stage", EXCITATION_HZ / first[0],
                 "15 Hz / lowest first-stage frequency")
    study.report("Omega_paper", EXCITATION_HZ / PAPER_F1_HZ, "15 Hz / 45.8 Hz (Table 1's w_1)")
    readings = table1_readings(chain)
    f_read = [math.sqrt(k / j) / (2 * math.pi) for _, k, j in readings]
    best = int(np.argmin([abs(f / PAPER_F1_HZ - 1.0) for f in f_read]))
    study.write_csv("natural_frequencies.csv", {
        "reading": [name for name, _, _ in readings] + ["3-dof chain, first stage (lowest)",
                                                         "3-dof chain, second stage (lowest)"],
        "stiffness_Nm_per_rad": [k for _, k, _ in readings] + [np.nan, np.nan],
        "inertia_kg_m2": [j for _, _, j in readings] + [np.nan, np.nan],
        "f_Hz": f_read + [first[0], second[0]],
        "ratio_to_45.8Hz": [f / PAPER_F1_HZ for f in f_read + [first[0], second[0]]]})
    study.report("closest_reading_hz", f_read[best], f"closest reading of w_1 = 45.8 Hz: "
                 f"{readings[best][0]}")
    w1 = 2 * math.pi * PAPER_F1_HZ
    study.report("stiffness_for_45.8Hz_on_reduced_inertia", w1**2 * i_red,
                 "stiffness (Nm/rad) that would give 45.8 Hz on the reduced inertia")
    study.report("inertia_for_45.8Hz_on_kc1", parts["K"] * parts["alpha"] / w1**2,
                 "inertia (kg m^2) that would give 45.8 Hz on k_c1")
    study.note(f"w_1 = 45.8 Hz of Table 1 is not a natural frequency of the model built from "
               f"Table 1's own values: the lowest is {first[0]:.4g} Hz with the clutch in its "
               f"first stage and {second[0]:.4g} Hz in its second; no reading tried matches "
               f"(closest: {readings[best][0]}, {f_read[best]:.4g} Hz). The model is not changed "
               f"to match. So 15 Hz is Omega = {EXCITATION_HZ / f_ref:.3g} of our f_ref (and "
               f"{EXCITATION_HZ / first[0]:.3g} of the first-stage mode), not the paper's 0.33.")

    # the main comparison: NS, 3-dof HBM, sdof HBM
    settings = HBSettings(H_main, samples_for(H_main))
    study.log("HBM of the 3-dof chain and of the reduced sdof model")
    full = solve_point(chain, omega, settings)
    red = solve_point(reduced, omega, settings)
    study.log("simulation of the 3-dof chain from rest")
    sim = simulate(chain, omega, options=SWEEP_SIMULATION)
    if not (full.converged and red.converged and sim.converged):
        raise RuntimeError(f"a method failed: HBM 3-dof {full.converged}, HBM sdof "
                           f"{red.converged}, NS {sim.message}")
    T = 2 * math.pi / omega
    t = np.linspace(0.0, 2 * T, 801)
    hf = hbm_theta3(chain, full, t)
    hr = reduced_theta3(chain, reduced, red, t)
    ns = simulated_theta3(chain, sim)
    fine = np.linspace(0.0, T, 8193)[:-1]
    p2p_full = p2p(hbm_theta3(chain, full, fine)["acc"])
    p2p_red = p2p(reduced_theta3(chain, reduced, red, fine)["acc"])
    # the located extremes of r2 make the NS p2p independent of the sample grid
    p2p_ns = parts["ks"] / parts["I3"] * sim.coordinate_summaries[1].p2p
    exact = linear_first_stage(chain, omega)

    d_max = max(sim.coordinate_summaries[0].max, full.coordinate_summaries()[0].max)
    d_min = min(sim.coordinate_summaries[0].min, full.coordinate_summaries()[0].min)
    study.report("delta_max", d_max, "delta_max (rad), NS / 3-dof HBM")
    study.report("delta_min", d_min, "delta_min (rad)")
    study.report("b", parts["b"], "b (rad), half of 2b = 1.489 deg")
    inside = bool(-parts["b"] < d_min and d_max < parts["b"])
    study.report("clutch_stays_in_first_stage", inside, "clutch stays inside +-b all cycle")
    threshold = parts["Tp"] * (parts["b"] - exact["delta_mean"]) / exact["delta_amp"]
    study.report("Tp_to_reach_transition", threshold, "T_p (Nm) at which delta_max would reach "
                 "+b (linear first-stage response, exact below it)")
    if inside:
        study.note(f"At Table 1's T_m = 0.2 Nm and T_p = 1.1 Nm the frictionless clutch never "
                   f"leaves its first stage (delta from {d_min:.3g} to {d_max:.3g} rad, b = "
                   f"{parts['b']:.4g} rad; T_p would have to exceed {threshold:.3g} Nm): the "
                   "response is linear, one harmonic, and the comparison below tests the "
                   "methods only on a linear response, not on the clearance nonlinearity.")

    rows = ["NS 3-dof", f"HBM 3-dof (n_max = {H_main})", f"HBM sdof (n_max = {H_main})",
            "linear first stage, exact"]
    values = [p2p_ns, p2p_full, p2p_red, exact["theta3_acc_p2p"]]
    study.write_csv("p2p_table.csv", {"method": rows, "theta3_acc_p2p_rad_s2": values,
                                      "relative_to_NS": [v / p2p_ns - 1.0 for v in values]})
    study.report("p2p_ns", p2p_ns, "p2p theta3'' (rad/s^2), NS 3-dof")
    study.report("p2p_hbm_full", p2p_full, f"p2p theta3'', HBM 3-dof (n_max = {H_main})")
    study.report("p2p_hbm_sdof", p2p_red, f"p2p theta3'', HBM reduced sdof (n_max = {H_main})")
    study.report("p2p_linear_exact", exact["theta3_acc_p2p"], "p2p theta3'', exact linear "
                 "first-stage response")
    study.report("rel_diff_hbm_full_vs_ns", p2p_full / p2p_ns - 1.0,
                 "(HBM 3-dof - NS) / NS, p2p")
    study.report("rel_diff_sdof_vs_ns", p2p_red / p2p_ns - 1.0, "(HBM sdof - NS) / NS, p2p")
    study.report("rel_diff_ns_vs_exact", p2p_ns / exact["theta3_acc_p2p"] - 1.0,
                 "(NS - exact linear) / exact linear, p2p")
    ns_full = hbm_theta3(chain, full, ns["t"])["acc"]
    study.report("max_waveform_diff_hbm_full_vs_ns", float(np.max(np.abs(ns_full - ns["acc"])))
                 / p2p_ns, "max |HBM 3-dof - NS| of theta3''(t) over the period / p2p")
    study.report("max_route_diff_ns", float(np.max(np.abs(ns["acc"] - ns["acc_route_b"])))
                 / p2p_ns, "NS: max |I3 balance - (theta_c'' + S_3 r'')| / p2p (two routes to "
                 "theta3'')")

    # more harmonics
    big = HBSettings(H_big, samples_for(H_big))
    full_big = solve_point(chain, omega, big)
    red_big = solve_point(reduced, omega, big)
    study.report("rel_diff_full_H", p2p(hbm_theta3(chain, full_big, fine)["acc"]) / p2p_full - 1,
                 f"HBM 3-dof p2p, n_max = {H_big} vs {H_main} (relative)")
    study.report("rel_diff_sdof_H", p2p(reduced_theta3(chain, reduced, red_big, fine)["acc"])
                 / p2p_red - 1, f"HBM sdof p2p, n_max = {H_big} vs {H_main} (relative)")
    amp = full.harmonic_amplitudes()
    study.report("higher_harmonic_share", float(np.sqrt(np.sum(amp[1:] ** 2)) / amp[0]),
                 "3-dof HBM: |harmonics 2..n_max| / |harmonic 1| of delta")

    # damping sensitivity
    sens = {"zeta": [], "C_Nms_per_rad": [], "p2p_hbm_3dof": [], "p2p_hbm_sdof": [],
            "p2p_ns_3dof": []}
    for zeta in ZETAS:
        c = cases.clutch_rig(zeta)
        rm = reduced_model(c)
        s_full = solve_point(c, omega, settings)
        s_red = solve_point(rm, omega, settings)
        sens["zeta"].append(zeta)
        sens["C_Nms_per_rad"].append(rig_parts(c)["C"])
        sens["p2p_hbm_3dof"].append(p2p(hbm_theta3(c, s_full, fine)["acc"]))
        sens["p2p_hbm_sdof"].append(p2p(reduced_theta3(c, rm, s_red, fine)["acc"]))
        if study.quick:
            sens["p2p_ns_3dof"].append(p2p_ns if zeta == ZETA else np.nan)
        else:
            study.log(f"simulation at zeta {zeta}")
            s = simulate(c, omega, options=SWEEP_SIMULATION)
            sens["p2p_ns_3dof"].append(rig_parts(c)["ks"] / rig_parts(c)["I3"]
                                       * s.coordinate_summaries[1].p2p if s.converged else np.nan)
    study.write_csv("damping_sensitivity.csv", sens)
    spread = (max(sens["p2p_hbm_3dof"]) - min(sens["p2p_hbm_3dof"])) / p2p_full
    study.report("p2p_hbm_3dof_by_zeta", sens["p2p_hbm_3dof"],
                 f"p2p theta3'' HBM 3-dof at zeta {ZETAS}")
    study.report("p2p_hbm_sdof_by_zeta", sens["p2p_hbm_sdof"], "p2p theta3'' HBM sdof, same zetas")
    if not study.quick:
        study.report("p2p_ns_by_zeta", sens["p2p_ns_3dof"], "p2p theta3'' NS 3-dof, same zetas")
    study.report("zeta_spread", spread, f"(max - min) / value at zeta {ZETA} of the 3-dof HBM p2p "
                 f"over zeta {ZETAS}")

    # time series: two excitation periods (the simulated period repeated)
    ns_t = np.concatenate([ns["t"], ns["t"] + T])
    study.write_csv("time_series.csv", {
        "t_s": t, "delta_hbm_3dof": hf["delta"], "theta3_acc_hbm_3dof": hf["acc"],
        "delta_hbm_sdof": hr["delta"], "theta3_acc_hbm_sdof": hr["acc"]})
    study.write_csv("time_series_ns.csv", {
        "t_s": ns_t, "delta_ns_3dof": np.tile(ns["delta"], 2),
        "theta3_acc_ns_3dof": np.tile(ns["acc"], 2)})
    draw(study, t, hf, hr, ns_t, ns, parts["b"], H_main, "fig5_theta3_acceleration.png",
         f"Clutch rig, 15 Hz, Table 1 (T_p = {parts['Tp']:g} Nm), frictionless, zeta {ZETA} "
         "assumed")
    if not study.quick:
        beyond_table1(study, chain, 1.5 * threshold, (H_main, H_big))


def beyond_table1(study: runner.Study, chain: TorsionalChain, Tp: float,
                  harmonics: tuple[int, int]) -> None:
    """Not in the paper: the same comparison at a T_p that takes the clutch across +-b, because
    at Table 1's T_p the response is linear and tests nothing of the clearance."""
    omega = cases.CLUTCH_RIG_OMEGA
    model = chain.with_parameters(**{"engine.Tp": Tp})
    reduced = reduced_model(model)
    parts = rig_parts(model)
    study.note(f"Supplementary case, not in the paper: T_p = {Tp:.4g} Nm (1.5 times the "
               "first-stage threshold), so that the clutch does cross its transitions; the same "
               "NS / 3-dof HBM / sdof HBM comparison of theta3''.")
    study.log(f"supplementary case T_p = {Tp:.4g} Nm: simulation from rest")
    sim = simulate(model, omega, options=SWEEP_SIMULATION)
    if not sim.converged:
        study.note(f"supplementary case: no periodic simulated state ({sim.message})")
        return
    T = 2 * math.pi / omega
    fine = np.linspace(0.0, T, 8193)[:-1]
    p2p_ns = parts["ks"] / parts["I3"] * sim.coordinate_summaries[1].p2p
    rows = {"method": ["NS 3-dof"], "n_max": [np.nan], "theta3_acc_p2p_rad_s2": [p2p_ns],
            "delta_max": [sim.coordinate_summaries[0].max],
            "delta_min": [sim.coordinate_summaries[0].min]}
    curves = {}
    for H in harmonics:
        settings = HBSettings(H, samples_for(H))
        full = solve_point(model, omega, settings)
        red = solve_point(reduced, omega, settings)
        for label, sol, acc in (
                ("HBM 3-dof", full, lambda s: hbm_theta3(model, s, fine)["acc"]),
                ("HBM sdof", red, lambda s: reduced_theta3(model, reduced, s, fine)["acc"])):
            value = p2p(acc(sol)) if sol.converged else np.nan
            rows["method"].append(label)
            rows["n_max"].append(H)
            rows["theta3_acc_p2p_rad_s2"].append(value)
            rows["delta_max"].append(sol.summary().max)
            rows["delta_min"].append(sol.summary().min)
            key = "full" if label == "HBM 3-dof" else "sdof"
            study.report(f"beyond_p2p_{key}_nmax{H}", value, f"supplementary: p2p theta3'', "
                         f"{label} (n_max = {H})")
            study.report(f"beyond_rel_diff_{key}_nmax{H}", value / p2p_ns - 1.0,
                         f"supplementary: ({label} n_max = {H} - NS) / NS")
        curves[H] = (full, red)
    study.report("beyond_p2p_ns", p2p_ns, "supplementary: p2p theta3'', NS 3-dof")
    # What the truncation to n_max harmonics alone does to the simulated theta3'': if the HBM's
    # deficit matches it, the HBM is right about the harmonics it has and misses only the
    # spline mode (far up, near harmonic f_spline / 15 Hz).
    acc_ns = simulated_theta3(model, sim)["acc"]
    f_spline = natural_frequencies_hz(model, 1.0)[-1]
    study.report("spline_mode_harmonic", f_spline / EXCITATION_HZ, "spline mode / 15 Hz (the "
                 "harmonic index at which the shaft resonates)")
    trunc = {}
    for H in harmonics + (SPLINE_HARMONICS,):
        trunc[H] = study.report(f"beyond_ns_truncated_nmax{H}",
                                truncated_p2p(acc_ns, H) / p2p_ns - 1.0,
                                f"supplementary: NS theta3'' truncated to {H} harmonics, p2p "
                                "relative to NS")
    hbm = {H: study.numbers[f"beyond_rel_diff_full_nmax{H}"] for H in harmonics}
    matched = all(abs(hbm[H] - trunc[H]) <= 0.1 * abs(trunc[H]) + 1e-3 for H in harmonics)
    study.note("Supplementary case: the 3-dof HBM's p2p theta3'' differs from NS by "
               + ", ".join(f"{100 * hbm[H]:.2g} % (n_max = {H})" for H in harmonics)
               + "; the NS signal itself truncated to the same harmonics differs by "
               + ", ".join(f"{100 * trunc[H]:.2g} %" for H in harmonics)
               + f", and by {100 * trunc[SPLINE_HARMONICS]:.2g} % with {SPLINE_HARMONICS}: "
               + ("the gap is the harmonic truncation (the spline mode sits near harmonic "
                  f"{f_spline / EXCITATION_HZ:.0f}), not an error in the harmonics kept."
                  if matched else "the gap is NOT explained by the truncation alone."))
    study.report("beyond_delta_range", [sim.coordinate_summaries[0].min,
                                        sim.coordinate_summaries[0].max],
                 "supplementary: NS delta_min, delta_max (rad)")
    study.write_csv("beyond_table1_p2p.csv", rows)
    H = harmonics[0]
    t = np.linspace(0.0, 2 * T, 801)
    full, red = curves[H]
    ns = simulated_theta3(model, sim)
    ns_t = np.concatenate([ns["t"], ns["t"] + T])
    draw(study, t, hbm_theta3(model, full, t), reduced_theta3(model, reduced, red, t), ns_t, ns,
         parts["b"], H, "beyond_table1_theta3_acceleration.png",
         f"Not in the paper: T_p = {Tp:.3g} Nm (clutch crosses +-b), zeta {ZETA} assumed")


def draw(study: runner.Study, t: np.ndarray, hf: dict, hr: dict, ns_t: np.ndarray, ns: dict,
         b: float, H: int, name: str, title: str) -> None:
    """Fig. 5(b) style: theta3'' (top) and delta with the transitions +-b (bottom) over two
    excitation periods; NS circles, 3-dof HBM solid, sdof HBM dash-dot."""
    fig, axes = figures.figure(2, 1, size=(7.0, 6.0))
    every = max(1, ns["t"].size // 40)  # circles, not a solid band
    series = (("acc", "theta3'' (rad/s^2)"), ("delta", "delta = theta1 - theta2 (rad)"))
    for ax, (key, label) in zip(axes, series):
        ax.plot(ns_t[::every], np.tile(ns[key], 2)[::every], "o", ms=5, mfc="none", mec="tab:red",
                mew=0.8, label="NS (3-dof)")
        ax.plot(t, hf[key], "-", color="k", lw=1.3, label=f"HBM 3-dof (n_max = {H})")
        ax.plot(t, hr[key], "-.", color="tab:blue", lw=1.3, label=f"HBM sdof (n_max = {H})")
        if key == "delta":
            figures.draw_transitions(ax, b)
        figures.finish_axes(ax, xlabel=ax is axes[-1], legend=ax is axes[0], ylabel=label)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(title, fontsize=10)
    study.save_figure(fig, name)


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
