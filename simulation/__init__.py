"""Time-domain simulation of the strong form (Eq. 8), the independent check on harmonic balance:
integration to a steady state (:func:`simulate`) and shooting on the period map with the exact
monodromy matrix (:func:`shoot`), which finds unstable orbits too."""

from .shooting import ShootingOptions, ShootingResult, monodromy, shoot
from .timedomain import (Integration, SimulationOptions, SimulationResult, Trajectory, integrate,
                         simulate)

__all__ = ["simulate", "integrate", "SimulationOptions", "SimulationResult", "Integration",
           "Trajectory", "shoot", "monodromy", "ShootingOptions", "ShootingResult"]
