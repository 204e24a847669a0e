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

Choices, and what measured them (``benchmarks/bench_optimise.py``; the numbers are in its
output and in the report of issue 10):

- An outer loop of small NLPs over the tracked set, not one NLP whose Callback computes a full
  response at every evaluation: a full response costs one to a few seconds, a tracked
  evaluation (a few Newton steps per peak from a first-order prediction) a few hundredths,
  and IPOPT evaluates the rows 10-40 times per round; the set of peaks changes a few times
  along the path, which one full response per round detects. A full response after every 3
  NLP iterations instead of at the NLP's convergence (``refresh_every=3``) took more rounds
  and more responses on both check problems and did not confirm within 8 rounds.
- IPOPT (limited-memory Hessian) is the default; sqpmethod (qrqp, limited-memory BFGS) reached
  the same optima with a similar number of responses.
- A 3 x 3 start grid (corners and centre) by default; a 2 x 2 grid found the same optima of
  both check problems with fewer responses, at the risk of missing an interior basin.
"""

from .optimise import OptimiseOptions, optimise
from .problem import (Constraint, DesignProblem, LoadCase, Variable, parse_constraint,
                      parse_load_case, parse_variable)
from .result import INFEASIBLE, NOT_CONFIRMED, OPTIMAL, OptimisationResult, save_result

__all__ = ["optimise", "OptimiseOptions", "DesignProblem", "Variable", "LoadCase",
           "Constraint", "parse_constraint", "parse_variable", "parse_load_case",
           "OptimisationResult", "save_result", "OPTIMAL", "NOT_CONFIRMED", "INFEASIBLE"]
