"""Where the time of a frequency response goes (issue 12), measured inside one run: the time
spent in the residual's CasADi evaluations (by Function and size), in Hill's full
eigenproblems, in the followed Hill sets and in the orbit monodromies, and the rest (the
continuation's own Python and numpy: predictor, chord solves, step control, events, recording).

The numerical work (evaluations + eigenproblems + followed sets + orbits) is what the curve
costs at today's counts with no overhead at all. It is set beside the issue's targets, measured
in the same run:

  1. Fig. 14 case, Omega 0.2-1.5, default frf at H 12 / N 256 and H 24 / N 512 against a tenth
     of the baseline's default frf (the 10x target);
  2. the stability overhead, ``--no-branch-switching`` against ``--no-stability``, on the
     Fig. 14 case and the 10-inertia chain: the stability's work (eigenproblems, followed sets,
     orbits, and the evaluations the located special points' trial points add) against 0.3 of
     the curve without stability (the target 1.3).

Every curve runs in a fresh process after a short curve that builds its Functions; REPEAT runs
each, alternated, and the minimum is reported (the shares are of that run).

Run: python benchmarks/bench_floor.py --baseline /work/baseline [--repeat 3] [--skip-chain]
"""

from __future__ import annotations

import argparse
import json
import os

from bench_stability import run as run_plain
from checkout import HERE, run_in

RUN = r"""
import json, sys, time
sys.path.insert(0, "benchmarks")
from formulation import cases
from formulation.residual import HBSettings
import clearance_hbm.frf as frf
from bench_foundation import ten_dof_chain
case, lo, hi, H, N, opts = sys.argv[1], *map(float, sys.argv[2:4]), *map(int, sys.argv[4:6]), \
    json.loads(sys.argv[6])
spent, calls = {}, {}
def timed(key, f):
    def g(*a, **k):
        t = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            spent[key] = spent.get(key, 0.0) + time.perf_counter() - t
            calls[key] = calls.get(key, 0) + 1
    return g
plain_buffered = frf.buffered
def buffered(f):  # the residual's Functions, by name and size
    return timed(f"{f.name()} ({f.size1_out(0)} rows)", plain_buffered(f))
frf.buffered = buffered
def hill(D0, *a, **k):
    return timed(f"Hill eigenproblem ({2 * D0.shape[0]} rows)", plain_floquet)(D0, *a, **k)
plain_floquet, frf.floquet = frf.floquet, hill
frf.track = timed("followed Hill set", frf.track)
frf.OrbitMonodromy.__call__ = timed("orbit monodromy", frf.OrbitMonodromy.__call__)
frf.orbit_monodromy = timed("orbit monodromy", frf.orbit_monodromy)
model = ten_dof_chain(0.1) if case == "chain" else cases.get_case(case)
w = model.reference_frequency()
settings, options = HBSettings(H, N), frf.FRFOptions(**opts)
frf.frequency_response(model, lo * w, (lo + 0.02) * w, settings, options)
if options.stability:  # Hill's Functions, where the low end needed none
    frf.frequency_response(model, (hi - 0.02) * w, hi * w, settings, options)
spent.clear(); calls.clear()
t = time.perf_counter()
r = frf.frequency_response(model, lo * w, hi * w, settings, options)
t = time.perf_counter() - t
print(json.dumps({"seconds": t, "points": sum(len(b) for b in r.branches),
                  "spent": spent, "calls": calls}))
"""


def run(case: str, lo: float, hi: float, H: int, N: int, **opts) -> dict:
    return run_in(HERE, RUN, case, lo, hi, H, N, json.dumps(opts))


def best(repeat: int, runs: dict[str, tuple]) -> dict[str, dict]:
    """The fastest of ``repeat`` alternated runs of each entry (name -> run() arguments)."""
    got: dict[str, dict] = {}
    for _ in range(repeat):
        for name, (args, opts) in runs.items():
            d = run(*args, **opts)
            if name not in got or d["seconds"] < got[name]["seconds"]:
                got[name] = d
    return got


def evaluations(d: dict) -> float:
    return sum(s for k, s in d["spent"].items() if k.startswith(("R", "RJ")))


def stability(d: dict) -> float:
    return sum(s for k, s in d["spent"].items() if not k.startswith(("R", "RJ")))


def show(label: str, d: dict) -> None:
    t = d["seconds"]
    print(f"  {label}: {t:.3f} s, {d['points']} points")
    for k in sorted(d["spent"], key=lambda k: -d["spent"][k]):
        s, n = d["spent"][k], d["calls"][k]
        print(f"    {k}: {s:.3f} s ({100 * s / t:.0f} %), {n} calls of {1e6 * s / n:.0f} us")
    rest = t - evaluations(d) - stability(d)
    print(f"    the rest (Python and numpy of the continuation): {rest:.3f} s "
          f"({100 * rest / t:.0f} %)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="checkout of commit 31127c3")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-chain", action="store_true")
    args = ap.parse_args()
    base = os.path.abspath(args.baseline)

    print("1. Fig. 14 case, Omega 0.2-1.5, default frf, against a tenth of the baseline's")
    for H, N in ((12, 256), (24, 512)):
        ours, baseline = None, float("inf")
        for _ in range(args.repeat):  # alternated: the machine's speed drifts
            d = run("fig14", 0.2, 1.5, H, N)
            ours = d if ours is None or d["seconds"] < ours["seconds"] else ours
            baseline = min(baseline, run_plain(base, "fig14", 0.2, 1.5, H, N)["seconds"])
        show(f"H {H}", ours)
        work = evaluations(ours) + stability(ours)
        print(f"  H {H}: the target, a tenth of the baseline's {baseline:.3f} s: "
              f"{baseline / 10:.3f} s; the evaluations alone take {evaluations(ours):.3f} s "
              f"({10 * evaluations(ours) / baseline:.2f} of it), the numerical work "
              f"{work:.3f} s ({10 * work / baseline:.2f} of it)")

    print("2. stability overhead: no switching, stability on / off")
    for case, lo, hi in [("fig14", 0.2, 1.5)] + ([] if args.skip_chain else
                                                  [("chain", 0.2, 1.0)]):
        got = best(args.repeat, {
            "stability": ((case, lo, hi, 12, 256), {"branch_switching": False}),
            "no stability": ((case, lo, hi, 12, 256), {"branch_switching": False,
                                                        "stability": False})})
        on, off = got["stability"], got["no stability"]
        show(f"{case} with stability", on)
        show(f"{case} without", off)
        work = stability(on) + evaluations(on) - evaluations(off)
        print(f"  {case}: overhead {on['seconds'] / off['seconds']:.2f}; the stability's "
              f"work (with the evaluations its events add) {work:.3f} s, against the target's "
              f"0.3 x {off['seconds']:.3f} = {0.3 * off['seconds']:.3f} s: the work alone "
              f"makes {1 + work / off['seconds']:.2f}")


if __name__ == "__main__":
    main()
