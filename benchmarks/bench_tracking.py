"""Hill tracking benchmark: along whole frequency responses (no stability computed on them),
Hill's exponents followed from each point's full result to the next point, this tree against
a checkout of another commit, each in a fresh process: how many points still need the full
eigenproblem and selection, the largest difference of the followed multipliers from the full
method's, and the time of a followed point against a full one.

Cases: Fig. 14 (Omega 0.2-1.5) at H 12 / N 256 and H 24 / N 512, Case 2 (0.2-1.6) at H 24.

Run: python benchmarks/bench_tracking.py --baseline /work/prev
"""

from __future__ import annotations

import argparse

from checkout import HERE, run_in

RUN = r"""
import json, sys, time
import numpy as np
from threadpoolctl import threadpool_limits
from clearance_hbm.frf import FRFOptions, frequency_response
from continuation.hill_tracking import track
from continuation.floquet import floquet
from formulation.cases import get_case
from formulation.residual import HBSettings
case, H, lo, hi = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
model = get_case(case)
w = model.reference_frequency()
st = HBSettings(H, 256 * H // 12)
b = frequency_response(model, lo * w, hi * w, st,
                       FRFOptions(stability=False, branch_switching=False)).branches[0]
try:  # the baseline's tree may not have it
    from clearance_hbm.stability import hill_matrices
    mats = [hill_matrices(b.solution(i)) for i in range(len(b))]
except ImportError:
    from clearance_hbm.frf import HBProblem, _Tracer
    tr = _Tracer(HBProblem(model), st, FRFOptions(), np.ones(1), (lo * w, hi * w), 1.0)
    mats = [tr.hill_matrices(np.append(p.coefficients.ravel(), p.omega)) for p in b.points]
threadpool_limits(1)  # as the frequency response runs them (FRFOptions.blas_threads)
t = time.perf_counter()
full = [floquet(D0, D1, D2, 1, H, nu, trace) for D0, D1, D2, nu, trace in mats]
t_full = (time.perf_counter() - t) / len(mats)
t = time.perf_counter()
got = [track(D0, D1, D2, 1, H, nu, prev, trace)
       for (D0, D1, D2, nu, trace), prev in zip(mats[1:], full)]
t_track = (time.perf_counter() - t) / len(got)
worst = max(max(float(np.abs(f.multipliers - m).min()) for m in g.multipliers)
            for f, g in zip(full[1:], got) if g is not None)
print(json.dumps({"points": len(got), "full": sum(g is None for g in got), "worst": worst,
                  "t_full": t_full, "t_track": t_track}))
"""

CASES = (("fig14", 12, 0.2, 1.5), ("fig14", 24, 0.2, 1.5), ("case2", 24, 0.2, 1.6))


def run(root: str, *args) -> dict:
    return run_in(root, RUN, *args)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="checkout of the commit to compare with")
    args = ap.parse_args()
    for case, H, lo, hi in CASES:
        for name, root in (("baseline", args.baseline), ("this tree", HERE)):
            d = run(root, case, H, lo, hi)
            print(f"{case} H {H} {name}: the full method at {d['full']} of {d['points']} "
                  f"followed points; followed multipliers within {d['worst']:.1e} of it; "
                  f"{d['t_track'] * 1e3:.2f} ms a followed point (including the failed tries) "
                  f"against {d['t_full'] * 1e3:.2f} ms a full one", flush=True)


if __name__ == "__main__":
    main()
