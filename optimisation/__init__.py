"""Optimisation of model parameters (clutch b, alpha, ...) against resonance peaks.

    minimise over mu in [lower, upper]   max over load cases, over every periodic solution in
                                         the band (stable or not, period-q branches included),
                                         of the objective measure J
    subject to                           measure constraints at a frequency or over a band,
                                         the mean point of a load case inside a stage

The highest peak is not a smooth function of the design (peaks swap, appear and vanish), so
the problem is solved in its epigraph form, min t subject to J_k(mu) <= t for every peak k,
on an active set of peaks that full frequency responses keep up to date:

- :mod:`~optimisation.problem`: the problem (variables, load cases, constraints), validated at
  the door, and the affine map from the design to every load case's parameter vector;
- :mod:`~optimisation.tracks`: one peak (or band edge, or point at a frequency, or the statics)
  followed from design to design by Newton on its defining system, warm-started by the
  first-order prediction, with its exact gradient from the adjoint (dJ*/dmu = L_p dp/dmu,
  :mod:`clearance_hbm.peaks`) -- no finite differences;
- :mod:`~optimisation.scan`: a full response at one design and every peak, band edge,
  shoulder and constraint point on it;
- :mod:`~optimisation.epigraph`: the epigraph NLP over the tracked items as one
  :class:`casadi.Callback` (with a Callback Jacobian from the sensitivities), solved by
  CasADi's nlpsol (IPOPT or sqpmethod);
- :mod:`~optimisation.optimise`: the driver (coarse start grid; trust-region rounds of NLP then
  full response at its design until the full response confirms the NLP's level);
- :mod:`~optimisation.result`, :mod:`~optimisation.plots`: the result, its files and plots;
- :mod:`~optimisation.brute_force`: the independent check (grids of full responses);
- :mod:`~optimisation.examples`: the two check problems of the tests and the benchmark.

Choices, and what measured them (``benchmarks/bench_optimise.py``, H = 6, the two check
problems of :mod:`~optimisation.examples`, CPU seconds on a shared two-core machine, one run):

- An outer loop of small NLPs over the tracked set, not one NLP whose Callback computes a full
  response at every evaluation: a full response costs 0.5-2 s, a tracked evaluation (a few
  Newton steps per peak from a first-order prediction) a few hundredths, and IPOPT evaluates
  the rows 10-40 times per round; the set of peaks changes a few times along the path, which
  one full response per round detects. A full response every 3 NLP iterations instead of at
  the NLP's convergence (``refresh_every=3``) did not confirm its optimum within 8 rounds on
  either problem (18 responses each, against 14 and 12).
- IPOPT (limited-memory Hessian) is the default: IPOPT 8.2 s / 14 responses (absorber) and
  7.0 s / 12 (travel); sqpmethod (qrqp, limited-memory BFGS) reached the same optima with
  9.8 s / 17 and 10.9 s / 15.
- A 3 x 3 start grid (corners and centre) by default, its responses without stability: a
  2 x 2 grid did not confirm the absorber's optimum (0.10902 against 0.10719) and saved
  little; with the grid's responses computed with stability and branch switching (an
  earlier run of the benchmark) the whole optimisation took 13.2 s and 16.9 s instead of 8.2
  s and 7.0 s, for nothing the ranking of start designs needed.
- Against the 21 x 21 brute-force grid (:mod:`~optimisation.brute_force`), in CPU time: 46x
  and 125x faster (410 s and 977 s of grid in a second run, on a machine shared with two
  other jobs: 44x and 109x), 35x and 60x (34x and 52x) against its responses with the
  objective at their points only, 26x and 44x (26x and 40x) against its frequency responses
  alone; both optima better than the grid's best feasible design (0.107185 against
  0.111743; 1.068946 against 1.069209), in both runs.
"""

from .optimise import OptimiseOptions, optimise
from .problem import (Constraint, DesignProblem, LoadCase, Variable, parse_constraint,
                      parse_load_case, parse_variable)
from .result import INFEASIBLE, NOT_CONFIRMED, OPTIMAL, OptimisationResult, save_result

__all__ = ["optimise", "OptimiseOptions", "DesignProblem", "Variable", "LoadCase",
           "Constraint", "parse_constraint", "parse_variable", "parse_load_case",
           "OptimisationResult", "save_result", "OPTIMAL", "NOT_CONFIRMED", "INFEASIBLE"]
