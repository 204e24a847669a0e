"""Models of torsional systems with clearances and their harmonic-balance residual."""

from .chain import ClearanceSpring, Damper, Spring, Torque, TorsionalChain
from .clearance import Clearance
from .equations import Equations, Model, NumericEquations, numeric_equations
from .errors import InputError
from .excitation import Excitation, Harmonic
from .models import SdofModel, TwoDofModel
from .residual import HarmonicBalance, HBSettings, build_residual

__all__ = [
    "Clearance", "ClearanceSpring", "Damper", "Equations", "Excitation", "HBSettings",
    "HarmonicBalance", "Harmonic", "InputError", "Model", "NumericEquations", "SdofModel",
    "Spring", "Torque", "TorsionalChain", "TwoDofModel", "build_residual", "numeric_equations",
]
