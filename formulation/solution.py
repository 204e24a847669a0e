"""A harmonic-balance solution and what users read off it.

Time is physical: d(t) = c0 + sum_k c_k cos(k w t / q) + s_k sin(k w t / q), t = 0 where the
excitation is T_p sin(w t) (Eq. 7 with the cosine/sine convention of :mod:`fourier`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import fourier
from .equations import Model, numeric_equations
from .measures import series_max_rows
from .residual import HBSettings
from .summary import Regime, ResponseSummary, classify, summarize


@dataclass
class HBMSolution:
    """Coefficients (ndof, 2H+1) at excitation frequency ``omega`` (rad/s), and solver facts."""

    model: Model
    settings: HBSettings
    omega: float
    coefficients: np.ndarray
    converged: bool
    iterations: int
    residual_norm: float
    method: str = ""
    message: str = ""
    note: str = ""

    @property
    def q(self) -> int:
        return self.settings.subharmonic

    @property
    def period(self) -> float:
        """Response period q 2 pi / w."""
        return self.q * 2.0 * np.pi / self.omega

    @property
    def output_coefficients(self) -> np.ndarray:
        """Coefficients of the primary response (the first clearance's relative displacement)."""
        return self.model.output_selector() @ self.coefficients

    def _tau(self, t: np.ndarray) -> np.ndarray:
        return np.asarray(t, dtype=float) * self.omega / self.q

    def evaluate(self, t: np.ndarray, derivative: int = 0, coordinates: bool = False) -> np.ndarray:
        """d(t) (or its time derivative) at times t; all coordinates (ndof, len(t)) if asked."""
        c = self.coefficients if coordinates else self.output_coefficients
        scale = (self.omega / self.q) ** derivative
        return scale * fourier.evaluate(c, self._tau(t), derivative)

    def time_series(self, points: int = 512, periods: float = 1.0,
                    coordinates: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(t, values) uniformly over ``periods`` response periods, endpoint excluded."""
        t = np.arange(int(points)) * (periods * self.period / int(points))
        return t, self.evaluate(t, coordinates=coordinates)

    def state(self, t: float = 0.0) -> np.ndarray:
        """(x, v) of all coordinates at time t, e.g. to start a simulation on this orbit."""
        tt = np.array([t])
        return np.concatenate([self.evaluate(tt, 0, True)[:, 0], self.evaluate(tt, 1, True)[:, 0]])

    # -- summary numbers ------------------------------------------------------------------------
    def extremes(self, coefficients: np.ndarray | None = None) -> tuple[float, float]:
        """(max, min) of the trigonometric polynomial, by the certified search of
        :func:`formulation.measures.series_max_rows` on x and -x. (Its own search, the densest
        sample refined by Newton, missed the global minimum where three nearly equal minima
        compete: 6e-7 off, found by the hypothesis test of tests/test_solution.py.)"""
        c = np.asarray(self.output_coefficients if coefficients is None else coefficients,
                       dtype=float).ravel()
        top = series_max_rows(np.vstack([c, -c]))
        return float(top[0]), float(-top[1])

    def _summary_of(self, c: np.ndarray) -> ResponseSummary:
        amp = fourier.amplitudes(c)
        rms = float(np.sqrt(0.5 * np.sum(amp**2)))  # Parseval, about the mean
        hi, lo = self.extremes(c)
        return summarize(float(c[0]), np.array([hi, lo]), extremes=(hi, lo), rms=rms)

    def summary(self) -> ResponseSummary:
        """mean, max, min, rms about the mean and peak-to-peak of the primary response."""
        return self._summary_of(self.output_coefficients)

    def coordinate_summaries(self) -> list[ResponseSummary]:
        return [self._summary_of(c) for c in self.coefficients]

    def harmonic_amplitudes(self) -> np.ndarray:
        """|X_k|, k = 1..H, harmonics of the base frequency w/q."""
        return fourier.amplitudes(self.output_coefficients)

    def harmonic_db(self) -> np.ndarray:
        """20 log10(|X_k| / |X_q|): relative to the harmonic at the excitation frequency
        (the first harmonic for q = 1, as in Fig. 11)."""
        amp = self.harmonic_amplitudes()
        ref = amp[self.q - 1]
        with np.errstate(divide="ignore"):
            return 20.0 * np.log10(np.where(amp > 0, amp, np.nan) / ref) if ref > 0 else \
                np.full_like(amp, np.nan)

    def subharmonic_content(self) -> float:
        """Share of the oscillation amplitude in harmonics that are not multiples of q."""
        amp = self.harmonic_amplitudes()
        k = np.arange(1, amp.size + 1)
        total = float(np.sum(amp**2))
        return float(np.sqrt(np.sum(amp[k % self.q != 0] ** 2) / total)) if total > 0 else 0.0

    def regime(self) -> Regime | None:
        """Impact regime of the first clearance (the primary response)."""
        regimes = self.clearance_regimes()
        return next(iter(regimes.values())) if regimes else None

    def clearance_regimes(self) -> dict[str, Regime]:
        """Impact regime of every clearance element, by name."""
        return {c.name: classify(self._summary_of(c.selector @ self.coefficients), c.clearance)
                for c in numeric_equations(self.model).couplings}

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: the CLI's ``--json`` keys."""
        s = self.summary()
        regimes = self.clearance_regimes()
        reg = next(iter(regimes.values())) if regimes else None
        db = self.harmonic_db()
        out: dict[str, Any] = {
            "omega_rad_s": self.omega,
            "converged": bool(self.converged),
            "iterations": int(self.iterations),
            "residual_norm": float(self.residual_norm),
            "method": self.method,
            "harmonics": self.settings.harmonics,
            "samples": self.settings.samples,
            "subharmonic": self.q,
            **s.as_dict(),
            "regime": reg.regime if reg else None,
            "mean_stage": reg.mean_stage if reg else None,
            "coefficients": [float(v) for v in self.output_coefficients],
            "harmonic_amplitudes": [float(v) for v in self.harmonic_amplitudes()],
            "harmonic_db": [None if not np.isfinite(v) else float(v) for v in db],
        }
        if len(regimes) > 1:
            out["clearance_regimes"] = {k: r.as_dict() for k, r in regimes.items()}
        if self.model.ndof > 1:
            out["dof_names"] = list(self.model.dof_names)
            out["dof_coefficients"] = self.coefficients.tolist()
            out["dof_summaries"] = [x.as_dict() for x in self.coordinate_summaries()]
        return out


