"""Frequency-response benchmark: whole curves with stability, against a simulation sweep.

Prints, all measured in this one run (machine-dependent; compare ratios, not seconds):
  1. Case 2 (alpha = 0.25; the paper's Fig. 8 case), H = 12, N = 256, Omega 0.2-1.6, Hill
     stability at every point: time to build the Functions for a new structure, the period-1
     curve's wall time after the build, its points, residual and Hill evaluations, the time per
     point, and the same with automatic switching onto the period-doubled branches;
  2. a numerical-simulation up-sweep over the same frequency points (steady state at each,
     started from the previous one), and the ratio;
  3. Fig. 14 (the curve NLvib was timed on here): time per point with stability, against the
     reference figures quoted in the issue (NLvib under Octave 0.017-0.043 s per point without
     stability, NLvib-py 0.11-0.21 s), which were not measured in this run;
  4. a 10-inertia chain with 3 clearances (27 harmonic blocks of 25 unknowns: 225 unknowns),
     H = 12, Omega 0.2-1.6: the curve without and with stability.

Run: python benchmarks/bench_frf.py [--sim-stride K] [--skip-chain]
(--sim-stride K simulates every K-th point only and scales the sweep time by K; the output says
so. The full run takes a few minutes, most of it in the simulation sweep.)
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from clearance_hbm.frf import FRFOptions, frequency_response  # noqa: E402
from bench_foundation import ten_dof_chain as chain  # noqa: E402
from formulation import HBSettings, cases  # noqa: E402
from formulation.residual import HarmonicBalance  # noqa: E402
from simulation import simulate  # noqa: E402

NLVIB_OCTAVE = (0.017, 0.043)  # s per point, Fig. 14 curve, H = 12, N = 256, quoted in issue 3
NLVIB_PY = (0.11, 0.21)


def curve(model, w0: float, w1: float, **options):
    t = time.perf_counter()
    r = frequency_response(model, w0, w1, HBSettings(12, 256), FRFOptions(**options))
    return r, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-stride", type=int, default=1)
    ap.add_argument("--skip-chain", action="store_true")
    args = ap.parse_args()

    model = cases.case2()
    t = time.perf_counter()
    hb = HarmonicBalance(model, HBSettings(12, 256))
    hb.hill  # noqa: B018 - the Hill Functions are part of the build
    build = time.perf_counter() - t
    curve(model, 0.2, 0.21)  # builds and caches everything the curve uses
    r, wall = curve(model, 0.2, 1.6, branch_switching=False)
    b = r.branches[0]
    print("1. Case 2, alpha 0.25, H 12, N 256, Omega 0.2-1.6, stability at every point")
    print(f"   build (R, RJ, solver, Hill Functions): {build:.3f} s")
    print(f"   period-1 curve: {wall:.3f} s, {len(b)} points, {b.evaluations} evaluations "
          f"(residual+Jacobian and Hill), {1e3 * wall / len(b):.2f} ms per point")
    print(f"   special points: {', '.join(f'{s.kind} {s.omega:.4f}' for s in b.special)}")
    r2, wall2 = curve(model, 0.2, 1.6)
    pts = sum(len(x) for x in r2.branches)
    print(f"   with branch switching: {wall2:.3f} s, {len(r2.branches)} branches, {pts} points")

    omegas = np.unique(np.round(b.omega, 12))[::args.sim_stride]
    t = time.perf_counter()
    state = None
    for w in omegas:
        sim = simulate(model, float(w), state)
        state = sim.state0
    sim_time = (time.perf_counter() - t) * args.sim_stride
    note = "" if args.sim_stride == 1 else f" (every {args.sim_stride}th point, scaled)"
    print(f"2. simulation up-sweep over the same {len(np.unique(b.omega))} frequencies{note}: "
          f"{sim_time:.1f} s; HBM curve with stability is {sim_time / wall:.0f} times faster")

    model14 = cases.fig14()
    curve(model14, 0.2, 0.21)
    r14, wall14 = curve(model14, 0.2, 1.5, branch_switching=False)
    n14 = len(r14.branches[0])
    per = wall14 / n14
    print(f"3. Fig. 14 curve, stability at every point: {wall14:.3f} s, {n14} points, "
          f"{1e3 * per:.2f} ms per point; quoted NLvib/Octave {NLVIB_OCTAVE[0]}-{NLVIB_OCTAVE[1]}"
          f" s per point without stability: {NLVIB_OCTAVE[0] / per:.0f}-"
          f"{NLVIB_OCTAVE[1] / per:.0f} times; NLvib-py {NLVIB_PY[0] / per:.0f}-"
          f"{NLVIB_PY[1] / per:.0f} times")

    if args.skip_chain:
        return
    print("4. 10-inertia chain, 3 clearances, H 12, N 256, Omega 0.2-1.6")
    for c in (0.1,):
        m = chain(c)
        wr = m.reference_frequency()
        curve(m, 0.2 * wr, 0.21 * wr, stability=False)
        for stab in (False, True):
            rc, wc = curve(m, 0.2 * wr, 1.6 * wr, stability=stab, branch_switching=False)
            bc = rc.branches[0]
            print(f"   dampers c = {c}, stability {'on ' if stab else 'off'}: {wc:.2f} s, "
                  f"{len(bc)} points, {1e3 * wc / len(bc):.1f} ms per point; {bc.message}")


if __name__ == "__main__":
    main()
