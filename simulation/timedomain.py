"""Time-domain simulation of the strong form (Eq. 8): the independent check on harmonic balance.

Every model compiles to (formulation/equations.py)

    M x'' + C x' + K x + sum_e B_e K_e f_e(w_e . x) = T_m + sum_j [A_j cos(j w t) + B_j sin(j w t)],

and the residual r(t) of Eq. (8) is driven to zero pointwise by numerical integration with
scipy's Dormand-Prince pairs (DOP853 by default; RK45 is the 5(4) pair the paper used [24]).

With the exact piecewise law the stage of every clearance is frozen over a segment, so the
right-hand side is linear and smooth there and the high-order pair keeps its accuracy; a segment
ends at a located event on a transition w_e . x = +b_plus or -b_minus, and the next one starts with
the stage the motion enters. f_s is continuous, so the acceleration is the same on both sides of a
transition and no sliding or chattering can occur; only grazing (w_e . v ~ 0 at a transition)
needs care, see :meth:`_System.enter`. A smoothed law (``sharpness`` set) is integrated as it
stands.

The steady state is found from the Poincare map y_k = y(t0 + k T), T = 2 pi / w, by looking for
the smallest p with y_k = y_(k-p); the state is then polished by a Newton step on the p-period
map (whose Jacobian also gives the Floquet multipliers) and one period p T is recorded, with the
extremes located as zero-velocity events rather than read off the sample grid.

The same segment loop can carry the variational equations Phi' = A(t) Phi along (``variational``
in :func:`_run`), which gives the exact Jacobian of the period map that
:mod:`simulation.shooting` uses; see there why Phi needs no jump at a transition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from formulation import fourier
from formulation.equations import Model, numeric_equations
from formulation.errors import InputError, check_finite, check_int, check_positive
from formulation.summary import Regime, ResponseSummary, classify, summarize

METHODS = ("DOP853", "RK45")
_EPS = np.finfo(float).eps


#: a polished p-periodic state counts as q-periodic (q < p) within max(steady_tol, this * rtol)
SHORTER_PERIOD_RTOL = 1e3


@dataclass(frozen=True)
class SimulationOptions:
    """Integrator and steady-state settings (validated when built).

    Parameters
    ----------
    method : "DOP853" (8th order, default) or "RK45" (Dormand-Prince 5(4)).
    rtol, atol : integrator tolerances. ``atol`` is relative to the displacement scale (the
        largest clearance transition; 1 without clearances): the absolute tolerance is atol times
        that scale for displacements and times that scale and w for velocities.
    max_periods : excitation periods to integrate before giving up on a steady state.
    max_period_multiple : the response periods looked for, 1..this many excitation periods.
    steady_tol : relative tolerance of the period-map check |y_k - y_(k-p)| <= tol * scale.
    record_samples : uniform samples per excitation period in the recorded steady period.
    progress : called as ``progress(periods_done, poincare_change)`` every few periods.
    """

    method: str = "DOP853"
    rtol: float = 1e-11
    atol: float = 1e-13
    max_periods: int = 3000
    max_period_multiple: int = 8
    steady_tol: float = 1e-9
    record_samples: int = 2048
    progress: Callable[[int, float], Any] | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InputError(f"method must be one of {', '.join(METHODS)} (got {self.method!r})")
        rtol = check_positive("rtol", self.rtol)
        # scipy silently raises rtol below 100 eps; refuse instead so the setting means what it says
        if not 100 * _EPS <= rtol < 1.0:
            raise InputError(f"rtol must be in [{100 * _EPS:.3g}, 1) (got {rtol:g})")
        object.__setattr__(self, "rtol", rtol)
        object.__setattr__(self, "atol", check_positive("atol", self.atol))
        object.__setattr__(self, "max_periods", check_int("max_periods", self.max_periods, 1))
        object.__setattr__(self, "max_period_multiple",
                           check_int("max_period_multiple", self.max_period_multiple, 1))
        tol = check_positive("steady_tol", self.steady_tol)
        if tol >= 1.0:
            raise InputError(f"steady_tol must be in (0, 1) (got {tol:g})")
        object.__setattr__(self, "steady_tol", tol)
        object.__setattr__(self, "record_samples",
                           check_int("record_samples", self.record_samples, 8))
        if self.progress is not None and not callable(self.progress):
            raise InputError("progress must be a callable (periods_done, change) or None")


# -- the compiled system -----------------------------------------------------------------------

class _System:
    """The model's terms at one excitation frequency, in first-order form y = (x, v)."""

    def __init__(self, model: Model, omega: float, options: SimulationOptions) -> None:
        eq = numeric_equations(model)
        n = self.n = eq.ndof
        self.omega = omega
        self.period = 2.0 * math.pi / omega
        self.options = options
        self.couplings = eq.couplings
        self.exact = [i for i, c in enumerate(eq.couplings) if c.clearance.exact]
        self.smooth = [i for i, c in enumerate(eq.couplings) if not c.clearance.exact]
        # (a one-sided contact's infinite side is no scale; a stop at rest, gap 0, has none)
        bounds = [c.clearance.gap_scale for c in eq.couplings]
        self.xscale = max(bounds) if bounds and max(bounds) > 0.0 else 1.0
        # The state's natural scale D: displacements by the largest transition, velocities by
        # that times w. Phi is integrated as Phi D, whose columns are responses to perturbations
        # of one scale unit and so take the state's own absolute tolerance.
        self.scale = np.concatenate([np.full(n, self.xscale), np.full(n, self.xscale * omega)])
        self.atol = options.atol * self.scale
        self.atol_variational = np.concatenate([self.atol, np.repeat(self.atol, 2 * n)])
        Minv = np.linalg.inv(eq.M)
        self._Minv = Minv
        self._MK = Minv @ eq.K
        self._MC = Minv @ eq.C
        self._mean = np.concatenate([np.zeros(n), Minv @ eq.mean_load])
        self._harm = [(order * omega, np.concatenate([np.zeros(n), Minv @ a]),
                       np.concatenate([np.zeros(n), Minv @ b])) for order, a, b in eq.harmonics]
        self._smooth_terms = [(eq.couplings[i].selector, Minv @ eq.couplings[i].direction
                               * eq.couplings[i].stiffness, eq.couplings[i].clearance)
                              for i in self.smooth]
        self._linear: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}

    def change(self, a: np.ndarray, b: np.ndarray) -> float:
        """Relative distance of two states in max(|dx|, |dv| / w), for the Poincare test."""
        n, w = self.n, self.omega
        size = lambda y: max(np.abs(y[:n]).max(), np.abs(y[n:]).max() / w)
        d = max(np.abs(a[:n] - b[:n]).max(), np.abs(a[n:] - b[n:]).max() / w)
        return float(d / max(size(a), size(b), self.xscale))

    def linear_part(self, stages: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """y' = A y + c + forcing(t) with the exact clearances frozen in ``stages``."""
        if stages not in self._linear:
            n = self.n
            Keff = self._MK.copy()
            c = self._mean.copy()
            for i, s in zip(self.exact, stages):
                cp = self.couplings[i]
                slope, offset = cp.clearance.stage_law(s)
                Bm = self._Minv @ cp.direction * cp.stiffness
                Keff += slope * np.outer(Bm, cp.selector)
                c[n:] -= offset * Bm
            A = np.zeros((2 * n, 2 * n))
            A[:n, n:] = np.eye(n)
            A[n:, :n] = -Keff
            A[n:, n:] = -self._MC
            self._linear[stages] = (A, c)
        return self._linear[stages]

    def rhs(self, stages: tuple[int, ...], variational: bool = False
            ) -> Callable[[float, np.ndarray], np.ndarray]:
        """Right-hand side with the exact clearances frozen in ``stages``.

        With ``variational`` the state is (y, vec(Z)), Z = Phi D (2n x 2n, row-major), and
        Z' = A(t) Z is integrated alongside: A is the frozen stage's constant matrix, minus the
        force slopes of the smoothed clearances at the current state.
        """
        if variational:
            return self._variational_rhs(stages)
        A, c = self.linear_part(stages)
        harm, smooth, n = self._harm, self._smooth_terms, self.n

        def f(t: float, y: np.ndarray) -> np.ndarray:
            dy = A @ y + c
            for w, a, b in harm:
                dy = dy + a * math.cos(w * t) + b * math.sin(w * t)
            for sel, Bm, law in smooth:
                dy[n:] -= Bm * law.force(sel @ y[:n])
            return dy

        return f

    def _variational_rhs(self, stages: tuple[int, ...]
                         ) -> Callable[[float, np.ndarray], np.ndarray]:
        A, c = self.linear_part(stages)
        harm, smooth, n = self._harm, self._smooth_terms, self.n
        m = 2 * n

        def f(t: float, y: np.ndarray) -> np.ndarray:
            z, Z = y[:m], y[m:].reshape(m, m)
            dz = A @ z + c
            dZ = A @ Z
            for w, a, b in harm:
                dz = dz + a * math.cos(w * t) + b * math.sin(w * t)
            for sel, Bm, law in smooth:
                u = sel @ z[:n]
                dz[n:] -= Bm * law.force(u)
                dZ[n:] -= np.outer(Bm, law.slope(u) * (sel @ Z[:n]))
            return np.concatenate([dz, dZ.ravel()])

        return f

    def stages_at(self, y: np.ndarray, t: float) -> tuple[int, ...]:
        """Stages of the exact clearances for the motion leaving state y at time t."""
        laws = [self.couplings[i] for i in self.exact]
        us = [cp.selector @ y[:self.n] for cp in laws]
        stages = tuple(cp.clearance.stage(u) for cp, u in zip(laws, us))
        # On a transition both neighbouring laws give the same force, so any stage will do
        # for the acceleration that enter may need.
        return tuple(self.enter(k, y, t, stages, 1 if u == cp.b_plus else -1)
                     if u in (cp.b_plus, -cp.b_minus) else stages[k]
                     for k, (cp, u) in enumerate(zip(laws, us)))

    def enter(self, k: int, y: np.ndarray, t: float, stages: tuple[int, ...], side: int) -> int:
        """Stage entered by exact clearance k at transition ``side`` (+1: b_plus, -1: -b_minus).

        The sign of w.v decides. When the excursion it would start is shallower than the
        displacement tolerance (u'^2 / 2|u''|: grazing) the sign of the acceleration decides
        instead, which skips a negligible excursion rather than restarting again and again; if
        both vanish, the located event's own crossing (out of the current stage) decides.
        """
        cp = self.couplings[self.exact[k]]
        n = self.n
        du = cp.selector @ y[n:]
        ddu = cp.selector @ self.rhs(stages)(t, y)[n:]
        if du * du <= 2.0 * abs(ddu) * self.atol[0]:
            du = ddu
        if du == 0.0:
            du = side if stages[k] == 0 else -side
        return side if du * side > 0.0 else 0


# -- piecewise integration ---------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Trajectory:
    """Dense output over [t0, t1] made of smooth pieces, one per frozen-stage segment."""

    starts: np.ndarray
    ends: np.ndarray
    pieces: tuple

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """States (2n,) or (2n, len(t)) at time(s) t."""
        scalar = np.ndim(t) == 0
        t = np.atleast_1d(np.asarray(t, dtype=float))
        idx = np.clip(np.searchsorted(self.ends, t, side="left"), 0, len(self.pieces) - 1)
        out = None
        for i in np.unique(idx):
            sel = idx == i
            vals = self.pieces[i](t[sel])
            if out is None:
                out = np.empty((vals.shape[0], t.size))
            out[:, sel] = vals
        return out[:, 0] if scalar else out


@dataclass(frozen=True, eq=False)
class Integration:
    """Outcome of :func:`integrate`.

    ``transitions`` lists (t, coupling index, new stage, state) of every located stage change;
    ``stationary[i]`` holds (times, values) where watch row i has zero velocity, i.e. the
    interior extremes of ``row . x``. ``jacobian`` is d state / d state0 (2n x 2n) when the
    variational equations were integrated, else None.
    """

    state: np.ndarray
    t: float
    n_events: int
    transitions: list
    trajectory: Trajectory | None = None
    stationary: tuple = field(default_factory=tuple)
    jacobian: np.ndarray | None = None


def _event(fun: Callable, terminal: bool, direction: float) -> Callable:
    fun.terminal = terminal
    fun.direction = direction
    return fun


def _transition_events(system: _System, stages: tuple[int, ...], y: np.ndarray
                       ) -> list[tuple[Callable, int, int]]:
    """Terminal events on the boundaries of the current stage: (event, clearance k, side).

    A segment usually starts on a transition, where the event function is zero to within the
    root-finding error, and scipy would then report a spurious root at the start (or, with the
    wrong sign, miss the next true one). So each boundary is moved, by no more than that error
    plus a few ulps, just past the starting point: the start lies strictly inside its stage.
    """
    n, out = system.n, []
    for k, (i, s) in enumerate(zip(system.exact, stages)):
        cp = system.couplings[i]
        w = cp.selector
        u = w @ y[:n]
        slack = 16 * _EPS * max(cp.clearance.gap_scale or system.xscale, abs(u))
        sides = {side for side, _ in cp.clearance.transitions}  # one for a one-sided contact
        if s == 0:
            edges = [(max(cp.b_plus, u + slack), 1.0, 1), (min(-cp.b_minus, u - slack), -1.0, -1)]
        elif s == 1:
            edges = [(min(cp.b_plus, u - slack), -1.0, 1)]
        else:
            edges = [(max(-cp.b_minus, u + slack), 1.0, -1)]
        for edge, direction, side in edges:
            if side in sides:
                out.append((_event(lambda t, y, w=w, e=edge: w @ y[:n] - e, True, direction),
                            k, side))
    return out


def _run(system: _System, y0: np.ndarray, t0: float, t1: float, dense: bool,
         watch: np.ndarray | None, variational: bool = False) -> Integration:
    """Segment loop behind :func:`integrate`: one solve_ivp call per frozen-stage segment.

    With ``variational`` the state transition matrix Phi(t1, t0) is integrated along (see
    :meth:`_System.rhs`) and returned as ``jacobian``; it is carried unchanged from one segment
    into the next (the saltation matrix is the identity, see :mod:`simulation.shooting`). The
    events read only the first 2n entries, so they fire exactly as without it; the dense output,
    if asked for, then holds the augmented state.
    """
    opts, n = system.options, system.n
    m = 2 * n
    atol = system.atol_variational if variational else system.atol
    # Zero velocity of each exact clearance's displacement: an extremum found beyond the current
    # stage means the motion crossed a transition and came back within one step, which the
    # sign-change test on step ends cannot see (see the rescue below).
    rows_c = np.array([system.couplings[i].selector for i in system.exact]).reshape(-1, n)
    rows_w = np.zeros((0, n)) if watch is None else np.atleast_2d(np.asarray(watch, float))
    rows = np.vstack([rows_c, rows_w])
    stat_events = [_event(lambda t, y, r=r: r @ y[n:m], False, 0.0) for r in rows]
    watch_t: list[list] = [[] for _ in rows_w]
    watch_u: list[list] = [[] for _ in rows_w]
    starts, ends, pieces, transitions = [], [], [], []
    t, y = t0, np.array(y0, dtype=float)
    if variational:
        y = np.concatenate([y, np.diag(system.scale).ravel()])  # Z = Phi D, Phi(t0) = I
    stages = system.stages_at(y[:m], t)
    stalled = 0
    while t < t1:
        trans = _transition_events(system, stages, y)
        rhs = system.rhs(stages, variational)
        sol = solve_ivp(rhs, (t, t1), y, method=opts.method, rtol=opts.rtol, atol=atol,
                        events=[e for e, _, _ in trans] + stat_events, dense_output=dense)
        if sol.status < 0:
            raise RuntimeError(f"integration failed at t = {sol.t[-1]:.6g}: {sol.message}")
        t_end, y_end = sol.t[-1], sol.y[:, -1]
        hit = None
        if sol.status == 1:
            hit = next(j for j in range(len(trans)) if sol.t_events[j].size)
        missed = _missed_excursion(system, stages, sol, len(trans), rows_c, t_end, variational)
        if missed is not None:
            t_end, y_end, k, side, sol = missed
            hit = None
        for r in range(len(rows_w)):
            te = sol.t_events[len(trans) + len(rows_c) + r]
            ye = sol.y_events[len(trans) + len(rows_c) + r]
            keep = te <= t_end
            watch_t[r].extend(te[keep])
            watch_u[r].extend(ye[keep][:, :n] @ rows_w[r] if keep.any() else [])
        if dense and t_end > t:
            starts.append(t)
            ends.append(t_end)
            pieces.append(sol.sol)
        if hit is None and missed is None:
            t, y = t1, y_end
            break
        if hit is not None:
            _, k, side = trans[hit]
        stalled = stalled + 1 if t_end - t <= 4 * _EPS * max(1.0, abs(t)) else 0
        if stalled > 4 + 2 * len(system.exact):
            raise RuntimeError(f"event location stalled at t = {t:.12g}: repeated transitions "
                               "at a grazing point")
        t, y = t_end, y_end
        # Phi carries over unchanged: f_s is continuous, so the field is too (saltation = I).
        new = system.enter(k, y[:m], t, stages, side)
        stages = stages[:k] + (new,) + stages[k + 1:]
        transitions.append((t, system.exact[k], new, y[:m]))
    traj = Trajectory(np.array(starts), np.array(ends), tuple(pieces)) if dense and pieces else None
    stationary = tuple((np.array(a), np.array(b)) for a, b in zip(watch_t, watch_u))
    jacobian = y[m:].reshape(m, m) / system.scale if variational else None  # Phi = Z D^-1
    return Integration(y[:m], t, len(transitions), transitions, traj, stationary, jacobian)


def _missed_excursion(system: _System, stages: tuple[int, ...], sol: Any, n_trans: int,
                      rows_c: np.ndarray, t_end: float, variational: bool = False
                      ) -> tuple | None:
    """First transition crossed and re-crossed within one step, located on the dense output.

    Returns (t_cross, state, clearance k, side, sol cut at t_cross) or None.
    """
    # Deeper than the grazing threshold of _System.enter (with margin), or a skipped graze would
    # be "found" again here.
    n, tol = system.n, 4.0 * system.atol[0]
    first = None
    for k, (i, s) in enumerate(zip(system.exact, stages)):
        cp = system.couplings[i]
        for tm, ym in zip(sol.t_events[n_trans + k], sol.y_events[n_trans + k]):
            if tm > t_end or (first is not None and tm >= first[0]):
                break
            u = rows_c[k] @ ym[:n]
            if s in (0, 1) and (u - cp.b_plus) * (1 if s == 0 else -1) > tol:
                first = (tm, k, 1)
                break
            if s in (0, -1) and (u + cp.b_minus) * (-1 if s == 0 else 1) > tol:
                first = (tm, k, -1)
                break
    if first is None:
        return None
    tm, k, side = first
    cp = system.couplings[system.exact[k]]
    b = cp.b_plus if side == 1 else -cp.b_minus
    ia = max(int(np.searchsorted(sol.t, tm, side="right")) - 1, 0)
    ta = sol.t[ia]
    dense = sol.sol
    if dense is None:
        # Every step end lies on the proper side (a sign change there would have fired), so the
        # crossing is inside the step from ta: redo just that step, same size, with dense output.
        tb = sol.t[min(ia + 1, sol.t.size - 1)]
        opts = system.options
        atol = system.atol_variational if variational else system.atol
        dense = solve_ivp(system.rhs(stages, variational), (ta, tb), sol.y[:, ia],
                          method=opts.method, rtol=opts.rtol, atol=atol, first_step=tb - ta,
                          dense_output=True).sol
    g = lambda t: rows_c[k] @ dense(t)[:n] - b
    if g(ta) * g(tm) > 0.0:
        return None  # an excursion the redone step does not reproduce is integrator noise
    tc = brentq(g, ta, tm, xtol=4 * _EPS * max(1.0, abs(tm)), rtol=4 * _EPS)
    return tc, dense(tc), k, side, _Cut(sol, tc)


class _Cut:
    """The parts of a solve_ivp result that :func:`_run` reads, cut at time tc."""

    def __init__(self, sol: Any, tc: float) -> None:
        self.t_events = [te[te <= tc] for te in sol.t_events]
        self.y_events = [ye[te <= tc] for te, ye in zip(sol.t_events, sol.y_events)]
        self.sol = sol.sol


def integrate(model: Model, omega: float, state0: np.ndarray, t0: float, t1: float,
              options: SimulationOptions = SimulationOptions(), *, dense: bool = False,
              watch: np.ndarray | None = None) -> Integration:
    """Integrate the strong form, Eq. (8), of ``model`` from (t0, state0) to t1.

    Parameters
    ----------
    model : any model of formulation.models / formulation.chain.
    omega : excitation angular frequency (rad/s, the model's time unit).
    state0 : (x, v) at t0, shape (2 n,).
    t0, t1 : interval, t1 > t0.
    options : integrator settings; the steady-state fields are not used here.
    dense : also return a :class:`Trajectory` (piecewise dense output) over [t0, t1].
    watch : rows r (m, n) whose extremes of r . x should be located (zeros of r . v).

    Returns
    -------
    Integration with the final state, the located transitions and the optional dense output.
    """
    omega, y0 = _prepare(model, omega, state0, options)
    t0, t1 = check_finite("t0", t0), check_finite("t1", t1)
    if not t1 > t0:
        raise InputError(f"t1 must be > t0 (got t0 = {t0:g}, t1 = {t1:g})")
    system = _System(model, omega, options)
    if watch is not None:
        watch = np.atleast_2d(np.asarray(watch, dtype=float))
        if watch.ndim != 2 or watch.shape[1] != system.n:
            raise InputError(f"watch rows must have {system.n} entries (got shape {watch.shape})")
    return _run(system, y0, t0, t1, dense, watch)


def _prepare(model: Model, omega: float, state: np.ndarray | None,
             options: SimulationOptions) -> tuple[float, np.ndarray]:
    if not isinstance(options, SimulationOptions):
        raise InputError("options must be a SimulationOptions")
    omega = check_positive("omega", omega)
    n = int(model.ndof)
    if state is None:
        return omega, np.zeros(2 * n)
    y = np.asarray(state, dtype=float).ravel()
    if y.shape != (2 * n,) or not np.all(np.isfinite(y)):
        raise InputError(f"initial state must be 2 n = {2 * n} finite numbers (x then v) "
                         f"(got shape {np.shape(state)})")
    return omega, y


# -- steady state ------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Steady periodic response found by :func:`simulate`.

    ``t``, ``x``, ``v`` and ``output`` sample the recorded period uniformly (``record_samples``
    per excitation period, end point excluded), starting at ``t0`` with state ``state0`` =
    (x, v), a whole number of excitation periods after the simulation's start, so that the phase
    matches a harmonic-balance solution written in the same time origin. ``period`` is in
    excitation periods (None if no periodic state was found; then ``max_period_multiple``
    periods are recorded so that the envelope can still be inspected). ``poincare_change`` is
    the relative mismatch |y(t0 + p T) - y(t0)| of ``state0``; ``multipliers`` are the Floquet
    multipliers of the orbit (from the finite-difference Jacobian of the p-period map; all inside
    the unit circle for a stable orbit), None if no orbit was found.
    """

    omega: float
    period: int | None
    converged: bool
    periods_run: int
    message: str
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    output: np.ndarray
    t0: float
    state0: np.ndarray
    summary: ResponseSummary
    regime: Regime | None
    coordinate_summaries: list[ResponseSummary]
    n_events: int
    poincare_change: float
    multipliers: np.ndarray | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary of the primary output."""
        s = self.summary
        return {"omega": float(self.omega), "period": self.period, "converged": self.converged,
                "periods_run": self.periods_run, "message": self.message,
                "mean": s.mean, "max": s.max, "min": s.min, "rms": s.rms, "p2p": s.p2p,
                "regime": None if self.regime is None else self.regime.regime,
                "mean_stage": None if self.regime is None else self.regime.mean_stage}

    def coefficients(self, harmonics: int = 12) -> np.ndarray:
        """Fourier coefficients [c0, c1, s1, ..., cH, sH] of the recorded primary output, in
        harmonics of w / period (the harmonic-balance convention with q = the detected period,
        time measured from ``t0``), so that they compare directly with an HBM solution."""
        harmonics = check_int("harmonics", harmonics, 1)
        if self.output.size < 2 * harmonics + 1:
            raise InputError(f"harmonics must be <= {(self.output.size - 1) // 2} for "
                             f"{self.output.size} recorded samples (got {harmonics})")
        return fourier.project(self.output, harmonics)


def simulate(model: Model, omega: float, initial_state: np.ndarray | None = None,
             t0: float = 0.0, options: SimulationOptions = SimulationOptions()) -> SimulationResult:
    """Integrate Eq. (8) period by period until the response is periodic, then record a period.

    Parameters
    ----------
    model : any model of formulation.models / formulation.chain.
    omega : excitation angular frequency in rad/s (T = 2 pi / omega).
    initial_state : (x, v) at t0; zeros by default.
    t0 : start time (the excitation phase is that of the model at t0).
    options : see :class:`SimulationOptions`.

    The Poincare states y_k = y(t0 + k T) are compared in the scaled norm max(|dx|, |dv| / w)
    relative to the larger of the states' norms and the displacement scale (largest transition).
    A period p T is accepted when |y_k - y_(k-p)| <= steady_tol * scale holds twice in a row for
    the smallest such p. What is left of the transient (about steady_tol / (1 - |mu|) for a
    leading Floquet multiplier mu, i.e. much more than steady_tol when the damping is light) is
    then removed by one Newton step on the p-period map, with its Jacobian from finite
    differences; the step is kept only if it reduces the mismatch. A transient whose free
    oscillation nearly repeats after p periods (multiplier ~ |mu| e^(2 pi i m / p)) dies out
    faster in the p-period differences than in the 1-period ones, so p can be accepted first for
    an orbit of a shorter period; the orbit's own period is therefore read off the polished
    state, as the first q <= p with y(t0 + q T) = y(t0).
    """
    omega, y = _prepare(model, omega, initial_state, options)
    t0 = check_finite("t0", t0)
    system = _System(model, omega, options)
    T, P, tol = system.period, options.max_period_multiple, options.steady_tol
    history = [y]
    n_events, period, change, k = 0, None, math.inf, 0
    last: dict[int, float] = {}
    while k < options.max_periods:
        step = _run(system, y, t0 + k * T, t0 + (k + 1) * T, False, None)
        y, k = step.state, k + 1
        n_events += step.n_events
        history.append(y)
        del history[:-(P + 1)]
        change = math.inf
        for p in range(1, min(P, k) + 1):
            d, prev = system.change(history[-1], history[-1 - p]), last.get(p, math.inf)
            last[p] = d
            change = min(change, d)
            if period is None and d <= tol and prev <= tol:
                period = p
        if options.progress is not None and (k % 10 == 0 or period is not None
                                             or k == options.max_periods):
            options.progress(k, change)
        if period is not None:
            break
    converged = period is not None
    p = period if converged else P
    ts = t0 + k * T
    multipliers = None
    if converged:
        y, change, multipliers = _polish(system, y, ts, p, change)
        # The polished state is a fixed point of the integrated p-period map, which is not the
        # p-th power of the integrated 1-period map: their difference (the integration error,
        # ~rtol) is amplified by 1 / |1 + mu| next to a period doubling, so a period-1 orbit
        # can miss tol on the 1-period check. A genuine longer period repeats far worse.
        q = _shortest_period(system, y, ts, p, max(tol, SHORTER_PERIOD_RTOL * options.rtol))
        if q < p:
            period = p = q
            y, change, multipliers = _polish(system, y, ts, p, change)
        message = f"periodic steady state of period {p} T reached after {k} excitation periods"
        top = float(np.abs(multipliers).max())
        if top > 1.0 + 1e-6:
            message += (f"; the orbit is unstable (largest |Floquet multiplier| {top:.4g}): the "
                        "start must have been on it")
    else:
        message = (f"no periodic steady state detected within {k} excitation periods (periods "
                   f"1..{P} T checked, smallest relative Poincare change {change:.3g} > "
                   f"{tol:g}): quasi-periodic or chaotic response, or a slow transient")
    return _record(model, system, y, ts, p, options, period, converged, k, message,
                   n_events, change, multipliers)


def _shortest_period(system: _System, y: np.ndarray, ts: float, p: int, tol: float) -> int:
    """Smallest q <= p after which the (polished) state y repeats."""
    z, T = y, system.period
    for q in range(1, p):
        z = _run(system, z, ts + (q - 1) * T, ts + q * T, False, None).state
        if system.change(z, y) <= tol:
            return q
    return p


def _polish(system: _System, y: np.ndarray, ts: float, p: int, change: float
            ) -> tuple[np.ndarray, float, np.ndarray]:
    """One Newton step on y -> y(ts + p T) towards its fixed point.

    Returns (state, relative mismatch, Floquet multipliers = eigenvalues of the map's Jacobian).
    """
    n, end = system.n, ts + p * system.period
    pmap = lambda z: _run(system, z, ts, end, False, None).state
    fy = pmap(y)
    before = system.change(fy, y)
    scale = max(np.abs(y[:n]).max(), np.abs(y[n:]).max() / system.omega, system.xscale)
    h = 1e-6 * scale * np.concatenate([np.ones(n), np.full(n, system.omega)])
    J = np.column_stack([(pmap(y + h[i] * e) - fy) / h[i] for i, e in enumerate(np.eye(2 * n))])
    multipliers = np.linalg.eigvals(J)
    try:
        z = y + np.linalg.solve(np.eye(2 * n) - J, fy - y)
    except np.linalg.LinAlgError:
        return y, change, multipliers
    after = system.change(pmap(z), z)
    return (z, after, multipliers) if after < before else (y, change, multipliers)


@dataclass(frozen=True, eq=False)
class _Orbit:
    """One recorded stretch of motion: uniform samples, summaries with located extremes."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    output: np.ndarray
    summary: ResponseSummary
    coordinate_summaries: list[ResponseSummary]
    regime: Regime | None
    n_events: int
    trajectory: Trajectory | None


def _record_orbit(model: Model, system: _System, y: np.ndarray, ts: float, p: int,
                  samples: int) -> _Orbit:
    """Integrate p excitation periods from (ts, y) with dense output and summarise them.

    ``samples`` uniform samples per excitation period (end point excluded). The extremes of the
    primary output and of every coordinate are the located zero-velocity events (and the
    samples), not the sample grid's maxima, so that they do not depend on ``samples``.
    """
    n, T = system.n, system.period
    out_row = np.asarray(model.output_selector(), dtype=float).reshape(n)
    watch = np.vstack([out_row, np.eye(n)])
    run = _run(system, y, ts, ts + p * T, True, watch)
    N = samples * p
    t = ts + np.arange(N) * (p * T / N)
    Y = run.trajectory(t)
    x, v = Y[:n], Y[n:]

    def summary(values: np.ndarray, stationary: tuple) -> ResponseSummary:
        _, ext = stationary
        cands = np.concatenate([values, ext]) if ext.size else values
        # The rectangle rule on a periodic signal errs by O(h^4) here, as the first jump is in
        # the third derivative (f_s is continuous, its slope is not): ~1e-12 at 2048 samples.
        return summarize(values.mean(), values, extremes=(float(cands.max()), float(cands.min())))

    main = summary(out_row @ x, run.stationary[0])
    coords = [summary(x[i], run.stationary[1 + i]) for i in range(n)]
    regime = classify(main, system.couplings[0].clearance) if system.couplings else None
    return _Orbit(t, x, v, out_row @ x, main, coords, regime, run.n_events, run.trajectory)


def _record(model: Model, system: _System, y: np.ndarray, ts: float, p: int,
            options: SimulationOptions, period: int | None, converged: bool, k: int,
            message: str, n_events: int, change: float,
            multipliers: np.ndarray | None = None) -> SimulationResult:
    o = _record_orbit(model, system, y, ts, p, options.record_samples)
    return SimulationResult(system.omega, period, converged, k, message, o.t, o.x, o.v, o.output,
                            ts, y, o.summary, o.regime, o.coordinate_summaries,
                            n_events + o.n_events, change, multipliers)
