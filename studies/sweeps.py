"""The two kinds of frequency sweep the studies compare: harmonic-balance curves (continuation
with stability and branch switching) and stepped numerical-simulation sweeps up (NSU) and down
(NSD), each frequency started from the previous frequency's steady state as a slow sine sweep
would be.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from clearance_hbm.branch import FrequencyResponse
from clearance_hbm.frf import FRFOptions, Progress, frequency_response
from continuation.pseudo_arclength import ContinuationOptions
from formulation.equations import Model
from formulation.errors import InputError
from formulation.residual import HBSettings
from simulation.timedomain import SimulationOptions, simulate

#: simulation settings of the sweeps: tight enough that the integrator's error is far below the
#: 1e-4 rad the figures resolve, loose enough that a 40-frequency sweep takes tens of seconds
SWEEP_SIMULATION = SimulationOptions(rtol=1e-9, atol=1e-11, steady_tol=1e-8, record_samples=1024)
QUANTITIES = ("mean", "max", "min", "rms", "p2p")
#: harmonics kept of each simulated steady state (of w / period), for HBM checks at its frequency
COEFFICIENT_HARMONICS = 48


def samples_for(harmonics: int) -> int:
    """AFT samples for H harmonics: the power of two >= 10 (2H+1), at least 64 (N = 256 at
    H = 12, as in the frequency-response defaults)."""
    return max(64, 1 << math.ceil(math.log2(10 * (2 * harmonics + 1))))


def hbm_curve(model: Model, Omega_start: float, Omega_end: float, harmonics: int = 12,
              stability: bool = True, switching: bool = True, subharmonic: int = 1,
              max_step: float | None = None, log: Callable[[str], None] | None = None,
              max_period: int = 4) -> FrequencyResponse:
    """HBM frequency response from Omega_start to Omega_end (Omega = w / w_r) with n_max =
    ``harmonics``; ``log`` receives a progress line every few points."""
    w_r = model.reference_frequency()
    settings = HBSettings(harmonics, samples_for(harmonics), subharmonic)
    cont = ContinuationOptions() if max_step is None else ContinuationOptions(
        max_step=max_step, step=min(ContinuationOptions().step, max_step))
    options = FRFOptions(continuation=cont, stability=stability, branch_switching=switching,
                         max_period=max_period)

    def progress(p: Progress) -> None:
        if log is not None and (p.done or p.total_points % 50 == 0):
            log(f"HBM n_max = {harmonics}: branch {p.branch} (period {p.q}) at Omega "
                f"{p.Omega:.4f}, {p.total_points} points")

    return frequency_response(model, Omega_start * w_r, Omega_end * w_r, settings, options,
                              progress)


@dataclass
class SimulationSweep:
    """Steady states of a stepped sweep; ``period`` is in excitation periods (0: no periodic
    state found within the integration budget; its max/min are then the recorded envelope)."""

    label: str
    Omega: np.ndarray
    period: np.ndarray
    values: dict[str, np.ndarray] = field(default_factory=dict)
    periods_run: np.ndarray | None = None
    seconds: float = 0.0
    #: Fourier coefficients of each steady state's primary output (harmonics of w / period)
    coefficients: list[np.ndarray | None] = field(default_factory=list)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]

    def columns(self) -> dict[str, np.ndarray]:
        return {"sweep": [self.label] * len(self.Omega), "Omega": self.Omega,
                "period": self.period, **self.values}

    @property
    def periodic(self) -> np.ndarray:
        return self.period > 0


def simulation_sweep(model: Model, Omegas: Sequence[float], label: str,
                     options: SimulationOptions = SWEEP_SIMULATION,
                     log: Callable[[str], None] | None = None,
                     initial_state: np.ndarray | None = None) -> SimulationSweep:
    """Simulate at each Omega in the given order, from the previous steady state (rest at the
    first unless ``initial_state``): an up-sweep (NSU) for increasing Omegas, a down-sweep
    (NSD) for decreasing ones."""
    import time

    Omegas = np.asarray(Omegas, dtype=float)
    if Omegas.ndim != 1 or Omegas.size == 0 or not np.all(np.isfinite(Omegas)) \
            or np.any(Omegas <= 0):
        raise InputError("Omegas must be a non-empty list of finite frequencies > 0")
    w_r = model.reference_frequency()
    clock = shown = time.perf_counter()
    state = initial_state
    period = np.zeros(Omegas.size, dtype=int)
    runs = np.zeros(Omegas.size, dtype=int)
    values = {k: np.zeros(Omegas.size) for k in QUANTITIES}
    coefficients: list[np.ndarray | None] = []
    for i, Om in enumerate(Omegas):
        r = simulate(model, float(Om * w_r), state, options=options)
        state = r.state0  # a whole number of excitation periods in: phase 0, as at t = 0
        period[i] = r.period or 0
        runs[i] = r.periods_run
        coefficients.append(r.coefficients(COEFFICIENT_HARMONICS) if r.period else None)
        for k in QUANTITIES:
            values[k][i] = getattr(r.summary, k)
        if log is not None and (time.perf_counter() - shown > 2.0 or i + 1 == Omegas.size):
            shown = time.perf_counter()
            log(f"{label}: Omega {Om:.4f} period {r.period} ({i + 1}/{Omegas.size})")
    return SimulationSweep(label, Omegas, period, values, runs, time.perf_counter() - clock,
                           coefficients)


def up_and_down(model: Model, Omega_lo: float, Omega_hi: float, count: int,
                log: Callable[[str], None] | None = None,
                options: SimulationOptions = SWEEP_SIMULATION) -> tuple[SimulationSweep,
                                                                        SimulationSweep]:
    """NSU and NSD over ``count`` equally spaced frequencies in [Omega_lo, Omega_hi]."""
    grid = np.linspace(Omega_lo, Omega_hi, int(count))
    up = simulation_sweep(model, grid, "NSU", options, log)
    down = simulation_sweep(model, grid[::-1], "NSD", options, log)
    return up, down


def response_columns(response: FrequencyResponse, label: str) -> dict[str, list]:
    """Every point of every branch as CSV columns: curve label, branch, period q, Omega,
    stability (1 stable, 0 unstable, -1 not computed) and the summaries of the primary
    response."""
    cols: dict[str, list] = {k: [] for k in ("curve", "branch", "q", "Omega", "stable",
                                             *QUANTITIES)}
    w_r = response.reference_frequency
    for b in response.branches:
        n = len(b)
        cols["curve"] += [label] * n
        cols["branch"] += [b.index] * n
        cols["q"] += [b.q] * n
        cols["Omega"] += list(b.omega / w_r)
        cols["stable"] += list(b.stable)
        for k in QUANTITIES:
            cols[k] += list(b.column(k))
    return cols


def concat(*tables: dict[str, Sequence]) -> dict[str, list]:
    """Stack column tables row-wise; a column missing from a table is left empty there."""
    keys: list[str] = []
    for t in tables:
        keys += [k for k in t if k not in keys]
    out: dict[str, list] = {k: [] for k in keys}
    for t in tables:
        n = len(next(iter(t.values()))) if t else 0
        for k in keys:
            out[k] += list(t[k]) if k in t else [None] * n
    return out


def hbm_at_sweep(model: Model, sweep: SimulationSweep, harmonics: int = 12
                 ) -> dict[str, np.ndarray]:
    """The HBM solution at every periodic point of a simulation sweep (sdof models), by Newton
    from the simulated orbit's own Fourier coefficients truncated to ``harmonics`` with the
    simulated period as q: the independent check of the HBM curves at the sweep's frequencies.
    Values are NaN where the sweep found no periodic state or Newton did not converge."""
    from clearance_hbm.point import PointOptions, solve_point

    if model.ndof != 1:
        raise InputError("hbm_at_sweep needs a single-degree-of-freedom model")
    w_r = model.reference_frequency()
    out = {k: np.full(sweep.Omega.size, np.nan) for k in (*QUANTITIES, "q")}
    quick = PointOptions(homotopy=None, simulation_guess=False)
    for i, (Om, q, c) in enumerate(zip(sweep.Omega, sweep.period, sweep.coefficients)):
        q = int(q)
        if c is None or q <= 0 or q * harmonics > COEFFICIENT_HARMONICS:
            continue
        settings = HBSettings(q * harmonics,
                              samples_for(q * harmonics), q)
        guess = np.zeros((1, settings.size))
        guess[0] = c[:settings.size]
        sol = solve_point(model, float(Om * w_r), settings, quick, initial=guess)
        if not sol.converged:
            continue
        s = sol.summary()
        for k in QUANTITIES:
            out[k][i] = getattr(s, k)
        out["q"][i] = q
    return out

