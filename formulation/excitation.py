"""Excitation torques: a mean plus harmonics of the excitation frequency (Eq. 3 / Eq. 6).

    T(t) = T_m + sum_j T_pj sin(j w t + phi_j)

In harmonic-balance form each harmonic contributes T_pj sin(phi_j) to cos(j w t) and
T_pj cos(phi_j) to sin(j w t).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca

from .errors import InputError, check_finite, check_int


@dataclass(frozen=True)
class Harmonic:
    """One excitation harmonic T_p sin(order * w t + phase)."""

    amplitude: float
    order: int = 1
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", check_finite("amplitude", self.amplitude))
        object.__setattr__(self, "order", check_int("harmonic order", self.order, 1))
        object.__setattr__(self, "phase", check_finite("phase", self.phase))


@dataclass(frozen=True)
class Excitation:
    """Mean torque plus harmonics; orders must be distinct."""

    mean: float = 0.0
    harmonics: tuple[Harmonic, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", check_finite("mean torque", self.mean))
        if isinstance(self.harmonics, (str, bytes)) or not hasattr(self.harmonics, "__iter__"):
            raise InputError(f"excitation harmonics must be a sequence of Harmonic (got "
                             f"{self.harmonics!r})")
        object.__setattr__(self, "harmonics", tuple(self.harmonics))
        bad = [h for h in self.harmonics if not isinstance(h, Harmonic)]
        if bad:
            raise InputError(f"excitation harmonics must be Harmonic(amplitude, order, phase) "
                             f"objects (got {bad[0]!r})")
        orders = [h.order for h in self.harmonics]
        if len(set(orders)) != len(orders):
            raise InputError(f"excitation harmonic orders must be distinct (got {orders})")

    @classmethod
    def single(cls, mean: float, amplitude: float, phase: float = 0.0) -> "Excitation":
        """T_m + T_p sin(w t + phase), the paper's case (j_max = 1)."""
        return cls(mean, (Harmonic(amplitude, 1, phase),))

    @property
    def orders(self) -> tuple[int, ...]:
        return tuple(h.order for h in self.harmonics)

    @staticmethod
    def amplitude_name(order: int, prefix: str = "Tp") -> str:
        return prefix if order == 1 else f"{prefix}{order}"

    @staticmethod
    def phase_name(order: int, prefix: str = "phi") -> str:
        return prefix if order == 1 else f"{prefix}{order}"

    def parameter_values(self, mean: str = "Tm", amp: str = "Tp",
                         phase: str = "phi") -> dict[str, float]:
        values = {mean: self.mean}
        for h in self.harmonics:
            values[self.amplitude_name(h.order, amp)] = h.amplitude
            values[self.phase_name(h.order, phase)] = h.phase
        return values

    def with_values(self, values: dict[str, float], mean: str = "Tm", amp: str = "Tp",
                    phase: str = "phi") -> "Excitation":
        harmonics = tuple(
            Harmonic(
                values.get(self.amplitude_name(h.order, amp), h.amplitude),
                h.order,
                values.get(self.phase_name(h.order, phase), h.phase),
            )
            for h in self.harmonics
        )
        return Excitation(values.get(mean, self.mean), harmonics)

    def symbolic_terms(self, p: dict[str, Any], mean: str = "Tm", amp: str = "Tp",
                       phase: str = "phi") -> tuple[Any, list[tuple[int, Any, Any]]]:
        """(mean, [(order, cos coefficient, sin coefficient), ...]) from symbols in ``p``."""
        terms = []
        for h in self.harmonics:
            a = p[self.amplitude_name(h.order, amp)]
            ph = p[self.phase_name(h.order, phase)]
            terms.append((h.order, a * ca.sin(ph), a * ca.cos(ph)))
        return p[mean], terms
