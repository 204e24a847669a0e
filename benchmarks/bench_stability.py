"""Stability benchmark (issue 12): the frequency response with stability against a checkout of
the previous main, the stability's overhead, and the Hill exponent-selection changes along the
10-inertia chain.

Every curve runs in a fresh process (its Functions built by a short curve first, outside the
timing, and one at the high end where the first needed no Hill); this tree and the baseline
alternate, REPEAT times each, and the ratios are of the minimum and of the median seconds
measured in this one run (machine-dependent: compare the ratios). Printed per run: seconds,
points, R-and-Jacobian evaluations and those of R alone (chord steps) per point, Hill
eigenproblems and orbit monodromies per point, special points, and the worst Liouville
mismatch |log|prod mu| + tr(M^-1 C) T| of each method's results along the curve.

  0. per-point stability verdicts (where | |mu| - 1 | > 0.02) and special points of this tree
     against the baseline on Case 2 (Omega 0.2-1.6), Fig. 14 (0.2-1.5) and Fig. 12 (1.0-1.9),
     default frf, H 12 / N 256 and H 24 / N 512;
  1. Fig. 14 case, Omega 0.2-1.5, default frf (stability, switching), H 12 / N 256 and
     H 24 / N 512: this tree against the baseline, the special points compared (1e-6 in Omega);
  2. stability overhead on this tree: ``--no-branch-switching`` (stability on) against
     ``--no-stability`` on the Fig. 14 case and the 10-inertia chain (dampers c = 0.1,
     Omega 0.2-1.0);
  3. the 10-inertia chain, Omega 0.2-1.0, default frf: this tree against the baseline
     (CHAIN_REPEAT times; the baseline takes minutes), and the number of sign changes of a
     multiplier test without a critical multiplier (the exponent selection changing) on the
     chain with Hill at every point, with the orbit monodromy, and with the default screen.

Run: python benchmarks/bench_stability.py --baseline /work/baseline [--repeat 3]
     [--chain-repeat 1] [--skip-chain] [--skip-verdicts] [--skip-selection]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics

import numpy as np

from checkout import HERE, run_in

RUN = r"""
import json, sys, time
sys.path.insert(0, "benchmarks")
from formulation import cases, fourier
from formulation.residual import HBSettings
import clearance_hbm.frf as frf
from bench_foundation import ten_dof_chain
case, lo, hi, H, N, opts = sys.argv[1], *map(float, sys.argv[2:4]), *map(int, sys.argv[4:6]), \
    json.loads(sys.argv[6])
counts = {"hill": 0, "orbit": 0, "tracked": 0}
worst = dict.fromkeys(counts, 0.0)  # largest Liouville mismatch of each method's results
def counted(name, f):
    def g(*a, **k):
        counts[name] += 1
        out = f(*a, **k)
        e = getattr(out, "liouville_error", None)
        if e is not None and e == e:
            worst[name] = max(worst[name], float(e))
        return out
    return g
for name, attr in (("hill", "floquet"), ("orbit", "orbit_monodromy"), ("tracked", "track")):
    if hasattr(frf, attr):  # the baseline has Hill only
        setattr(frf, attr, counted(name, getattr(frf, attr)))
if hasattr(frf, "OrbitMonodromy"):  # a curve's orbits, by the per-model form
    frf.OrbitMonodromy.__call__ = counted("orbit", frf.OrbitMonodromy.__call__)
import continuation.pseudo_arclength as pa
engine = getattr(pa, "PseudoArclength", None)
residuals = [0]  # R alone, by the chord steps (a tree with them)
if hasattr(engine, "_residual"):
    alone = engine._residual
    def counted_residual(self, z):
        residuals[0] += 1
        return alone(self, z)
    engine._residual = counted_residual
fields = frf.FRFOptions.__dataclass_fields__  # the baseline has fewer options
options = frf.FRFOptions(**{k: v for k, v in opts.items() if k in fields})
model = ten_dof_chain(0.1) if case == "chain" else cases.get_case(case)
w = model.reference_frequency()
settings = HBSettings(H, N)
# builds; an orbit without contacts (the chain at its low end) needs no Hill, so where the low
# end ran none, Hill's Functions are built at the high end
frf.frequency_response(model, lo * w, (lo + 0.02) * w, settings, options)
if options.stability and not counts["hill"]:
    frf.frequency_response(model, (hi - 0.02) * w, hi * w, settings, options)
counts.update(hill=0, orbit=0, tracked=0)
residuals[0] = 0
worst.update(hill=0.0, orbit=0.0, tracked=0.0)
t = time.perf_counter()
r = frf.frequency_response(model, lo * w, hi * w, settings, options)
t = time.perf_counter() - t
points = sum(len(b) for b in r.branches)
hill_all = counts["hill"]
out = {"seconds": t, "points": points, "branches": [len(b) for b in r.branches],
       "evaluations": sum(b.evaluations for b in r.branches) - hill_all,
       "residuals": residuals[0],
       "hill": hill_all, "orbit": counts["orbit"], "tracked": counts["tracked"],
       "unconfirmed": sum(b.unconfirmed for b in r.branches), "liouville": worst,
       "special": [(s.kind, s.branch, s.omega / w) for s in r.special_points]}
if opts.get("per_point"):
    def amplitudes(c):  # per harmonic, unchanged by a shift in time (a switched branch's
        # copy half a period on is the same orbit)
        return [float(x) for x in fourier.amplitudes(c).ravel()] + [float(x) for x in c[:, 0]]
    out["per_point"] = [[(p.omega / w, float(abs(p.multipliers).max()), bool(p.stable),
                          amplitudes(p.coefficients)) for p in b.points] for b in r.branches]
print(json.dumps(out))
"""


def run(root: str, case: str, lo: float, hi: float, H: int, N: int, **opts) -> dict:
    return run_in(root, RUN, case, lo, hi, H, N, json.dumps(opts))


def describe(d: dict) -> str:
    n = d["points"]
    return (f"{d['seconds']:.2f} s, {n} points {d['branches']}, per point "
            f"{d['evaluations'] / n:.2f} R+J evaluations, {d.get('residuals', 0) / n:.2f} of R "
            f"alone, {d['hill'] / n:.2f} Hill "
            f"eigenproblems, {d.get('tracked', 0) / n:.2f} followed Hill sets, "
            f"{d['orbit'] / n:.2f} orbit monodromies; {d['unconfirmed']} exponent-selection "
            f"changes" + "".join(f"; worst Liouville mismatch of {label} {d['liouville'][k]:.1e}"
                                 for k, label in (("hill", "Hill"), ("orbit", "the orbit"),
                                                  ("tracked", "the followed sets"))
                                 if d.get("liouville") and d[k]))


def alternate(label: str, runs: dict[str, tuple], repeat: int) -> dict[str, list[dict]]:
    """Each entry of ``runs`` (name -> run() arguments) ``repeat`` times, alternately; prints
    every run and the min / median seconds."""
    got: dict[str, list[dict]] = {k: [] for k in runs}
    for _ in range(repeat):
        for k, (root, *args) in runs.items():
            args, opts = args[:-1], args[-1]
            d = run(root, *args, **opts)
            got[k].append(d)
            print(f"  {label} {k}: {describe(d)}", flush=True)
    for k, ds in got.items():
        s = [d["seconds"] for d in ds]
        print(f"  {label} {k}: min {min(s):.3f} s, median {statistics.median(s):.3f} s")
    return got


def ratio(label: str, a: list[dict], b: list[dict]) -> None:
    sa, sb = [d["seconds"] for d in a], [d["seconds"] for d in b]
    print(f"  {label}: ratio of min {min(sa) / min(sb):.2f}, of median "
          f"{statistics.median(sa) / statistics.median(sb):.2f}")


def same_special(a: dict, b: dict) -> str:
    sa, sb = a["special"], b["special"]
    if [s[:2] for s in sa] != [s[:2] for s in sb]:
        return f"special points differ: {len(sa)} against {len(sb)}"
    d = max((abs(x[2] - y[2]) for x, y in zip(sa, sb)), default=0.0)
    return f"{len(sa)} special points of the same kinds, largest Omega difference {d:.2g}"


def matched(x: list, y: list) -> tuple[int, int, float, float]:
    """Verdicts of branch ``y`` (this tree) against branch ``x`` (the baseline) where their
    points differ (a special point located a little differently starts a switched branch a
    little differently): every point of y is put on the nearest segment of x in (Omega,
    harmonic amplitudes / their largest), and counted where both ends of that segment have the
    same verdict and | |mu| - 1 | > 0.02. Returns (counted, differing, largest distance to x,
    largest |max|mu| - interpolated|)."""
    X = np.array([[p[0]] + list(p[3]) for p in x])
    Y = np.array([[p[0]] + list(p[3]) for p in y])
    scale = np.r_[1.0, np.full(X.shape[1] - 1, max(float(np.abs(X[:, 1:]).max()), 1e-300))]
    X, Y = X / scale, Y / scale
    counted = differ = 0
    far = dmu = 0.0
    for q, py in zip(Y, y):
        d = X[1:] - X[:-1]
        t = np.clip(np.einsum("ij,ij->i", q - X[:-1], d) / np.maximum(
            np.einsum("ij,ij->i", d, d), 1e-300), 0.0, 1.0)
        e = np.linalg.norm(X[:-1] + t[:, None] * d - q, axis=1)
        j = int(np.argmin(e))
        far = max(far, float(e[j]))
        a, b = x[j], x[j + 1]
        if a[2] == b[2] and min(abs(a[1] - 1.0), abs(b[1] - 1.0)) > 0.02:
            counted += 1
            differ += py[2] != a[2]
            dmu = max(dmu, abs(py[1] - (a[1] + t[j] * (b[1] - a[1]))))
    return counted, differ, far, dmu


def verdicts(base: str, H: int) -> None:
    """Per-point stability verdicts of this tree against the baseline's (its Hill at every
    point) on Case 2, Fig. 14 and Fig. 12, counted where the baseline's | |mu| - 1 | > 0.02.
    Branches with the same points are compared point by point (the stability does not steer
    the path); a branch whose points differ is matched onto the baseline's (:func:`matched`)."""
    for case, lo, hi in (("case2", 0.2, 1.6), ("fig14", 0.2, 1.5), ("fig12", 1.0, 1.9)):
        a = run(base, case, lo, hi, H, 256 * H // 12, per_point=True)
        b = run(HERE, case, lo, hi, H, 256 * H // 12, per_point=True)
        counted = differ = 0
        dmu = far = 0.0
        same_branches = moved = 0
        for x, y in zip(a["per_point"], b["per_point"]):
            if len(x) == len(y) and all(abs(p[0] - q[0]) <= 1e-9 for p, q in zip(x, y)):
                same_branches += 1
                for p, q in zip(x, y):
                    dmu = max(dmu, abs(p[1] - q[1]))
                    if abs(p[1] - 1.0) > 0.02:
                        counted += 1
                        differ += p[2] != q[2]
            else:
                moved += 1
                c, dd, f, m = matched(x, y)
                counted, differ, far, dmu = counted + c, differ + dd, max(far, f), max(dmu, m)
        print(f"  H {H} {case}: {len(b['per_point'])} branches ({len(a['per_point'])} in the "
              f"baseline), {same_branches} with the same points, {moved} matched (largest "
              f"distance {far:.2g}); {same_special(a, b)}; verdict differs at {differ} of "
              f"{counted} counted points; largest max|mu| difference {dmu:.2g}; "
              f"{a['seconds']:.2f} s against {b['seconds']:.2f} s", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="checkout of the previous main")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--chain-repeat", type=int, default=1)
    ap.add_argument("--skip-chain", action="store_true")
    ap.add_argument("--skip-verdicts", action="store_true", help="leave out section 0")
    ap.add_argument("--skip-selection", action="store_true",
                    help="leave out the selection-change counts of section 3 (Hill at every "
                         "point of the chain takes minutes)")
    args = ap.parse_args()
    base = os.path.abspath(args.baseline)

    if not args.skip_verdicts:
        print("0. per-point verdicts and special points against the baseline")
        for H in (12, 24):
            verdicts(base, H)

    print("1. Fig. 14 case, Omega 0.2-1.5, default frf: this tree against the baseline")
    for H, N in ((12, 256), (24, 512)):
        got = alternate(f"H {H}", {"this tree": (HERE, "fig14", 0.2, 1.5, H, N, {}),
                                   "baseline": (base, "fig14", 0.2, 1.5, H, N, {})},
                        args.repeat)
        ratio(f"H {H} baseline / this tree", got["baseline"], got["this tree"])
        print(f"  H {H}: {same_special(got['baseline'][0], got['this tree'][0])}")

    print("2. stability overhead (this tree): no switching, stability on / off")
    cases_ = [("fig14", 0.2, 1.5)] + ([] if args.skip_chain else [("chain", 0.2, 1.0)])
    for case, lo, hi in cases_:
        got = alternate(case, {
            "stability": (HERE, case, lo, hi, 12, 256, {"branch_switching": False}),
            "no stability": (HERE, case, lo, hi, 12, 256, {"branch_switching": False,
                                                          "stability": False})}, args.repeat)
        ratio(f"{case} stability / no stability", got["stability"], got["no stability"])

    if args.skip_chain:
        return
    print("3. 10-inertia chain (c = 0.1), Omega 0.2-1.0, default frf")
    got = alternate("chain", {"this tree": (HERE, "chain", 0.2, 1.0, 12, 256, {}),
                              "baseline": (base, "chain", 0.2, 1.0, 12, 256, {})},
                    args.chain_repeat)
    ratio("chain baseline / this tree", got["baseline"], got["this tree"])
    print(f"  chain: {same_special(got['baseline'][0], got['this tree'][0])}")
    if args.skip_selection:
        return
    for label, opts in (("Hill at every point", {"stability_screen": False}),
                        ("orbit monodromy", {"stability_method": "monodromy"}),
                        ("default (screened Hill)", {})):
        d = run(HERE, "chain", 0.2, 1.0, 12, 256, **opts)
        print(f"  chain, {label}: {d['unconfirmed']} exponent-selection changes "
              f"(sign changes without a critical multiplier); {describe(d)}")


if __name__ == "__main__":
    main()
