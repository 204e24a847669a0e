"""The clearance element: piecewise-linear stiffness of Eq. (1), symmetric or asymmetric.

    f_s(d) = alpha d + (1 - alpha) [ max(d - b_plus, 0) + min(d + b_minus, 0) ]

which for b_plus = b_minus = b is Eq. (1): slope alpha inside [-b, b], slope 1 outside, continuous
at the transitions. Written with |.| this is d + (1 - alpha)(|d - b| - |d + b|)/2 (last line of
Eq. 1), and the sign function inside |x| = x sgn(x) (Eq. 2) is what the optional smoothing
regularises: sgn(x) ~ tanh(sharpness x).

One-sided contact (a stop): one gap infinite, ``b_minus = inf`` or ``b_plus = inf``. That side has
no transition at all, so its term is absent from the law (not a far transition: no event, no kink
correction, no parameter), and the other gap may be 0 (a stop touching at rest) or any positive
value:

    f_s(d) = alpha d + (1 - alpha) max(d - b_plus, 0)      (b_minus = inf, contact above b_plus)
    f_s(d) = alpha d + (1 - alpha) min(d + b_minus, 0)     (b_plus = inf, contact below -b_minus)

A preloaded stop is a stop with b = 0 and a mean torque pressing into it; a negative gap is
refused. NLvib's unilateral spring k_c max(q - g, 0) is K = k_c, alpha = 0, b_plus = g.

The same law is given twice, as a CasADi expression (for the harmonic-balance residual and its
automatic Jacobians) and as numpy (for the time-domain simulation and post-processing), so that
both methods integrate the same element.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .errors import InputError, check_finite, check_nonnegative, check_positive

#: the sides of a one-sided contact: the side where the contact is (the other gap is infinite)
SIDES = ("plus", "minus")


def _is_inf(value: Any) -> bool:
    """+inf (a real number, not a string), the gap of a side without a transition."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and value == math.inf


def exact_slope(d: np.ndarray, alpha: Any, b_plus: Any, b_minus: Any) -> np.ndarray:
    """df_s/dd of the exact law (Eq. 1): alpha inside [-b_minus, b_plus], 1 outside; the
    parameters broadcast against d (one row per clearance in the orbit monodromy)."""
    return np.where((d > b_plus) | (d < -b_minus), 1.0, alpha)


@dataclass(frozen=True)
class Clearance:
    """Piecewise-linear clearance (Eq. 1), normalised: slope 1 in the second stage.

    Parameters
    ----------
    alpha : stiffness ratio of the first stage (inside the clearance), >= 0.
    b_plus, b_minus : positive and negative transitions (the stage boundaries are +b_plus and
        -b_minus): both finite and > 0 for a two-sided clearance; one of them ``math.inf`` for a
        one-sided contact (no transition on that side), the other then finite and >= 0.
    sharpness : ``None`` for the exact piecewise law (default); a positive number selects the
        regularised sign sgn(x) ~ tanh(sharpness * x) (Eq. 2 discussion). Larger is sharper.
    """

    alpha: float
    b_plus: float
    b_minus: float
    sharpness: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha", check_nonnegative("alpha", self.alpha))
        plus_inf, minus_inf = _is_inf(self.b_plus), _is_inf(self.b_minus)
        if plus_inf and minus_inf:
            raise InputError("b_plus and b_minus are both inf: no contact on either side "
                             "(a linear spring is a Spring)")
        if plus_inf or minus_inf:  # one-sided: the finite gap may be 0 (a stop at rest)
            name = "b_minus" if plus_inf else "b_plus"
            object.__setattr__(self, name, check_nonnegative(name, getattr(self, name)) + 0.0)
            object.__setattr__(self, "b_plus" if plus_inf else "b_minus", math.inf)
        else:
            for name in ("b_plus", "b_minus"):
                value = check_finite(name, getattr(self, name))
                if value <= 0.0:
                    hint = ("; a gap of 0 is only for a one-sided contact (the other gap inf)"
                            if value == 0.0 else "")
                    raise InputError(f"{name} must be > 0 (got {value:g}){hint}")
                object.__setattr__(self, name, value)
        if self.sharpness is not None:
            object.__setattr__(self, "sharpness", check_positive("sharpness", self.sharpness))

    @classmethod
    def symmetric(cls, alpha: float, b: float, sharpness: float | None = None) -> "Clearance":
        """Eq. (1): transitions at +-b."""
        b = check_positive("b", b)
        return cls(alpha=alpha, b_plus=b, b_minus=b, sharpness=sharpness)

    @classmethod
    def stop(cls, alpha: float, gap: float, side: str = "plus",
             sharpness: float | None = None) -> "Clearance":
        """One-sided contact: a transition at +gap (``side="plus"``) or -gap (``"minus"``)
        only, gap >= 0; the other side is infinitely far."""
        if side not in SIDES:
            raise InputError(f"side must be 'plus' or 'minus' (got {side!r})")
        gap = check_nonnegative("gap", gap)
        if side == "plus":
            return cls(alpha, gap, math.inf, sharpness)
        return cls(alpha, math.inf, gap, sharpness)

    @property
    def is_symmetric(self) -> bool:
        return self.b_plus == self.b_minus

    @property
    def one_sided(self) -> str | None:
        """``"plus"`` (contact above b_plus only), ``"minus"`` (below -b_minus only) or None
        (two-sided)."""
        if math.isinf(self.b_minus):
            return "plus"
        if math.isinf(self.b_plus):
            return "minus"
        return None

    @property
    def transitions(self) -> tuple[tuple[int, float], ...]:
        """(side, level) of every transition the motion can cross: (+1, b_plus) and/or
        (-1, -b_minus); a one-sided contact has one."""
        side = self.one_sided
        out = []
        if side != "minus":
            out.append((1, self.b_plus))
        if side != "plus":
            out.append((-1, -self.b_minus))
        return tuple(out)

    @property
    def gap_scale(self) -> float:
        """The largest finite gap, a displacement scale of the law (0 for a stop at rest, which
        has none of its own)."""
        return max(abs(level) for _, level in self.transitions)

    def structure(self) -> tuple:
        """What of the law changes the structure of its residual (not its values)."""
        key = (self.is_symmetric, self.sharpness)
        return key if self.one_sided is None else key + ("one-sided " + self.one_sided,)

    @property
    def exact(self) -> bool:
        return self.sharpness is None

    # -- the law --------------------------------------------------------------------------------
    def force(self, d: Any, alpha: Any = None, b_plus: Any = None, b_minus: Any = None) -> Any:
        """f_s(d), for numpy arrays or CasADi expressions.

        ``alpha``, ``b_plus``, ``b_minus`` default to the element's values; the residual builder
        passes CasADi symbols instead so that the parameters can be varied and differentiated.
        The infinite side of a one-sided contact has no term, and its argument is not used.
        """
        alpha = self.alpha if alpha is None else alpha
        b_plus = self.b_plus if b_plus is None else b_plus
        b_minus = self.b_minus if b_minus is None else b_minus
        symbolic = isinstance(d, (ca.SX, ca.MX)) or any(
            isinstance(v, (ca.SX, ca.MX)) for v in (alpha, b_plus, b_minus)
        )
        absval = self._abs_casadi if symbolic else self._abs_numpy
        # max(x, 0) = (x + |x|)/2 and min(x, 0) = (x - |x|)/2: one |.| per transition, which is
        # where the optional regularisation of sgn enters.
        side = self.one_sided
        if side is None:
            upper = d - b_plus
            lower = d + b_minus
            outside = 0.5 * (upper + absval(upper)) + 0.5 * (lower - absval(lower))
        elif side == "plus":
            upper = d - b_plus
            outside = 0.5 * (upper + absval(upper))
        else:
            lower = d + b_minus
            outside = 0.5 * (lower - absval(lower))
        return alpha * d + (1.0 - alpha) * outside

    def potential(self, d: float) -> float:
        """Phi(d) with Phi' = f_s and Phi(0) = 0, for the exact law (used for the statics)."""
        up, lo = max(d - self.b_plus, 0.0), min(d + self.b_minus, 0.0)
        return 0.5 * self.alpha * d * d + 0.5 * (1.0 - self.alpha) * (up * up + lo * lo)

    def slope(self, d: np.ndarray) -> np.ndarray:
        """df_s/dd (numpy), alpha in the first stage and 1 outside (exact law)."""
        d = np.asarray(d, dtype=float)
        if self.exact:
            return exact_slope(d, self.alpha, self.b_plus, self.b_minus)
        s = self.sharpness
        def dabs(x: np.ndarray) -> np.ndarray:
            t = np.tanh(s * x)
            return t + s * x * (1.0 - t * t)
        side = self.one_sided
        if side == "plus":
            return self.alpha + (1.0 - self.alpha) * 0.5 * (1.0 + dabs(d - self.b_plus))
        if side == "minus":
            return self.alpha + (1.0 - self.alpha) * 0.5 * (1.0 - dabs(d + self.b_minus))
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
        if (stage, self.one_sided) in ((1, "minus"), (-1, "plus")):
            raise InputError(f"stage {stage} does not exist: this contact is one-sided "
                             f"({self.one_sided})")
        if stage == 1:
            return 1.0, -(1.0 - self.alpha) * self.b_plus
        if stage == -1:
            return 1.0, (1.0 - self.alpha) * self.b_minus
        if stage == 0:
            return self.alpha, 0.0
        raise InputError(f"stage must be -1, 0 or 1 (got {stage})")

    def parameter_values(self) -> dict[str, float]:
        """The element's variable parameters; a symmetric clearance has one ``b``, a one-sided
        contact only its finite gap (``b_plus`` or ``b_minus``)."""
        values = {"alpha": self.alpha}
        if self.one_sided == "plus":
            values["b_plus"] = self.b_plus
        elif self.one_sided == "minus":
            values["b_minus"] = self.b_minus
        elif self.is_symmetric:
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
            b = check_positive("b", values["b"])  # named as given, not as b_plus
            return Clearance(alpha, b, b, self.sharpness)
        out = Clearance(
            alpha,
            values.get("b_plus", self.b_plus),
            values.get("b_minus", self.b_minus),
            self.sharpness,
        )
        if out.one_sided != self.one_sided:  # the parameters (and the residual) would change
            raise InputError("a gap of inf changes a two-sided clearance into a one-sided "
                             "contact; build the model with it instead")
        return out

    def symbolic_law(self, p: dict[str, Any], prefix: str = "") -> tuple[Any, Any, Any]:
        """(alpha, b_plus, b_minus) looked up in a dict of symbols with an optional name prefix;
        the infinite side of a one-sided contact is the number inf (it has no symbol)."""
        alpha = p[prefix + "alpha"]
        if self.one_sided == "plus":
            return alpha, p[prefix + "b_plus"], math.inf
        if self.one_sided == "minus":
            return alpha, math.inf, p[prefix + "b_minus"]
        if self.is_symmetric:
            b = p[prefix + "b"]
            return alpha, b, b
        return alpha, p[prefix + "b_plus"], p[prefix + "b_minus"]

