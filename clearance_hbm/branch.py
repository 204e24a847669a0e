"""Branch results: the points of one continued solution branch, their stability, and the special
points found on it; a frequency response is a list of such branches.

Data only: the continuation (:mod:`clearance_hbm.frf`) fills these, :mod:`clearance_hbm.results_io`
saves and loads them, :mod:`clearance_hbm.plots` draws them. The summary numbers of a point are
computed from its coefficients through :class:`formulation.solution.HBMSolution`, so they are the
same as for a single-frequency solve.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from formulation.equations import Model
from formulation.residual import HBSettings
from formulation.solution import HBMSolution

#: kinds of special points
FOLD = "fold"                      # turning point in w (a real multiplier through +1)
PERIOD_DOUBLING = "period_doubling"  # a real multiplier through -1
NEIMARK_SACKER = "neimark_sacker"    # a complex pair through the unit circle
SPECIAL_KINDS = (FOLD, PERIOD_DOUBLING, NEIMARK_SACKER)


@dataclass
class BranchPoint:
    """One converged point: excitation frequency ``omega`` (rad/s), coefficients (ndof, 2H+1) of
    the base frequency omega/q, Floquet multipliers (complex, 2 ndof; None if stability was not
    computed) and the corrector's facts."""

    omega: float
    coefficients: np.ndarray
    multipliers: np.ndarray | None = None
    stable: bool | None = None
    iterations: int = 0
    residual: float = 0.0
    parameter: float | None = None  # the continued model parameter of a parameter curve


@dataclass
class SpecialPoint:
    """A located bifurcation: its kind (one of :data:`SPECIAL_KINDS`), where it is, and the
    branch it lies on; ``index`` is the branch point after which it lies."""

    kind: str
    omega: float
    branch: int
    index: int
    coefficients: np.ndarray
    multipliers: np.ndarray | None = None
    detail: str = ""
    parameter: float | None = None  # the continued model parameter of a parameter curve

    @property
    def value(self) -> float:
        """Where it is on its curve: the parameter of a parameter curve, else omega."""
        return float(self.omega if self.parameter is None else self.parameter)

    def as_dict(self, reference_frequency: float = 1.0) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kind": self.kind, "omega": float(self.omega),
            "Omega": float(self.omega / reference_frequency), "branch": int(self.branch),
            "index": int(self.index), "detail": self.detail,
            "coefficients": np.asarray(self.coefficients, dtype=float).tolist(),
        }
        if self.parameter is not None:
            out["parameter"] = float(self.parameter)
        if self.multipliers is not None:
            out["multipliers"] = [[float(m.real), float(m.imag)] for m in self.multipliers]
        return out


@dataclass
class Branch:
    """One solution branch of period q 2 pi / w.

    ``parent`` is the branch it was switched from (at the special point ``origin`` of that
    branch), None for a branch started from the default guess.
    """

    index: int
    model: Model
    settings: HBSettings
    points: list[BranchPoint] = field(default_factory=list)
    special: list[SpecialPoint] = field(default_factory=list)
    parent: int | None = None
    origin: int | None = None
    message: str = ""
    evaluations: int = 0
    rejoin: tuple[float, float] | None = None  # w interval where a switched branch came back
    unconfirmed: int = 0  # test-function sign changes without a critical multiplier
    vary: str = "omega"  # the continued quantity: omega, or a model parameter's name
    status: str = ""  # how the continuation ended (continuation.problem statuses)
    liouville_failures: int = 0  # points whose multipliers miss Liouville's product by > 1 %

    @property
    def q(self) -> int:
        return self.settings.subharmonic

    def __len__(self) -> int:
        return len(self.points)

    def model_at(self, parameter: float | None) -> Model:
        """The model at a point (the base model unless the branch is a parameter curve)."""
        if parameter is None:
            return self.model
        from .problem import ParameterLens

        return ParameterLens.of(self.model, self.vary).model_at(self.model, parameter)

    def solution(self, i: int) -> HBMSolution:
        pt = self.points[i]
        return HBMSolution(self.model_at(pt.parameter), self.settings, pt.omega,
                           pt.coefficients, True, pt.iterations, pt.residual, "continuation")

    @property
    def omega(self) -> np.ndarray:
        return np.array([p.omega for p in self.points])

    @property
    def values(self) -> np.ndarray:
        """The continued quantity at every point: omega, or the parameter of a parameter
        curve."""
        return np.array([p.omega if p.parameter is None else p.parameter for p in self.points])

    @property
    def stable(self) -> np.ndarray:
        """Per point: 1 stable, 0 unstable, -1 not computed."""
        return np.array([-1 if p.stable is None else int(p.stable) for p in self.points])

    def exponents(self, i: int) -> np.ndarray | None:
        """Floquet exponents of point i in the strip |Im| <= nu/2 (nu = w/q): log(mu) / T with
        T = q 2 pi / w the response period (the multipliers determine them modulo i nu)."""
        pt = self.points[i]
        if pt.multipliers is None:
            return None
        return np.log(pt.multipliers.astype(complex)) / (self.q * 2.0 * np.pi / pt.omega)

    @cached_property
    def _summaries(self) -> list:
        return [self.solution(i).summary() for i in range(len(self.points))]

    def column(self, name: str) -> np.ndarray:
        """mean, max, min, rms or p2p of the primary response at every point."""
        return np.array([getattr(s, name) for s in self._summaries])

    def invalidate(self) -> None:
        """Forget cached summaries after points were changed."""
        self.__dict__.pop("_summaries", None)


@dataclass
class FrequencyResponse:
    """All branches of one frequency-response computation and how it was made."""

    model: Model
    settings: HBSettings
    branches: list[Branch] = field(default_factory=list)
    options: dict[str, Any] = field(default_factory=dict)
    message: str = ""
    vary: str = "omega"  # omega for a frequency response, else the parameter continued
    status: str = "complete"  # or "incomplete": a branch failed or the range is not covered
    status_reason: str = ""

    @property
    def reference_frequency(self) -> float:
        return float(self.model.reference_frequency())

    @property
    def special_points(self) -> list[SpecialPoint]:
        return [s for b in self.branches for s in b.special]

    def branch(self, index: int) -> Branch:
        for b in self.branches:
            if b.index == index:
                return b
        raise KeyError(index)
