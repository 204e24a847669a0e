"""Optimisation benchmark: ``optimise`` against the 21 x 21 brute-force grid it must beat, on
the two check problems of :mod:`optimisation.examples` (``absorber``: optimum inside the
bounds; ``travel``: optimum on an active constraint).

Prints, all measured in this one run (machine-dependent; compare ratios, not seconds):
  1. per problem and per optimiser variant (IPOPT and sqpmethod; a full response at the NLP's
     convergence or after every 3 NLP iterations; start grids of 3 x 3 and 2 x 2): the
     optimum, its objective, the full responses computed, the NLP iterations, the wall time;
  2. the brute-force grid (:mod:`optimisation.brute_force`: full responses at every design,
     peaks located on them, constraints evaluated independently of the optimiser): its best
     feasible design and objective, its wall time and the part of it spent in the frequency
     responses alone;
  3. the ratios grid time / optimise time in CPU seconds (the machine is shared: wall time
     follows the other users' load), against the whole brute force, against a grid of
     responses with the objective at their points only (no peaks located: the least a grid
     needs to have an objective) and against the responses alone (the strictest), and
     whether each optimum is no worse than the grid's best feasible design (the issue's
     target: >= 20 times faster, equal or better optimum).

Run: python benchmarks/bench_optimise.py [--problem absorber|travel] [--grid N]
     [--harmonics H] [--variants all|default] [--json FILE]
The full run (both problems, every variant, 21 x 21) took 25 minutes on a shared two-core
machine (up to an hour under load), nearly all of it in the brute-force grids.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from formulation.residual import HBSettings  # noqa: E402
from optimisation import OptimiseOptions, optimise  # noqa: E402
from optimisation import brute_force  # noqa: E402
from optimisation.examples import PROBLEMS  # noqa: E402

VARIANTS = {
    "ipopt": OptimiseOptions(solver="ipopt"),
    "sqpmethod": OptimiseOptions(solver="sqpmethod"),
    "ipopt, refresh every 3": OptimiseOptions(solver="ipopt", refresh_every=3),
    "ipopt, 2 x 2 start grid": OptimiseOptions(solver="ipopt", grid=2),
}


def run_problem(name: str, n: int, harmonics: int, variants: list[str]) -> dict:
    settings = HBSettings(harmonics, 10 * (2 * harmonics + 1))
    problem = PROBLEMS[name](settings)
    out: dict = {"problem": name, "harmonics": harmonics, "grid": n, "variants": {}}
    print(f"== {name}: {', '.join(problem.names)}, objective {problem.objective}, "
          f"H = {harmonics}", flush=True)
    for v in variants:
        clock, cpu = time.perf_counter(), time.process_time()
        r = optimise(problem, VARIANTS[v])
        seconds, cpu = time.perf_counter() - clock, time.process_time() - cpu
        out["variants"][v] = {"status": r.status, "parameters": r.parameters,
                              "objective": r.objective, "responses": r.responses_computed,
                              "iterations": r.iterations, "rounds": r.rounds,
                              "seconds": seconds, "cpu": cpu,
                              "constraints": [(c["value"], c["active"])
                                              for c in r.constraints()]}
        params = ", ".join(f"{k} {x:.6g}" for k, x in r.parameters.items())
        print(f"  optimise [{v}]: {r.status}, {params}, objective {r.objective:.8g}, "
              f"{r.responses_computed} responses, {r.iterations} NLP iterations in "
              f"{r.rounds} rounds, {seconds:.1f} s ({cpu:.1f} s CPU)", flush=True)
    timing: dict = {}
    clock, cpu = time.perf_counter(), time.process_time()

    def progress(k: int, row) -> None:
        if k % 21 == 0:
            print(f"    grid {k}/{n ** len(problem.variables)} "
                  f"({time.perf_counter() - clock:.0f} s)", flush=True)

    rows = brute_force.grid(problem, n, progress, timing)
    grid_seconds, grid_cpu = time.perf_counter() - clock, time.process_time() - cpu
    fraction = grid_cpu / grid_seconds  # the grid's CPU share: its parts in CPU seconds
    sampled_grid = fraction * (timing["responses"] + timing["sampled"])
    best = brute_force.best_feasible(rows)
    out["brute_force"] = {"seconds": grid_seconds, "cpu": grid_cpu,
                          "response_seconds": timing["responses"],
                          "sampled_seconds": timing["sampled"],
                          "peaks_seconds": timing["peaks"],
                          "responses": timing["count"],
                          "best": None if best is None else
                          {"parameters": problem.parameters(best.mu),
                           "objective": best.objective},
                          "feasible": sum(r.feasible for r in rows),
                          "incomplete": sum(not r.complete for r in rows)}
    shown = "none feasible" if best is None else (
        ", ".join(f"{k} {x:.6g}" for k, x in problem.parameters(best.mu).items())
        + f", objective {best.objective:.8g}")
    print(f"  brute force {n} x {n}: {grid_seconds:.1f} s, {grid_cpu:.1f} s CPU (wall: "
          f"{timing['responses']:.1f} s in {timing['count']} frequency responses, "
          f"{timing['sampled']:.1f} s in the objective at their points, {timing['peaks']:.1f} "
          f"s locating peaks), {out['brute_force']['feasible']} feasible, best: {shown}",
          flush=True)
    for v, res in out["variants"].items():
        ratio = grid_cpu / res["cpu"]
        sampled = sampled_grid / res["cpu"]
        strict = fraction * timing["responses"] / res["cpu"]
        ok = best is None or res["objective"] <= best.objective * (1 + 1e-9)
        res.update(speedup=ratio, speedup_vs_sampled_grid=sampled,
                   speedup_vs_responses=strict, no_worse=ok,
                   margin=None if best is None else best.objective - res["objective"])
        print(f"  [{v}] speed-up in CPU time {ratio:.1f}x against the brute force, "
              f"{sampled:.1f}x against a grid of responses with the objective at their "
              f"points only, {strict:.1f}x against the responses alone; optimum "
              f"{'no worse than' if ok else 'WORSE than'} the grid's best"
              + ("" if best is None else f" by {best.objective - res['objective']:+.3g}"),
              flush=True)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--problem", choices=sorted(PROBLEMS), action="append")
    p.add_argument("--grid", type=int, default=21)
    p.add_argument("--harmonics", type=int, default=6)
    p.add_argument("--variants", choices=("all", "default"), default="all")
    p.add_argument("--json", default=None, help="write the numbers to this file")
    args = p.parse_args(argv)
    warnings.filterwarnings("ignore", message=".*recommended.*")
    variants = list(VARIANTS) if args.variants == "all" else ["ipopt"]
    results = [run_problem(name, args.grid, args.harmonics, variants)
               for name in (args.problem or sorted(PROBLEMS))]
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1, default=lambda x: None if isinstance(x, float)
                      and not math.isfinite(x) else x)
    return 0


if __name__ == "__main__":
    sys.exit(main())
