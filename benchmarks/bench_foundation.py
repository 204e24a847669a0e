"""Foundation benchmark: build, evaluate and solve the harmonic-balance residual (one DOF).

Prints, for H = 12, N = 256 on the Fig. 14 case:
  - the time to build the residual Functions (R, RJ, the solver's scaled pair) for a new
    structure, and the parameter-sensitivity Function RJp, built on first use,
  - one evaluation of R with dR/da and dR/dw (median of many, Python call included),
  - the same quantity for two reference constructions measured in this run: a plain numpy AFT
    residual with its analytic Jacobian (Eq. 19), and a scalar SX graph,
  - one single-frequency solve (Functions already built),
and the ratios between them. Figures are machine-dependent: compare ratios, not seconds.

Run: python benchmarks/bench_foundation.py
"""

from __future__ import annotations

import os
import statistics
import sys
import time

import casadi as ca
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from clearance_hbm.point import solve_point  # noqa: E402
from formulation import HBSettings, fourier  # noqa: E402
from formulation.cases import fig14  # noqa: E402
from formulation.residual import HarmonicBalance  # noqa: E402

H, N = 12, 256


def median_time(fn, repeat: int = 2000) -> float:
    fn()
    samples = []
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(repeat // 5):
            fn()
        samples.append((time.perf_counter() - t) / (repeat // 5))
    return statistics.median(samples)


def numpy_aft(model):
    """Plain numpy residual and Jacobian of Eq. (16)-(19) for the sdof model (reference)."""
    G, Gp = fourier.collocation(H, N)
    D = fourier.derivative(H)
    D2 = D @ D
    clr = model.clearance
    Q = np.zeros(2 * H + 1)
    Q[0] = model.excitation.mean
    Q[2] = model.excitation.harmonics[0].amplitude

    def rj(a, w):
        x = G @ a
        f = clr.force(x)
        g = clr.slope(x)
        R = model.I * w**2 * (D2 @ a) + model.C * w * (D @ a) + model.K * (Gp @ f) - Q
        J = model.I * w**2 * D2 + model.C * w * D + model.K * (Gp @ (g[:, None] * G))
        dw = 2 * model.I * w * (D2 @ a) + model.C * (D @ a)
        return R, J, dw

    return rj


def sx_graph(model):
    a = ca.SX.sym("a", 2 * H + 1)
    w = ca.SX.sym("w")
    G, Gp = (ca.DM(m) for m in fourier.collocation(H, N))
    D = fourier.derivative(H)
    x = ca.mtimes(G, a)
    R = model.I * w**2 * ca.mtimes(ca.DM(D @ D), a) + model.C * w * ca.mtimes(ca.DM(D), a) \
        + model.K * ca.mtimes(Gp, model.clearance.force(x))
    return ca.Function("sx", [a, w], [R, ca.jacobian(R, a), ca.jacobian(R, w)])


def ten_dof_chain(c: float = 0.02):
    """10 inertias in a semi-definite chain, 3 clearances (alpha 0.2, b 0.1) among 9 joints (9
    relative DOF), dampers c across every joint."""
    from formulation import (Clearance, ClearanceSpring, Damper, Excitation, Spring, Torque,
                             TorsionalChain)

    conns = []
    for i in range(9):
        if i in (0, 4, 7):
            conns.append(ClearanceSpring(i, i + 1, 1.0 + i, Clearance.symmetric(0.2, 0.1)))
        else:
            conns.append(Spring(i, i + 1, 2.0 + i))
        conns.append(Damper(i, i + 1, c))
    return TorsionalChain(tuple(1.0 + 0.1 * i for i in range(10)), tuple(conns),
                          (Torque(0, Excitation.single(0.05, 0.02)), Torque(9, Excitation(-0.05))))


def main() -> None:
    model = fig14()
    settings = HBSettings(H, N)
    t = time.perf_counter()
    hb = HarmonicBalance(model, settings)
    t_build = time.perf_counter() - t
    t = time.perf_counter()
    _ = hb.RJp  # built on first use
    t_build_p = time.perf_counter() - t

    p = hb.parameter_vector(model)
    a = solve_point(model, 0.6, settings).coefficients.ravel()
    t_eval = median_time(lambda: hb.RJ(a, 0.6, p))
    rj = numpy_aft(model)
    t_numpy = median_time(lambda: rj(a, 0.6))
    t = time.perf_counter()
    sx = sx_graph(model)
    t_sx_build = time.perf_counter() - t
    t_sx = median_time(lambda: sx(a, 0.6))
    # the three agree: a cross-check of the benchmark itself
    R1, J1, _ = (np.asarray(v) for v in hb.RJ(a, 0.6, p))
    R2, J2, _ = rj(a, 0.6)
    assert np.allclose(R1.ravel(), R2, atol=1e-12) and np.allclose(J1, J2, atol=1e-12)

    t_solve = median_time(lambda: solve_point(model, 0.6, settings), repeat=50)
    t_solve_res = median_time(lambda: solve_point(model, 0.686, settings), repeat=10)
    print(f"H = {H}, N = {N}, one DOF (Fig. 14 case)")
    print(f"  build residual Functions (MX)     {t_build * 1e3:8.2f} ms")
    print(f"  build dR/dp Function (first use)  {t_build_p * 1e3:8.2f} ms")
    print(f"  build scalar SX graph (reference) {t_sx_build * 1e3:8.2f} ms")
    print(f"  R + dR/da + dR/dw, CasADi MX      {t_eval * 1e3:8.3f} ms")
    print(f"  same, plain numpy AFT (reference) {t_numpy * 1e3:8.3f} ms")
    print(f"  same, scalar SX graph (reference) {t_sx * 1e3:8.3f} ms")
    print(f"  single-frequency solve, Omega 0.6 {t_solve * 1e3:8.2f} ms")
    print(f"  same at the resonance, Omega 0.686 (rootfinder fails, fallback) "
          f"{t_solve_res * 1e3:8.2f} ms")
    print(f"  ratios: MX/numpy {t_eval / t_numpy:.2f}, SX/MX {t_sx / t_eval:.2f}")

    chain = ten_dof_chain()
    t = time.perf_counter()
    hbc = HarmonicBalance(chain, settings)
    t_build_c = time.perf_counter() - t
    pc = hbc.parameter_vector(chain)
    w = 0.8 * chain.reference_frequency()
    ac = solve_point(chain, w, settings).coefficients.ravel()
    t_eval_c = median_time(lambda: hbc.RJ(ac, w, pc), repeat=500)
    t_solve_c = median_time(lambda: solve_point(chain, w, settings), repeat=10)
    print(f"10-inertia chain, 3 clearances ({chain.ndof} DOF, {hbc.nvar} unknowns)")
    print(f"  build residual Functions          {t_build_c * 1e3:8.2f} ms")
    print(f"  R + dR/da + dR/dw                 {t_eval_c * 1e3:8.3f} ms")
    print(f"  single-frequency solve            {t_solve_c * 1e3:8.2f} ms")


if __name__ == "__main__":
    main()
