"""Peaks benchmark: ``peaks --sensitivity b,alpha`` against the frequency response alone.

Issue 10 asks that locating every peak with its sensitivities cost under 1.5 times the
frequency response it is read from. Prints, measured in this one run (machine-dependent;
compare the ratio): for Case 2 (alpha 0.25, Omega 0.2-1.6, the Fig. 8 case) and Fig. 14
(Omega 0.2-1.5), default frf options (stability, switching), measure p2p: the frequency
response's seconds, the peaks' own seconds after it (location, order, stability and the
sensitivities to b and alpha), the number of peaks, and (frf + peaks) / frf, each the
median of REPEAT runs, the CasADi Functions built outside the timing.

Run: python benchmarks/bench_peaks.py [--repeat 3] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from clearance_hbm.frf import frequency_response  # noqa: E402
from clearance_hbm.peaks import find_peaks  # noqa: E402
from formulation import cases  # noqa: E402

CASES = (("case2", 0.2, 1.6), ("fig14", 0.2, 1.5))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", action="store_true", help="cProfile of one peaks call")
    args = ap.parse_args()
    for name, lo, hi in CASES:
        model = cases.get_case(name)
        find_peaks(frequency_response(model, lo, hi), "p2p", ("b", "alpha"))  # builds
        t_frf, t_pk = [], []
        for _ in range(args.repeat):
            t = time.perf_counter()
            r = frequency_response(model, lo, hi)
            t_frf.append(time.perf_counter() - t)
            t = time.perf_counter()
            peaks = find_peaks(r, "p2p", ("b", "alpha"))
            t_pk.append(time.perf_counter() - t)
        f, p = statistics.median(t_frf), statistics.median(t_pk)
        print(f"{name}: frf {f:.3g} s ({sum(len(b) for b in r.branches)} points), peaks "
              f"{p:.3g} s ({len(peaks)} peaks, {sum(pk.q > 1 for pk in peaks)} on period-q "
              f"branches), (frf + peaks) / frf = {(f + p) / f:.2f}")
        if args.profile:
            pr = cProfile.Profile()
            pr.enable()
            find_peaks(r, "p2p", ("b", "alpha"))
            pr.disable()
            pstats.Stats(pr).sort_stats("cumtime").print_stats(15)


if __name__ == "__main__":
    main()
