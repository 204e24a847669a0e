"""Evaluation benchmark: one call of the residual R and of R with its Jacobian (the buffered
dense Functions the continuation evaluates), this tree against a checkout of another commit,
each in a fresh process, alternately.

Cases: Fig. 14's sdof at H 12 / N 256, H 24 / N 512 and H 48 / N 1024 (the period-2 branches
of the H 24 curve run at H 48), and the 10-inertia chain at H 12 / N 256. Per case: the best of
REPEAT batches of 200 calls, in ms, the ratio baseline / this tree, and whether both trees give
the same R and Jacobian (to 1e-12 of their size) at the same unknowns.

Run: python benchmarks/bench_evaluation.py --baseline /work/prev [--repeat 5]
"""

from __future__ import annotations

import argparse

from checkout import HERE, run_in

RUN = r"""
import json, sys, time
import numpy as np
sys.path.insert(0, "benchmarks")
from formulation import cases
from formulation.residual import HBSettings, build_residual, buffered
from bench_foundation import ten_dof_chain
case, H, N, repeat = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
model = ten_dof_chain(0.1) if case == "chain" else cases.get_case(case)
hb = build_residual(model, HBSettings(H, N))
p = hb.parameter_vector(model)
size = 2 * H + 1
a = np.zeros(hb.nvar)
rng = np.random.default_rng(0)
for d in range(model.ndof):  # a mean, a fundamental reaching the second stage, small harmonics
    a[d * size:(d + 1) * size] = np.r_[0.3, 1.5, 0.4, 0.02 * rng.normal(size=size - 3)]
w = model.reference_frequency()
out = {}
for name, f in (("RJ", buffered(hb.RJ_dense)), ("R", buffered(hb.R))):
    f(a, w, p)
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(200):
            f(a, w, p)
        best = min(best, (time.perf_counter() - t) / 200)
    out[name] = best
    out[name + "_value"] = np.array(f(a, w, p)).tolist()
print(json.dumps(out))
"""

CASES = (("fig14", 12, 256), ("fig14", 24, 512), ("fig14", 48, 1024), ("chain", 12, 256))


def run(root: str, case: str, H: int, N: int, repeat: int) -> dict:
    return run_in(root, RUN, case, H, N, repeat)


def main() -> None:
    import numpy as np
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="checkout of the commit to compare with")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    for case, H, N in CASES:
        base = run(args.baseline, case, H, N, args.repeat)
        this = run(HERE, case, H, N, args.repeat)
        same = all(np.allclose(this[k + "_value"], base[k + "_value"], rtol=0,
                               atol=1e-12 * max(1.0, np.abs(base[k + "_value"]).max()))
                   for k in ("RJ", "R"))
        print(f"{case} H {H} N {N}: R+J {base['RJ'] * 1e3:.3f} -> {this['RJ'] * 1e3:.3f} ms "
              f"(x{base['RJ'] / this['RJ']:.2f}), R {base['R'] * 1e3:.3f} -> "
              f"{this['R'] * 1e3:.3f} ms (x{base['R'] / this['R']:.2f}); same values: {same}",
              flush=True)


if __name__ == "__main__":
    main()
