"""Continuation-engine benchmark: loci against frequency responses, and the frequency
response's time per point against a checkout of the previous main.

Prints, all measured in this one run (machine-dependent; compare the ratios):
  1. the fold locus of Case 2's primary resonance in F_p (0.005-0.03, Omega 0.6-1.0) and the
     period-doubling locus of Fig. 12's case in alpha (0-0.25, Omega 1.0-2.6): points, the
     locus's own time (after the frequency response that finds its start points) and the time
     of one frequency response of the same case over the same range, REPEAT times alternately;
     the issue asks that a 100-point locus cost no more than 3 frequency responses (min and
     median of the per-run ratios);
  2. with --baseline DIR (a checkout of the previous main, e.g. ``git worktree add /tmp/prev
     31127c3``): the default frf (stability, switching) on the Fig. 14 case (Omega 0.2-1.5) and
     Case 2 (0.2-1.6), each run REPEAT times alternately by this tree and by DIR in fresh
     processes; min and median seconds per point and their ratio (the refactor must stay within
     10 %).

Run: python benchmarks/bench_continuation.py [--baseline DIR] [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from checkout import HERE, run_in
sys.path.insert(0, HERE)

from clearance_hbm.frf import frequency_response  # noqa: E402
from clearance_hbm.loci import locus  # noqa: E402
from formulation import cases  # noqa: E402

PER_POINT = r"""
import json, sys, time
from formulation import cases
from clearance_hbm.frf import frequency_response
model = cases.get_case(sys.argv[1]); lo, hi = float(sys.argv[2]), float(sys.argv[3])
frequency_response(model, lo, lo + 0.05)  # build the Functions outside the timing
t = time.perf_counter(); r = frequency_response(model, lo, hi); t = time.perf_counter() - t
print(json.dumps({"seconds": t, "points": sum(len(b) for b in r.branches),
                  "special": [round(s.omega, 6) for s in r.special_points]}))
"""


def loci(repeat: int) -> None:
    for label, model, kind, name, rng, w in (
            ("Case 2 folds in Fp", cases.case2(), "fold", "Fp", (0.005, 0.03), (0.6, 1.0)),
            ("Fig. 12 doublings in alpha", cases.get_case("fig12"), "period-doubling", "alpha",
             (0.0, 0.25), (1.0, 2.6))):
        frequency_response(model, w[0], w[0] + 0.05)  # builds, outside the timing
        locus(model, kind, name, *rng, *w)
        ratios, n = [], 0
        for _ in range(repeat):  # alternating, so that a drift of the machine hits both
            t = time.perf_counter()
            frequency_response(model, *w)
            t_frf = time.perf_counter() - t
            t = time.perf_counter()
            r = locus(model, kind, name, *rng, *w)
            t_locus = time.perf_counter() - t - t_frf  # the locus's own part (same frf)
            n = sum(len(lc.points) for lc in r.loci)
            ratios.append(100 * t_locus / n / t_frf)
            print(f"  {label}: {n} locus points in {t_locus:.2f} s after its frequency "
                  f"response; one frequency response {t_frf:.2f} s")
        print(f"{label}: per 100 locus points {min(ratios):.2f} (min) / "
              f"{statistics.median(ratios):.2f} (median) frequency responses")


def against(baseline: str, repeat: int) -> None:
    for case, lo, hi in (("fig14", 0.2, 1.5), ("case2", 0.2, 1.6)):
        runs = {"this tree": [], "baseline": []}
        points = {}
        for _ in range(repeat):
            for key, root in (("this tree", HERE), ("baseline", baseline)):
                d = run_in(root, PER_POINT, case, lo, hi)
                runs[key].append(d["seconds"] / d["points"])
                points[key] = (d["points"], d["special"])
        same = points["this tree"] == points["baseline"]
        a, b = runs["this tree"], runs["baseline"]
        print(f"{case}: s/point this tree min {min(a):.4g} median {statistics.median(a):.4g}; "
              f"baseline min {min(b):.4g} median {statistics.median(b):.4g}; ratio min "
              f"{min(a) / min(b):.3f} median {statistics.median(a) / statistics.median(b):.3f}"
              f"; same points and special points: {same}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=None, help="checkout of the previous main")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    loci(args.repeat)
    if args.baseline:
        against(args.baseline, args.repeat)


if __name__ == "__main__":
    main()
