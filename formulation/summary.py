"""Summary numbers of a periodic response and its impact regime (Fig. 2(b)-(d)).

Shared by the harmonic-balance solution and the time-domain simulation, so that both report the
same quantities computed the same way.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .clearance import Clearance

REGIMES = ("no_impact", "single_sided", "double_sided")
STAGES = {-1: "second_negative", 0: "first", 1: "second_positive"}


@dataclass(frozen=True)
class ResponseSummary:
    """mean, max, min, rms about the mean and peak-to-peak of one signal over its period."""

    mean: float
    max: float
    min: float
    rms: float
    p2p: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class Regime:
    """Impact regime of a clearance displacement: how many transitions the motion crosses.

    ``no_impact`` stays in one stage (Fig. 2(b)); ``single_sided`` crosses one transition
    (Fig. 2(c)); ``double_sided`` crosses both (Fig. 2(d)). ``mean_stage`` is where the mean point
    sits (caption of Fig. 2).
    """

    regime: str
    mean_stage: str

    def as_dict(self) -> dict[str, str]:
        return asdict(self)


def summarize(mean: float, values: np.ndarray, extremes: tuple[float, float] | None = None,
              rms: float | None = None) -> ResponseSummary:
    """Summary from a uniformly sampled period ``values`` (extremes may be given refined)."""
    values = np.asarray(values, dtype=float)
    hi, lo = (float(values.max()), float(values.min())) if extremes is None else extremes
    if rms is None:
        rms = float(np.sqrt(np.mean((values - mean) ** 2)))
    return ResponseSummary(mean=float(mean), max=hi, min=lo, rms=float(rms), p2p=hi - lo)


def classify(summary: ResponseSummary, clearance: Clearance) -> Regime:
    crossed = int(summary.max > clearance.b_plus and summary.min < clearance.b_plus) + int(
        summary.min < -clearance.b_minus and summary.max > -clearance.b_minus)
    return Regime(REGIMES[crossed], STAGES[clearance.stage(summary.mean)])
