"""The two check problems of the tests and the benchmark (issue 10: one with its optimum inside
the bounds, one with an active constraint).

``absorber``: a clutch-like clearance spring (K = 1, alpha = 0.5, b = 0.05, zeta 0.025 of the
primary) carrying a tuned absorber of a tenth of its inertia; the absorber's spring and
damper are chosen to minimise the highest max |delta| of the primary over 0.5-1.6 rad/s. Den
Hartog's problem with a nonlinear primary: two resonance peaks, and the optimum equalises them
inside the bounds (neither the torque nor the displacement of an sdof clearance model has an
interior optimum in (b, alpha): torque peaks fall as b grows and alpha falls, displacement
peaks the other way, so those optima sit on bounds or constraints).

``travel``: Case 2 (inferred parameters) with b and alpha chosen to minimise the highest
transmitted spring torque K f_s (torque_p2p) over Omega 0.2-1.6, subject to a travel limit:
the relative displacement's peak-to-peak over the band at most 1.45 rad (its linear value,
alpha = 1, is 1.2). The softer and wider the first stage the lower the torque peak and the
larger the travel: the optimum lies on the travel constraint.
"""

from __future__ import annotations

from formulation import cases
from formulation.chain import ClearanceSpring, Damper, Spring, Torque, TorsionalChain
from formulation.clearance import Clearance
from formulation.excitation import Excitation
from formulation.residual import HBSettings

from .problem import DesignProblem, Variable, parse_constraint


def absorber_model(k: float = 0.08, c: float = 0.03) -> TorsionalChain:
    """Primary (inertia 1) on a clearance spring to the ground, absorber (0.1) on a spring k
    and a damper c to the primary, torque 0.02 sin(w t) on the primary."""
    return TorsionalChain(
        inertias=(1.0, 0.1), inertia_names=("primary", "absorber"),
        connections=(ClearanceSpring(0, None, 1.0, Clearance.symmetric(0.5, 0.05), name="main"),
                     Damper(0, None, 0.05, name="main_damping"),
                     Spring(1, 0, k, name="tuning"), Damper(1, 0, c, name="tuning_damping")),
        torques=(Torque(0, Excitation.single(0.0, 0.02), name="load"),))


def absorber(settings: HBSettings = HBSettings(6, 130)) -> DesignProblem:
    return DesignProblem(absorber_model(), [Variable("tuning.k", 0.04, 0.14),
                                            Variable("tuning_damping.c", 0.005, 0.06)],
                         "max_abs", (0.5, 1.6), settings=settings)


def travel(settings: HBSettings = HBSettings(6, 130)) -> DesignProblem:
    return DesignProblem(cases.case2(), [Variable("b", 0.05, 0.5), Variable("alpha", 0.05, 1.0)],
                         "torque_p2p", (0.2, 1.6), [parse_constraint("p2p@0.2:1.6<=1.45")],
                         settings=settings)


PROBLEMS = {"absorber": absorber, "travel": travel}
