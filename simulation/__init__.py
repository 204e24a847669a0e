"""Time-domain simulation of the strong form (Eq. 8), the independent check on harmonic balance."""

from .timedomain import (Integration, SimulationOptions, SimulationResult, Trajectory, integrate,
                         simulate)

__all__ = ["simulate", "integrate", "SimulationOptions", "SimulationResult", "Integration",
           "Trajectory"]
