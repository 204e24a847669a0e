"""What a continuation run is given and what it gives back: the problem, its options, the
points, the events looked for along the way, and the result.

Generic: a problem is a residual R(y) = 0 in n + 1 unknowns y (n equations), given as a callable
y -> (R, dR/dy) with the exact augmented Jacobian (for the harmonic balance, CasADi's); nothing
here knows what the unknowns mean. The continued parameter is the coordinate ``parameter`` of y
(a lens into y, the last one by default): the path is followed until it leaves its bounds (or the
bounds on any other coordinate), and its tangent's component along it is the fold test.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from formulation.errors import InputError, check_int, check_positive

Evaluate = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

# result statuses: a bound reached is success, as is a stop asked for by the caller
REACHED_BOUND = "reached_bound"
STOPPED = "stopped"
MIN_STEP = "min_step"
MAX_POINTS = "max_points"
BAD_START = "bad_start"
SUCCESS = (REACHED_BOUND, STOPPED)


@dataclass(frozen=True)
class ContinuationOptions:
    """Step sizes are in the scaled arc length (every coordinate divided by its scale).

    tol : max |R| (as returned by the evaluator, which should scale it) of a recorded point.
    max_angle : largest accepted turn of the tangent between two points (rad).
    max_displacement : largest accepted corrector move, relative to the step.
    target_chord_steps : ``target_corrections`` for a corrector of chord steps (a problem with
        ``residual``; up to 2 max_corrections of them): they contract linearly, each about
        ten times at the steps that Newton's three iterations give on Fig. 14's curve, so
        eight of them give about as many points (249 against 254; the 10-inertia chain's
        1048 against 1067, measured).
    corner_step : steps this short are accepted whatever the tangent's turn. The AFT residual
        of an exact clearance is only piecewise smooth (a kink wherever a time sample crosses a
        transition), so its solution path has corners where the tangent jumps however short the
        step; without this the step would shrink to nothing there.
    """

    step: float = 0.01
    min_step: float = 1e-7
    max_step: float = 0.1
    tol: float = 1e-10
    max_corrections: int = 8
    target_corrections: int = 3
    target_chord_steps: int = 8
    max_angle: float = 0.25
    max_displacement: float = 0.5
    corner_step: float = 1e-5
    growth: float = 2.0
    max_points: int = 5000

    def __post_init__(self) -> None:
        for name in ("step", "min_step", "max_step", "tol", "max_angle", "max_displacement",
                     "corner_step"):
            check_positive(name, getattr(self, name))
        check_int("max_corrections", self.max_corrections, 1)
        check_int("target_corrections", self.target_corrections, 1)
        check_int("target_chord_steps", self.target_chord_steps, 1)
        check_int("max_points", self.max_points, 2)
        if not self.min_step <= self.step <= self.max_step:
            raise InputError(f"need min_step <= step <= max_step (got {self.min_step:g}, "
                             f"{self.step:g}, {self.max_step:g})")
        if self.growth <= 1.0:
            raise InputError(f"growth must be > 1 (got {self.growth:g})")


@dataclass(frozen=True)
class ContinuationProblem:
    """R(y) = 0 in n + 1 unknowns.

    evaluate : y -> (R (n,), dR/dy (n, n+1)), the residual scaled as ``tol`` expects.
    scale : (n+1,) positive sizes of the coordinates; the arc length is measured in y / scale.
    parameter : index of the continued parameter in y (negative counts from the end).
    bounds : {index: (lo, hi)}: the path ends where a coordinate leaves its interval (the last
        point is corrected onto the bound); the parameter's own bounds are among them.
    names : {index: name} for messages ("reached w = 1.5").
    residual : optional y -> R alone, where it costs much less than ``evaluate``: the corrector
        then takes chord steps on the previous point's Jacobian
        (:func:`continuation.newton.chord_newton`) and evaluates the Jacobian only where it
        needs it.
    """

    evaluate: Evaluate
    scale: np.ndarray
    parameter: int = -1
    bounds: Mapping[int, tuple[float, float]] = field(default_factory=dict)
    names: Mapping[int, str] = field(default_factory=dict)
    residual: Callable[[np.ndarray], np.ndarray] | None = None

    def __post_init__(self) -> None:
        scale = np.asarray(self.scale, dtype=float).ravel()
        if scale.size < 2 or np.any(~np.isfinite(scale)) or np.any(scale <= 0):
            raise InputError("continuation scales must be finite and > 0 (one per unknown)")
        object.__setattr__(self, "scale", scale)
        n = scale.size
        object.__setattr__(self, "names", {j % n: s for j, s in dict(self.names).items()})
        norm: dict[int, tuple[float, float]] = {}
        for j, (lo, hi) in dict(self.bounds).items():
            if not -n <= j < n:
                raise InputError(f"bound on coordinate {j} of {n}")
            if not (lo < hi):
                raise InputError(f"need lower < upper bound for {self.name(j)} (got {lo:g}, "
                                 f"{hi:g})")
            norm[j % n] = (float(lo), float(hi))
        object.__setattr__(self, "bounds", norm)
        if not -n <= self.parameter < n:
            raise InputError(f"parameter index {self.parameter} outside the {n} unknowns")
        object.__setattr__(self, "parameter", self.parameter % n)

    @property
    def size(self) -> int:
        return self.scale.size

    def name(self, j: int) -> str:
        return self.names.get(j % self.size, f"y[{j % self.size}]")


@dataclass
class ContinuationPoint:
    """A converged point y, its unit tangent in scaled variables, and how it was got.

    ``data`` holds what the run's monitor computed there (for example Floquet multipliers), or
    None if it was not asked for.
    """

    y: np.ndarray
    tangent: np.ndarray
    corrections: int
    residual: float
    arclength: float
    jacobian: np.ndarray | None = None  # dR/dy (unscaled y) at the point
    data: Any = None


class LocatorFailed(Exception):
    """Raised by a locator's test (:class:`Event`) at a trial point where it cannot stand in
    for the event's own test: the event is then located again with that test."""


class NotACrossing(Exception):
    """Raised by a locator (:class:`Event`) when an independent method shows that the sign
    change between the two points is not a zero of the test (for Floquet multipliers, a change
    of the selection of exponents): the event is not located and counts as unconfirmed."""


#: given the two points around a sign change (their data the exact monitor's), a cheaper test
#: with the same zero between them and its values there, or None (use the event's test)
Locator = Callable[[ContinuationPoint, ContinuationPoint],
                   tuple[Callable[[ContinuationPoint], float], float, float] | None]


@dataclass(frozen=True)
class Event:
    """A special point lies where ``test`` (continuous along the branch) changes sign between
    two consecutive points; it is then located along the branch (Brent's method).

    uses_data : the test reads the monitor's ``point.data`` (computed for every trial point).
    confirm : at the located point, returns a detail string to keep it, or None to drop it
        (a sign change that is not the bifurcation, e.g. a selection change of Floquet
        exponents); ``count`` says whether such a drop is counted as unconfirmed.
    locator : optional (:data:`Locator`): a test for the trial points that has the same zero as
        ``test`` between the two points but needs no monitor there (for a product of Floquet
        multipliers, the one multiplier that crosses, followed from a bracketing point); the
        located point still gets the monitor's data, which ``confirm`` reads. Where it raises
        :class:`LocatorFailed` the event is located with ``test`` instead; where the locator
        raises :class:`NotACrossing` the sign change is not located (it counts as unconfirmed,
        as one that ``confirm`` rejects).
    """

    name: str
    test: Callable[[ContinuationPoint], float]
    uses_data: bool = True
    confirm: Callable[[ContinuationPoint], tuple[str | None, bool]] | None = None
    locator: Locator | None = None


@dataclass
class LocatedEvent:
    """A special point of a branch: ``index`` is the branch point after which it lies."""

    name: str
    index: int
    point: ContinuationPoint
    located: bool
    detail: str = ""


@dataclass(frozen=True)
class Stop:
    """Returned by a run's stop condition: end the branch here, dropping the last point if
    ``drop`` (it is already beyond where the branch ends)."""

    message: str
    drop: bool = False


@dataclass
class ContinuationResult:
    """One followed branch: its points, located events, and why it ended.

    status is one of REACHED_BOUND, STOPPED (the caller's stop condition), MIN_STEP,
    MAX_POINTS, BAD_START; ``success`` for the first two. A failure is a result to read, not
    an exception.
    """

    points: list[ContinuationPoint] = field(default_factory=list)
    events: list[LocatedEvent] = field(default_factory=list)
    status: str = ""
    message: str = ""
    evaluations: int = 0  # of R with its Jacobian
    residual_evaluations: int = 0  # of R alone (chord steps)
    unconfirmed: dict[str, int] = field(default_factory=dict)
    bound: tuple[int, float] | None = None  # (coordinate, value) of the bound reached

    @property
    def success(self) -> bool:
        return self.status in SUCCESS
