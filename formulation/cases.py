"""Built-in parameter sets of the reference paper (see ../shared/reference/cases.md).

Each returns a model in the paper's normalised units (K = I = 1, so Omega = w) except the clutch
rig, which is in SI units. ``INFERRED`` says which sets are our reading of the text rather than
values printed in the paper.
"""

from __future__ import annotations

import math
from typing import Callable

from .chain import ClearanceSpring, Damper, Spring, Torque, TorsionalChain
from .clearance import Clearance
from .errors import InputError
from .excitation import Excitation
from .models import SdofModel

B_10_DEG = 0.1745  # 10 degrees, as the paper rounds it


#: Fig. 14 / Table 4, normalised (stated in the paper); also the command line's default case.
FIG14 = {"zeta": 0.025, "alpha": 0.25, "b": B_10_DEG, "Fm": 0.05, "Fp": 0.01}


def fig14(alpha: float = FIG14["alpha"], b: float = FIG14["b"]) -> SdofModel:
    """Fig. 14 / Table 4 (stated): zeta 0.025, alpha 0.25, b 10 deg, F_m 0.05, F_p 0.01."""
    return SdofModel.normalised(**{**FIG14, "alpha": alpha, "b": b})


def fig15(alpha: float = 0.25) -> SdofModel:
    """Fig. 15 (stated): zeta 0.025, alpha 0.25, b 10 deg, F_m 0.0035, F_p 0.04."""
    return SdofModel.normalised(zeta=0.025, alpha=alpha, b=B_10_DEG, Fm=0.0035, Fp=0.04)


def case1(alpha: float = 0.0) -> SdofModel:
    """Fig. 6 "Case 1" (inferred, Table 3 missing): single-sided impacts."""
    return SdofModel.normalised(zeta=0.025, alpha=alpha, b=B_10_DEG, Fm=0.05, Fp=0.0035)


def case2(alpha: float = 0.25) -> SdofModel:
    """Figs. 7-9, 11(b) "Case 2" (inferred): double-sided impacts; alpha 0 in Fig. 7."""
    return SdofModel.normalised(zeta=0.025, alpha=alpha, b=B_10_DEG, Fm=0.05, Fp=0.03)


def fig12(alpha: float = 0.25) -> SdofModel:
    """Figs. 12-13 (stated): F_m = F_p = 0.25, b = 1, zeta = 0.015; alpha 0.25, 0.15 or 0."""
    return SdofModel.normalised(zeta=0.015, alpha=alpha, b=1.0, Fm=0.25, Fp=0.25)


def clutch_rig(zeta: float = 0.05) -> TorsionalChain:
    """The 3-dof rig of Fig. 4(a) / Table 1 without friction (the k_d friction branch dropped).

    I1 (flywheel side) -- clutch (k_c2 = 1500 with first stage k_c1 = 250, alpha = 0.167,
    2b = 1.489 deg) -- I2 (hub) -- spline shaft k_s = 19600 -- I3, torque T_m + T_p sin(w t) on
    I1 and drag T_m on I3. Table 1 gives no damping: a viscous damper across the clutch with
    ``zeta`` of the clutch's second-stage mode on I1 I2/(I1+I2) is assumed.
    """
    I1, I2, I3 = 3.43e-3, 1.37e-4, 2.0e-3
    kc1, kc2, ks = 250.0, 1500.0, 19600.0
    b = math.radians(1.489) / 2.0
    i_eff = I1 * I2 / (I1 + I2)
    c = 2.0 * zeta * math.sqrt(kc2 * i_eff)
    return TorsionalChain(
        inertias=(I1, I2, I3), inertia_names=("I1", "I2", "I3"),
        connections=(ClearanceSpring(0, 1, kc2, Clearance.symmetric(kc1 / kc2, b), name="clutch"),
                     Damper(0, 1, c, name="clutch_damping"),
                     Spring(1, 2, ks, name="spline")),
        torques=(Torque(0, Excitation.single(0.2, 1.1), name="engine"),
                 Torque(2, Excitation(-0.2), name="drag")))


CASES: dict[str, Callable[[], object]] = {
    "fig14": fig14, "fig15": fig15, "case1": case1, "case2": case2, "fig12": fig12,
    "clutch-rig": clutch_rig,
}
INFERRED = {"case1", "case2"}
#: Excitation frequency of the rig (Table 1), rad/s.
CLUTCH_RIG_OMEGA = 2.0 * math.pi * 15.0


def get_case(name: str):
    try:
        return CASES[name]()
    except KeyError:
        raise InputError(f"case must be one of {', '.join(CASES)} (got {name!r})") from None
