"""The harmonic-balance problem as a picklable description, and the lens that turns one scalar
of a model into a line through the residual's parameter vector.

A :class:`HBProblem` holds only data (the model, the discretisation, which quantity is
continued, the fixed frequency of a parameter curve); the CasADi Functions are rebuilt from it
on first use in whatever process holds it (:func:`formulation.residual.build_residual`, cached
by structure), so it can be sent to worker processes as it is.

A :class:`ParameterLens` maps a user-level scalar mu (``alpha``, ``b``, ``zeta``, ``Fm``,
``Fp``, a chain's ``clutch.K`` or ``engine.Tp``, any name of ``model.parameters()``) to the
residual's parameter vector, p(mu) = p_base + (mu - mu_base) dp: every such scalar enters the
model's parameters linearly (zeta through C = 2 zeta sqrt(K I), F_m and F_p through T = F I,
Eq. 5), so dR/dmu = dR/dp dp exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from formulation.equations import Model
from formulation.errors import InputError
from formulation.models import SdofModel
from formulation.residual import HarmonicBalance, HBSettings, build_residual

#: the continued quantity of a frequency response
OMEGA = "omega"


def _derived(model: Model) -> dict[str, tuple[str, float]]:
    """Scalars of the sdof model's normalised form (Eq. 5): name -> (parameter, dp/dmu)."""
    if not isinstance(model, SdofModel):
        return {}
    return {"zeta": ("C", 2.0 * math.sqrt(model.K * model.I)), "Fm": ("Tm", model.I),
            "Fp": ("Tp", model.I)}


@dataclass(frozen=True)
class ParameterLens:
    """One scalar of a model as an affine line through its parameter vector.

    name : the user's name (``zeta``, ``alpha``, ``clutch.K``, ...). target : the entry of
    ``model.parameters()`` it moves, at rate ``factor`` (d target / d mu). value : mu at the
    model's own parameters.
    """

    name: str
    target: str
    index: int
    factor: float
    value: float

    @classmethod
    def of(cls, model: Model, name: str) -> "ParameterLens":
        if not isinstance(name, str) or not name:
            raise InputError(f"parameter name must be a non-empty string (got {name!r})")
        params = model.parameters()
        names = list(params)
        derived = _derived(model)
        if name in derived:
            target, factor = derived[name]
        elif name in params:
            target, factor = name, 1.0
        else:
            choices = sorted(set(names) | set(derived))
            raise InputError(f"unknown parameter {name!r}; this model has "
                             f"{', '.join(choices)} (or omega)")
        return cls(name, target, names.index(target), float(factor),
                   float(params[target]) / factor)

    def direction(self, size: int) -> np.ndarray:
        """dp/dmu, the residual parameter vector's direction."""
        dp = np.zeros(size)
        dp[self.index] = self.factor
        return dp

    def parameters(self, p_base: np.ndarray, mu: float) -> np.ndarray:
        p = np.array(p_base, dtype=float)
        p[self.index] = p_base[self.index] + (mu - self.value) * self.factor
        return p

    def model_at(self, model: Model, mu: float) -> Model:
        """The validated model at mu (bad values raise InputError naming the parameter)."""
        if isinstance(mu, bool) or not isinstance(mu, (int, float, np.floating)) or \
                not math.isfinite(mu):
            raise InputError(f"{self.name} must be a finite number (got {mu!r})")
        target = float(model.parameters()[self.target]) + (float(mu) - self.value) * self.factor
        try:
            return model.with_parameters(**{self.target: target})
        except InputError as exc:
            raise InputError(f"{self.name} = {float(mu):g} is outside the model's domain: "
                             f"{exc}") from None


@dataclass(frozen=True)
class HBProblem:
    """What a worker needs to compute a curve: data only, picklable.

    vary : ``omega`` for a frequency response, else the name of the continued scalar
        (:class:`ParameterLens`). omega : the fixed excitation frequency (rad/s) of a
        parameter curve.
    """

    model: Model
    settings: HBSettings = HBSettings()
    vary: str = OMEGA
    omega: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.model, Model):
            raise InputError(f"model must be a model object (got {type(self.model).__name__})")
        if not isinstance(self.settings, HBSettings):
            raise InputError("settings must be an HBSettings")
        if self.vary != OMEGA:
            ParameterLens.of(self.model, self.vary)  # the name exists
            if self.omega is None:
                raise InputError(f"a curve in {self.vary} needs a fixed omega")

    @property
    def lens(self) -> ParameterLens | None:
        return None if self.vary == OMEGA else ParameterLens.of(self.model, self.vary)

    def residual(self, settings: HBSettings | None = None) -> HarmonicBalance:
        """The CasADi residual Functions, built on first use in this process."""
        return build_residual(self.model, self.settings if settings is None else settings)

    def __getstate__(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("model", "settings", "vary", "omega")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        for k, v in state.items():
            object.__setattr__(self, k, v)
