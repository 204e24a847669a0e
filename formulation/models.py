"""The paper's models: the sdof system of Eq. (6) and the 2-dof semi-definite system of Eq. (4).

Both are plain validated dataclasses. Their variable parameters carry the paper's names
(I, C, K, alpha, b, Tm, Tp, ...), which become the entries of the CasADi parameter vector.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Mapping

import casadi as ca
import numpy as np

from .clearance import Clearance
from .equations import Coupling, Equations
from .errors import InputError, check_finite, check_nonnegative, check_positive
from .excitation import Excitation, Harmonic

if TYPE_CHECKING:
    from .chain import TorsionalChain


def _split(values: Mapping[str, float], clearance: Clearance,
           own: tuple[str, ...]) -> tuple[dict, dict, dict]:
    """Sort parameter changes into the model's own fields, the clearance's and the excitation's."""
    mine, clr, exc = {}, {}, {}
    clearance_names = set(clearance.parameter_values())
    for key, value in values.items():
        if key in own:
            mine[key] = value
        elif key in clearance_names:
            clr[key] = value
        else:
            exc[key] = value
    return mine, clr, exc


@dataclass(frozen=True)
class SdofModel:
    """Eq. (6): I d'' + C d' + K f_s(d) = T_m + sum_j T_pj sin(j w t + phi_j).

    ``d`` is the relative displacement across the clearance (rad).
    """

    I: float
    C: float
    K: float
    clearance: Clearance
    excitation: Excitation = field(default_factory=Excitation)

    def __post_init__(self) -> None:
        object.__setattr__(self, "I", check_positive("I", self.I))
        object.__setattr__(self, "C", check_nonnegative("C", self.C))
        object.__setattr__(self, "K", check_positive("K", self.K))
        if not isinstance(self.clearance, Clearance):
            raise InputError("clearance must be a Clearance")
        if not isinstance(self.excitation, Excitation):
            raise InputError("excitation must be an Excitation")

    @classmethod
    def normalised(cls, zeta: float, alpha: float, b: float, Fm: float, Fp: float,
                   K: float = 1.0, I: float = 1.0, sharpness: float | None = None) -> "SdofModel":
        """The paper's normalised form (Eq. 5): zeta = C/(2 sqrt(K I)), F_m = T_m/I, F_p = T_p/I."""
        zeta = check_nonnegative("zeta", zeta)
        K, I = check_positive("K", K), check_positive("I", I)
        Fm, Fp = check_finite("Fm", Fm), check_finite("Fp", Fp)
        return cls(I=I, C=2.0 * zeta * math.sqrt(K * I), K=K,
                   clearance=Clearance.symmetric(alpha, b, sharpness),
                   excitation=Excitation.single(Fm * I, Fp * I))

    # -- Model protocol -------------------------------------------------------------------------
    @property
    def ndof(self) -> int:
        return 1

    @property
    def dof_names(self) -> tuple[str, ...]:
        return ("delta",)

    @property
    def zeta(self) -> float:
        return self.C / (2.0 * math.sqrt(self.K * self.I))

    def reference_frequency(self) -> float:
        """w_r = sqrt(K/I), the second-stage natural frequency; Omega = w/w_r."""
        return math.sqrt(self.K / self.I)

    def parameters(self) -> dict[str, float]:
        values = {"I": self.I, "C": self.C, "K": self.K}
        values.update(self.clearance.parameter_values())
        values.update(self.excitation.parameter_values())
        return values

    def structure_key(self) -> tuple:
        return ("sdof",) + self.clearance.structure() + (self.excitation.orders,)

    def equations(self, p: Mapping[str, Any]) -> Equations:
        alpha, bp, bm = self.clearance.symbolic_law(p)
        mean, terms = self.excitation.symbolic_terms(p)
        one = np.ones(1)
        return Equations(
            M=ca.reshape(p["I"], 1, 1), C=ca.reshape(p["C"], 1, 1), K=ca.MX.zeros(1, 1),
            couplings=(Coupling(self.clearance, one, one, p["K"], alpha, bp, bm),),
            mean_load=mean, harmonics=tuple(terms))

    def with_parameters(self, **values: float) -> "SdofModel":
        unknown = set(values) - set(self.parameters())
        if unknown:
            raise InputError(f"unknown parameter(s) {', '.join(sorted(unknown))}; "
                             f"this model has {', '.join(self.parameters())}")
        mine, clr, exc = _split(values, self.clearance, ("I", "C", "K"))
        return replace(self, **mine, clearance=self.clearance.with_values(clr),
                       excitation=self.excitation.with_values(exc))

    def output_selector(self) -> np.ndarray:
        return np.ones(1)


@dataclass(frozen=True)
class TwoDofModel:
    """Eq. (4): the 2-dof semi-definite sub-system of Fig. 1(a).

        I1 th1'' + C (th1' - th2') + K f_s(th1 - th2) = T_e(t)
        I2 th2'' - C (th1' - th2') - K f_s(th1 - th2) = -T_D

    ``excitation`` is T_e on inertia 1; ``drag`` the mean drag torque T_D on inertia 2 (the paper
    sets T_D = T_m, so ``drag=None`` means T_D = T_m).
    """

    I1: float
    I2: float
    C: float
    K: float
    clearance: Clearance
    excitation: Excitation = field(default_factory=Excitation)
    drag: float | None = None

    def __post_init__(self) -> None:
        for name in ("I1", "I2", "K"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        object.__setattr__(self, "C", check_nonnegative("C", self.C))
        if self.drag is not None:
            object.__setattr__(self, "drag", check_finite("drag", self.drag))

    @property
    def drag_torque(self) -> float:
        return self.excitation.mean if self.drag is None else self.drag

    def reduce(self) -> SdofModel:
        """Eq. (5): the equivalent sdof model in delta = th1 - th2.

        I = I1 I2/(I1 + I2); the mean becomes I (T_m/I1 + T_D/I2) (= T_m when T_D = T_m, i.e.
        F_m = T_m/I) and each harmonic I T_pj/I1 (F_pj = T_pj/I1).
        """
        inertia = self.I1 * self.I2 / (self.I1 + self.I2)
        mean = inertia * (self.excitation.mean / self.I1 + self.drag_torque / self.I2)
        harmonics = tuple(Harmonic(inertia * h.amplitude / self.I1, h.order, h.phase)
                          for h in self.excitation.harmonics)
        return SdofModel(inertia, self.C, self.K, self.clearance, Excitation(mean, harmonics))

    def to_chain(self) -> "TorsionalChain":
        """The full semi-definite model as a chain (relative coordinate th1 - th2).

        Its parameters, which are this model's too: I1, I2, clutch.K, clutch.alpha, clutch.b
        (or clutch.b_plus/b_minus), damper.c, engine.Tm, engine.Tp, engine.phi, ..., drag.Tm.
        """
        from .chain import ClearanceSpring, Damper, Torque, TorsionalChain

        return TorsionalChain(
            inertias=(self.I1, self.I2), inertia_names=("I1", "I2"),
            connections=(ClearanceSpring(0, 1, self.K, self.clearance, name="clutch"),
                         Damper(0, 1, self.C, name="damper")),
            torques=(Torque(0, self.excitation, name="engine"),
                     Torque(1, Excitation(-self.drag_torque), name="drag")),
        )

    # -- Model protocol, through the chain ------------------------------------------------------
    @property
    def ndof(self) -> int:
        return 1

    @property
    def dof_names(self) -> tuple[str, ...]:
        return self.to_chain().dof_names

    def parameters(self) -> dict[str, float]:
        return self.to_chain().parameters()

    def structure_key(self) -> tuple:
        return ("two_dof",) + self.to_chain().structure_key()

    def equations(self, p: Mapping[str, Any]) -> Equations:
        return self.to_chain().equations(p)

    def output_selector(self) -> np.ndarray:
        return self.to_chain().output_selector()

    def reference_frequency(self) -> float:
        """sqrt(K/I), I = I1 I2/(I1+I2): w_r of the reduced model (Eq. 5)."""
        return math.sqrt(self.K * (self.I1 + self.I2) / (self.I1 * self.I2))

    def with_parameters(self, **values: float) -> "TwoDofModel":
        chain = self.to_chain().with_parameters(**values)
        clutch, damper = chain.connections
        engine, drag = chain.torques
        drag_torque = -drag.excitation.mean
        # T_D = T_m stays implicit while the two still agree
        keep = self.drag is None and drag_torque == engine.excitation.mean
        return TwoDofModel(chain.inertias[0], chain.inertias[1], damper.c, clutch.K,
                           clutch.clearance, engine.excitation, None if keep else drag_torque)
