"""The epigraph NLP over the tracked items of one round, solved by CasADi's ``nlpsol``.

With z in [0, 1]^n the scaled design (mu = lower + z (upper - lower)) and t the level,

    minimise     t / T
    subject to   (J_k(mu) - t) / T <= 0                for every tracked objective item k
                 s_j (g_i(mu) - limit_j) / S_j <= 0     for every tracked item i of constraint j

(s_j = +1 for <=, -1 for >=; T, S_j scales). The highest peak max_k J_k is not smooth where two
peaks are equally high; its epigraph is, and at the optimum several rows are active together.
In the elastic form (``elastic=True``: the least violation when no design is feasible) the
objective rows are dropped and t bounds the constraint rows instead.

All rows are one :class:`casadi.Callback` of x = [z, t]: its evaluation moves every track to the
design (:mod:`optimisation.tracks`, Newton warm-started from the nearest solved design) and its
Jacobian is a second Callback returning the tracks' exact gradients (the adjoints of the peak
conditions; no finite differences). The NLP has no exact Hessian (that would need second-order
adjoints of the peak systems): IPOPT runs with its limited-memory quasi-Newton Hessian,
sqpmethod with its limited-memory BFGS. A maximum that cannot be solved at a trial design keeps
its nearest solved value with zero gradient, a point at a fixed frequency whose solution has
gone counts as met (:meth:`optimisation.tracks.Track.evaluate`); the next full response
decides whether anything replaces them. The level t is bounded below by 0 for the measures
that cannot be negative.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import casadi as ca
import numpy as np

from .problem import DesignProblem
from .scan import OBJECTIVE, Item, constraint_scale
from .tracks import values_and_gradients

SOLVERS = ("ipopt", "sqpmethod")


@dataclass
class RoundResult:
    """What one NLP round returned."""

    z: np.ndarray
    t: float
    success: bool
    status: str
    iterations: int
    multipliers: np.ndarray  # of the rows (scaled)
    rows: list[Item]
    iterates: list[tuple[np.ndarray, float, float]] = field(default_factory=list)
    evaluations: int = 0


class _Rows(ca.Callback):
    """x = [z, t] -> the scaled rows (``jacobian`` False, with this class's Jacobian as its
    own) or their Jacobian (True); both from :meth:`Epigraph.evaluate`."""

    def __init__(self, epigraph: "Epigraph", jacobian: bool = False) -> None:
        ca.Callback.__init__(self)
        self.epigraph, self.is_jacobian = epigraph, jacobian
        # kept alive: CasADi holds only a reference
        self.jac = None if jacobian else _Rows(epigraph, jacobian=True)
        self.construct("epigraph_rows_jacobian" if jacobian else "epigraph_rows", {})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.epigraph.nx, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.epigraph.m, self.epigraph.nx if self.is_jacobian else 1)

    def eval(self, arg: list) -> list:
        return [self.epigraph.evaluate(np.asarray(arg[0], float).ravel())[int(self.is_jacobian)]]

    def has_jacobian(self) -> bool:
        return not self.is_jacobian

    def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> ca.Function:
        x = ca.MX.sym("x", self.epigraph.nx)
        out = ca.MX.sym("out", ca.Sparsity(self.epigraph.m, 1))  # nominal output, not used
        return ca.Function(name, [x, out], [self.jac(x)], inames, onames, opts)


class _Iterations(ca.Callback):
    """nlpsol's iteration callback: records each accepted iterate."""

    def __init__(self, nx: int, ng: int, record: Callable) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng, self.record = nx, ng, record
        self.construct("iterations", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg: list) -> list:
        self.record(np.asarray(arg[0], float).ravel(), np.asarray(arg[2], float).ravel())
        return [0]


class Epigraph:
    """The rows of one round over ``items`` (each with a live track)."""

    def __init__(self, problem: DesignProblem, items: Sequence[Item], level_scale: float,
                 elastic: bool = False) -> None:
        self.problem = problem
        self.elastic = elastic
        self.items = [it for it in items if it.track is not None and
                      not (elastic and it.role == OBJECTIVE)]
        self.tracks = [it.track for it in self.items]
        self.n = len(problem.variables)
        self.nx = self.n + 1
        self.m = len(self.items)
        self.T = level_scale
        self.sign = np.array([1.0 if it.role == OBJECTIVE else
                              problem.constraints[it.role].sign for it in self.items])
        self.limit = np.array([0.0 if it.role == OBJECTIVE else
                               problem.constraints[it.role].limit for it in self.items])
        self.scale = np.array([level_scale if it.role == OBJECTIVE else
                               constraint_scale(problem.constraints[it.role])
                               for it in self.items])
        self.is_objective = np.array([it.role == OBJECTIVE for it in self.items], bool)
        self._cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self.evaluations = 0

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, d rows / dx) at x = [z, t]."""
        key = x.tobytes()
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        self.evaluations += 1
        z, t = np.clip(x[: self.n], 0.0, 1.0), float(x[self.n])
        mu = self.problem.mu(z)
        v, D, ok = values_and_gradients(self.tracks, mu)
        Dz = D * (self.problem.upper - self.problem.lower)
        rows = self.sign * (v - self.limit) / self.scale
        jac = np.zeros((self.m, self.nx))
        jac[:, : self.n] = (self.sign / self.scale)[:, None] * Dz
        if self.elastic:
            rows = rows - t
            jac[:, self.n] = -1.0
        else:
            rows = np.where(self.is_objective, (v - t) / self.T, rows)
            jac[self.is_objective, self.n] = -1.0 / self.T
        rows[~ok] = -1.0  # a point whose solution has gone (a fold passed it): met
        jac[~ok] = 0.0
        if len(self._cache) > 256:
            self._cache.clear()
        self._cache[key] = (rows, jac)
        return rows, jac

    def solve(self, z0: np.ndarray, t0: float, solver: str = "ipopt", max_iter: int = 60,
              tol: float = 1e-8, box: tuple[np.ndarray, np.ndarray] | None = None
              ) -> RoundResult:
        """One NLP from (z0, t0), z inside ``box`` (the round's trust region; default the
        whole design box [0, 1]^n)."""
        iterates: list[tuple[np.ndarray, float, float]] = []

        def record(x: np.ndarray, g: np.ndarray) -> None:
            iterates.append((self.problem.mu(np.clip(x[: self.n], 0, 1)), float(x[self.n]),
                             float(np.max(g, initial=-np.inf))))

        rows = _Rows(self)
        x = ca.MX.sym("x", self.nx)
        f = x[self.n] if self.elastic else x[self.n] / self.T
        nlp = {"x": x, "f": f, "g": rows(x)}
        it_cb = _Iterations(self.nx, self.m, record)
        if solver == "ipopt":
            opts = {"print_time": False, "iteration_callback": it_cb,
                    "ipopt.print_level": 0, "ipopt.sb": "yes",
                    "ipopt.hessian_approximation": "limited-memory",
                    "ipopt.max_iter": max_iter, "ipopt.tol": tol,
                    "ipopt.acceptable_tol": 1e3 * tol, "ipopt.acceptable_iter": 4,
                    # never evaluate outside the bounds (a bound can be the model's domain
                    # edge, alpha = 0)
                    "ipopt.bound_relax_factor": 0.0, "ipopt.honor_original_bounds": "yes"}
        elif solver == "sqpmethod":
            opts = {"print_time": False, "iteration_callback": it_cb,
                    "qpsol": "qrqp", "qpsol_options": {"print_iter": False,
                                                       "print_header": False,
                                                       "error_on_fail": False},
                    "hessian_approximation": "limited-memory", "max_iter": max_iter,
                    "tol_pr": tol, "tol_du": tol, "print_header": False,
                    "print_iteration": False, "print_status": False}
        else:
            raise ValueError(f"solver must be one of {', '.join(SOLVERS)}")
        S = ca.nlpsol("epigraph", solver, nlp, opts)
        lo, hi = (np.zeros(self.n), np.ones(self.n)) if box is None else box
        kind = self.problem.objective.partition("@")[0].partition(":")[0].strip().lower()
        floor = 0.0 if kind in ("p2p", "rms", "max_abs", "torque_p2p", "harmonic") and \
            not self.elastic else -np.inf
        lbx = np.append(lo, floor)
        ubx = np.append(hi, np.inf)
        x0 = np.append(np.clip(z0, lo, hi), t0)
        out = S(x0=x0, lbx=lbx, ubx=ubx, lbg=-np.inf, ubg=0.0)
        stats = S.stats()
        xs = np.asarray(out["x"], float).ravel()
        return RoundResult(np.clip(xs[: self.n], 0.0, 1.0), float(xs[self.n]),
                           bool(stats.get("success", False)),
                           str(stats.get("return_status", "")),
                           int(stats.get("iter_count", len(iterates))),
                           np.asarray(out["lam_g"], float).ravel(), self.items, iterates,
                           self.evaluations)
