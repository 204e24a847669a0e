"""The common second-order form every model compiles to, and the protocol models follow.

    M x'' + C x' + K x + sum_e B_e K_e f_e(w_e . x) = T_m + sum_j [A_j cos(j w t) + B_j sin(j w t)]

x are the model's coordinates (relative coordinates for semi-definite chains), w_e selects the
relative displacement across clearance e, B_e distributes its torque. Eq. (6) is the case n = 1,
w = B = 1. Models build these terms from CasADi symbols, so the harmonic-balance residual, its
Jacobians with respect to the parameters, and the numerical simulation all use one expression.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Mapping, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from .clearance import Clearance
from .errors import InputError


@dataclass(frozen=True)
class Coupling:
    """One clearance element acting on the coordinates."""

    clearance: Clearance  # the law (exact or smoothed) and its numeric values
    selector: Any  # w_e, (n,) vector: u = w_e . x
    direction: Any  # B_e, (n,) vector
    stiffness: Any  # K_e
    alpha: Any
    b_plus: Any
    b_minus: Any
    name: str = "clearance"


@dataclass(frozen=True)
class Equations:
    """Terms of the second-order form; entries are CasADi expressions or numbers."""

    M: Any
    C: Any
    K: Any
    couplings: tuple[Coupling, ...]
    mean_load: Any  # (n,)
    harmonics: tuple[tuple[int, Any, Any], ...]  # (order, cos amplitude (n,), sin amplitude (n,))

    @property
    def ndof(self) -> int:
        return int(self.M.shape[0])


@runtime_checkable
class Model(Protocol):
    """What the residual builder, the solver and the simulation need from a model."""

    @property
    def ndof(self) -> int: ...

    @property
    def dof_names(self) -> tuple[str, ...]: ...

    def parameters(self) -> dict[str, float]:
        """Variable parameters, ordered; these become the CasADi parameter vector p."""

    def structure_key(self) -> tuple:
        """Hashable description of everything that changes the residual's structure."""

    def equations(self, p: Mapping[str, Any]) -> Equations:
        """Build the terms from parameter values or symbols, keyed as in :meth:`parameters`."""

    def with_parameters(self, **values: float) -> "Model":
        """A validated copy with some parameters changed."""

    def output_selector(self) -> np.ndarray:
        """Row picking the primary response (the first clearance's relative displacement)."""

    def reference_frequency(self) -> float:
        """w_r of the dimensionless frequency Omega = w / w_r (sqrt(K/I) for Eq. 6)."""


@dataclass(frozen=True)
class NumericEquations:
    """The terms evaluated at a model's parameter values (numpy arrays)."""

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    couplings: tuple[Coupling, ...]  # numeric fields
    mean_load: np.ndarray
    harmonics: tuple[tuple[int, np.ndarray, np.ndarray], ...]

    @property
    def ndof(self) -> int:
        return self.M.shape[0]

    def load(self, t: float | np.ndarray, omega: float) -> np.ndarray:
        """Excitation torque vector at time(s) t; shape (n,) or (n, len(t))."""
        t = np.asarray(t, dtype=float)
        out = np.multiply.outer(self.mean_load, np.ones_like(t))
        for order, a, b in self.harmonics:
            out = out + np.multiply.outer(a, np.cos(order * omega * t)) + np.multiply.outer(
                b, np.sin(order * omega * t)
            )
        return out

    def nonlinear_force(self, x: np.ndarray) -> np.ndarray:
        """sum_e B_e K_e f_e(w_e . x) for x of shape (n,) or (n, m)."""
        out = np.zeros_like(np.asarray(x, dtype=float))
        for c in self.couplings:
            u = np.tensordot(c.selector, x, axes=(0, 0))
            f = c.clearance.force(u)
            out = out + np.multiply.outer(c.direction, c.stiffness * f)
        return out


def symbols(model: Model) -> tuple[ca.MX, dict[str, ca.MX]]:
    """The parameter vector p as one MX symbol and its named entries."""
    names = list(model.parameters())
    p = ca.MX.sym("p", len(names))
    return p, {name: p[i] for i, name in enumerate(names)}


def numeric_equations(model: Model) -> NumericEquations:
    """Evaluate the model's CasADi terms at its parameter values."""
    return _numeric_cached(model)


@lru_cache(maxsize=64)
def _numeric_cached(model: Model) -> NumericEquations:
    p, named = symbols(model)
    eq = model.equations(named)
    n = eq.ndof
    outs = [eq.M, eq.C, eq.K, column(eq.mean_load, n)]
    for c in eq.couplings:
        outs += [column(c.selector, n), column(c.direction, n), c.stiffness, c.alpha, c.b_plus,
                 c.b_minus]
    for _, a, b in eq.harmonics:
        outs += [column(a, n), column(b, n)]
    fun = ca.Function("terms", [p], [ca.MX(o) if not isinstance(o, ca.MX) else o for o in outs])
    vals = [np.array(v) for v in fun.call([list(model.parameters().values())])]
    M, C, K, mean = vals[0], vals[1], vals[2], vals[3].ravel()
    k = 4
    couplings = []
    for c in eq.couplings:
        sel, dirn, stiff, alpha, bp, bm = vals[k:k + 6]
        k += 6
        stiff, alpha, bp, bm = (v.item() for v in (stiff, alpha, bp, bm))
        law = Clearance(alpha, bp, bm, c.clearance.sharpness)
        couplings.append(Coupling(law, sel.ravel(), dirn.ravel(), stiff, alpha, bp, bm, c.name))
    harmonics = []
    for order, _, _ in eq.harmonics:
        harmonics.append((order, vals[k].ravel(), vals[k + 1].ravel()))
        k += 2
    for name, arr in (("M", M), ("C", C), ("K", K), ("load", mean)):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"model term {name} is not finite")
    return NumericEquations(M, C, K, tuple(couplings), mean, tuple(harmonics))


def column(v: Any, n: int) -> Any:
    """An (n, 1) CasADi column from a symbolic vector or numbers (selectors are numeric)."""
    if isinstance(v, (ca.MX, ca.SX, ca.DM)):
        return ca.reshape(v, n, 1)
    return ca.DM(np.asarray(v, dtype=float).reshape(n, 1))
