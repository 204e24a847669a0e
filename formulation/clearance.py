"""The clearance element: piecewise-linear stiffness of Eq. (1), symmetric or asymmetric.

    f_s(d) = alpha d + (1 - alpha) [ max(d - b_plus, 0) + min(d + b_minus, 0) ]

which for b_plus = b_minus = b is Eq. (1): slope alpha inside [-b, b], slope 1 outside, continuous
at the transitions. Written with |.| this is d + (1 - alpha)(|d - b| - |d + b|)/2 (last line of
Eq. 1), and the sign function inside |x| = x sgn(x) (Eq. 2) is what the optional smoothing
regularises: sgn(x) ~ tanh(sharpness x).

The same law is given twice, as a CasADi expression (for the harmonic-balance residual and its
automatic Jacobians) and as numpy (for the time-domain simulation and post-processing), so that
both methods integrate the same element.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .errors import InputError, check_nonnegative, check_positive


@dataclass(frozen=True)
class Clearance:
    """Piecewise-linear clearance (Eq. 1), normalised: slope 1 in the second stage.

    Parameters
    ----------
    alpha : stiffness ratio of the first stage (inside the clearance), >= 0.
    b_plus, b_minus : positive and negative transitions, both > 0 (the stage boundaries are
        +b_plus and -b_minus).
    sharpness : ``None`` for the exact piecewise law (default); a positive number selects the
        regularised sign sgn(x) ~ tanh(sharpness * x) (Eq. 2 discussion). Larger is sharper.
    """

    alpha: float
    b_plus: float
    b_minus: float
    sharpness: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha", check_nonnegative("alpha", self.alpha))
        object.__setattr__(self, "b_plus", check_positive("b_plus", self.b_plus))
        object.__setattr__(self, "b_minus", check_positive("b_minus", self.b_minus))
        if self.sharpness is not None:
            object.__setattr__(self, "sharpness", check_positive("sharpness", self.sharpness))

    @classmethod
    def symmetric(cls, alpha: float, b: float, sharpness: float | None = None) -> "Clearance":
        """Eq. (1): transitions at +-b."""
        b = check_positive("b", b)
        return cls(alpha=alpha, b_plus=b, b_minus=b, sharpness=sharpness)

    @property
    def is_symmetric(self) -> bool:
        return self.b_plus == self.b_minus

    @property
    def exact(self) -> bool:
        return self.sharpness is None

    # -- the law --------------------------------------------------------------------------------
    def force(self, d: Any, alpha: Any = None, b_plus: Any = None, b_minus: Any = None) -> Any:
        """f_s(d), for numpy arrays or CasADi expressions.

        ``alpha``, ``b_plus``, ``b_minus`` default to the element's values; the residual builder
        passes CasADi symbols instead so that the parameters can be varied and differentiated.
        """
        alpha = self.alpha if alpha is None else alpha
        b_plus = self.b_plus if b_plus is None else b_plus
        b_minus = self.b_minus if b_minus is None else b_minus
        symbolic = isinstance(d, (ca.SX, ca.MX)) or any(
            isinstance(v, (ca.SX, ca.MX)) for v in (alpha, b_plus, b_minus)
        )
        absval = self._abs_casadi if symbolic else self._abs_numpy
        upper = d - b_plus
        lower = d + b_minus
        # max(x, 0) = (x + |x|)/2 and min(x, 0) = (x - |x|)/2: one |.| per transition, which is
        # where the optional regularisation of sgn enters.
        outside = 0.5 * (upper + absval(upper)) + 0.5 * (lower - absval(lower))
        return alpha * d + (1.0 - alpha) * outside

    def potential(self, d: float) -> float:
        """Phi(d) with Phi' = f_s and Phi(0) = 0, for the exact law (used for the statics)."""
        up, lo = max(d - self.b_plus, 0.0), min(d + self.b_minus, 0.0)
        return 0.5 * self.alpha * d * d + 0.5 * (1.0 - self.alpha) * (up * up + lo * lo)

    def slope(self, d: np.ndarray) -> np.ndarray:
        """df_s/dd (numpy), alpha in the first stage and 1 outside (exact law)."""
        d = np.asarray(d, dtype=float)
        if self.exact:
            return np.where((d > self.b_plus) | (d < -self.b_minus), 1.0, self.alpha)
        s = self.sharpness
        def dabs(x: np.ndarray) -> np.ndarray:
            t = np.tanh(s * x)
            return t + s * x * (1.0 - t * t)
        upper, lower = d - self.b_plus, d + self.b_minus
        return self.alpha + (1.0 - self.alpha) * (
            0.5 * (1.0 + dabs(upper)) + 0.5 * (1.0 - dabs(lower))
        )

    def _abs_numpy(self, x: np.ndarray) -> np.ndarray:
        if self.exact:
            return np.abs(x)
        return x * np.tanh(self.sharpness * x)

    def _abs_casadi(self, x: Any) -> Any:
        if self.exact:
            return ca.fabs(x)
        return x * ca.tanh(self.sharpness * x)

    # -- stages ---------------------------------------------------------------------------------
    def stage(self, d: float) -> int:
        """Stage index of a displacement: -1 below -b_minus, 0 inside, +1 above b_plus."""
        if d > self.b_plus:
            return 1
        if d < -self.b_minus:
            return -1
        return 0

    def stage_law(self, stage: int) -> tuple[float, float]:
        """(slope, offset) of the linear law f = slope d + offset in a stage (exact law)."""
        if stage == 1:
            return 1.0, -(1.0 - self.alpha) * self.b_plus
        if stage == -1:
            return 1.0, (1.0 - self.alpha) * self.b_minus
        if stage == 0:
            return self.alpha, 0.0
        raise InputError(f"stage must be -1, 0 or 1 (got {stage})")

    def parameter_values(self) -> dict[str, float]:
        """The element's variable parameters; a symmetric clearance has one ``b``."""
        values = {"alpha": self.alpha}
        if self.is_symmetric:
            values["b"] = self.b_plus
        else:
            values["b_plus"] = self.b_plus
            values["b_minus"] = self.b_minus
        return values

    def with_values(self, values: dict[str, float]) -> "Clearance":
        """A copy with parameters replaced (names as in :meth:`parameter_values`)."""
        unknown = set(values) - set(self.parameter_values())
        if unknown:
            raise InputError(f"unknown clearance parameter(s): {', '.join(sorted(unknown))}")
        alpha = values.get("alpha", self.alpha)
        if "b" in values:
            return Clearance(alpha, values["b"], values["b"], self.sharpness)
        return Clearance(
            alpha,
            values.get("b_plus", self.b_plus),
            values.get("b_minus", self.b_minus),
            self.sharpness,
        )

    def symbolic_law(self, p: dict[str, Any], prefix: str = "") -> tuple[Any, Any, Any]:
        """(alpha, b_plus, b_minus) looked up in a dict of symbols with an optional name prefix."""
        alpha = p[prefix + "alpha"]
        if self.is_symmetric:
            b = p[prefix + "b"]
            return alpha, b, b
        return alpha, p[prefix + "b_plus"], p[prefix + "b_minus"]

