"""A general torsional chain: inertias joined by linear springs, clearances and viscous dampers.

Each connection joins inertia ``i`` to inertia ``j`` or to the ground (``j = None``); its relative
displacement is u = th_i - th_j and its torque acts with + on i and - on j, so the absolute
equations are

    diag(J) th'' + sum_c B_c (c_c B_c' th' + k_c B_c' th) + sum_e B_e K_e f_e(B_e' th) = T(t),

B = e_i - e_j. A chain with no connection to the ground is semi-definite (Eq. 4); its rigid-body
mode is removed as in Section 2.1 by the relative coordinates r_i = th_i - th_(i+1): with
th = 1 th_c + S r, P S = I, J' S = 0 (S is mass-weighted, so the rigid-body equation decouples)
the reduced equations are S' M S r'' + ... = S' T. For two inertias this is exactly Eq. (5).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Union

import casadi as ca
import numpy as np
import scipy.linalg

from .clearance import Clearance
from .equations import Coupling, Equations
from .errors import InputError, check_nonnegative, check_positive
from .excitation import Excitation


@dataclass(frozen=True)
class Spring:
    """Linear torsional spring k between inertias i and j (None: ground)."""

    i: int
    j: int | None
    k: float
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "k", check_positive(
            f"spring {self.name + ' ' if self.name else ''}k", self.k))


@dataclass(frozen=True)
class Damper:
    """Viscous damper c between inertias i and j (None: ground)."""

    i: int
    j: int | None
    c: float
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "c", check_nonnegative(
            f"damper {self.name + ' ' if self.name else ''}c", self.c))


@dataclass(frozen=True)
class ClearanceSpring:
    """Clearance element K f_s(u) (Eq. 1) between inertias i and j (None: ground); with a
    one-sided law (one gap inf, :class:`~formulation.clearance.Clearance`) it is a stop, whose
    parameters are K, alpha and the finite gap only."""

    i: int
    j: int | None
    K: float
    clearance: Clearance
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", check_positive(
            f"clearance {self.name + ' ' if self.name else ''}K", self.K))
        if not isinstance(self.clearance, Clearance):
            raise InputError(f"clearance {self.name}: clearance must be a Clearance")


@dataclass(frozen=True)
class Torque:
    """External torque (mean plus harmonics) on inertia ``at``."""

    at: int
    excitation: Excitation
    name: str = ""


Connection = Union[Spring, Damper, ClearanceSpring]
_PREFIX = {Spring: "spring", Damper: "damper", ClearanceSpring: "clearance", Torque: "torque"}


@dataclass(frozen=True)
class TorsionalChain:
    """Inertias, connections and torques; validated when built. See the module docstring."""

    inertias: tuple[float, ...]
    connections: tuple[Connection, ...] = ()
    torques: tuple[Torque, ...] = ()
    inertia_names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        n = len(self.inertias)
        if n < 1:
            raise InputError("a chain needs at least one inertia")
        names = self.inertia_names or tuple(f"J{i}" for i in range(n))
        if len(names) != n:
            raise InputError(f"inertia_names has {len(names)} names for {n} inertias")
        object.__setattr__(self, "inertia_names", tuple(names))
        object.__setattr__(self, "inertias", tuple(
            check_positive(f"inertia {names[i]}", v) for i, v in enumerate(self.inertias)))
        object.__setattr__(self, "connections", tuple(self._named(self.connections)))
        object.__setattr__(self, "torques", tuple(self._named(self.torques)))
        used = list(names) + [e.name for e in self.connections + self.torques]
        dupes = sorted({x for x in used if used.count(x) > 1})
        if dupes:
            raise InputError(f"element names must be unique (repeated: {', '.join(dupes)})")
        for e in self.connections:
            for end in (e.i, e.j):
                if end is not None and not (isinstance(end, int) and 0 <= end < n):
                    raise InputError(f"{e.name}: inertia index must be in 0..{n - 1} or ground "
                                     f"(got {end!r})")
            if e.i == e.j:
                raise InputError(f"{e.name}: connects inertia {e.i} to itself")
        for t in self.torques:
            if not (isinstance(t.at, int) and 0 <= t.at < n):
                raise InputError(f"{t.name}: inertia index must be in 0..{n - 1} (got {t.at!r})")
        self._check_connected()

    @staticmethod
    def _named(elements: tuple) -> list:
        counts: dict[str, int] = {}
        out = []
        for e in elements:
            prefix = _PREFIX[type(e)]
            k = counts.get(prefix, 0)
            counts[prefix] = k + 1
            out.append(e if e.name else replace(e, name=f"{prefix}{k}"))
        return out

    def _check_connected(self) -> None:
        # Without a stiffness path every inertia would carry a free rigid-body mode of its own.
        n = len(self.inertias)
        parent = list(range(n + 1))  # node n is the ground

        def find(a: int) -> int:
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        for e in self.connections:
            if isinstance(e, Damper):
                continue
            parent[find(e.i)] = find(n if e.j is None else e.j)
        roots = {find(i) for i in range(n)}
        if len(roots) > 1:
            raise InputError("every inertia must be joined to the others by springs or clearances")

    # -- coordinates ----------------------------------------------------------------------------
    @property
    def grounded(self) -> bool:
        return any(e.j is None for e in self.connections)

    @property
    def ndof(self) -> int:
        n = len(self.inertias)
        return n if self.grounded else n - 1

    @property
    def dof_names(self) -> tuple[str, ...]:
        names = self.inertia_names
        if self.grounded:
            return names
        return tuple(f"{names[i]}-{names[i + 1]}" for i in range(len(names) - 1))

    @property
    def clearances(self) -> tuple[ClearanceSpring, ...]:
        return tuple(e for e in self.connections if isinstance(e, ClearanceSpring))

    def _incidence(self, e: Connection | Torque) -> np.ndarray:
        n = len(self.inertias)
        v = np.zeros(n)
        if isinstance(e, Torque):
            v[e.at] = 1.0
            return v
        v[e.i] += 1.0
        if e.j is not None:
            v[e.j] -= 1.0
        return v

    def _difference(self) -> np.ndarray:
        n = len(self.inertias)
        P = np.zeros((n - 1, n))
        for i in range(n - 1):
            P[i, i], P[i, i + 1] = 1.0, -1.0
        return P

    def relative_basis(self) -> np.ndarray:
        """S (n x ndof) of th = 1 th_c + S r for the chain's coordinates r (identity when
        grounded): absolute angles, velocities and accelerations follow from r by it, plus the
        rigid-body part th_c'' = (sum of torques) / (sum of inertias)."""
        n = len(self.inertias)
        if self.grounded:
            return np.eye(n)
        A = np.vstack([self._difference(), np.asarray(self.inertias, dtype=float)[None, :]])
        return np.linalg.solve(A, np.eye(n)[:, : n - 1])

    def selector(self, e: Connection) -> np.ndarray:
        """Row w with u_e = w . x in the chain's coordinates (numeric for both kinds)."""
        B = self._incidence(e)
        if self.grounded:
            return B
        # B is orthogonal to the rigid-body mode, so B = P' c and u = B' th = c' r.
        c, *_ = np.linalg.lstsq(self._difference().T, B, rcond=None)
        return c

    def output_selector(self) -> np.ndarray:
        clr = self.clearances
        if clr:
            return self.selector(clr[0])
        out = np.zeros(self.ndof)
        out[0] = 1.0
        return out

    # -- parameters -----------------------------------------------------------------------------
    def parameters(self) -> dict[str, float]:
        values = {name: j for name, j in zip(self.inertia_names, self.inertias)}
        for e in self.connections:
            if isinstance(e, Spring):
                values[f"{e.name}.k"] = e.k
            elif isinstance(e, Damper):
                values[f"{e.name}.c"] = e.c
            else:
                values[f"{e.name}.K"] = e.K
                for key, v in e.clearance.parameter_values().items():
                    values[f"{e.name}.{key}"] = v
        for t in self.torques:
            for key, v in t.excitation.parameter_values().items():
                values[f"{t.name}.{key}"] = v
        return values

    def structure_key(self) -> tuple:
        conns = tuple(
            (type(e).__name__, e.i, e.j,
             e.clearance.structure() if isinstance(e, ClearanceSpring) else None)
            for e in self.connections)
        torques = tuple((t.at, t.excitation.orders) for t in self.torques)
        return ("chain", len(self.inertias), conns, torques)

    def with_parameters(self, **values: float) -> "TorsionalChain":
        unknown = set(values) - set(self.parameters())
        if unknown:
            raise InputError(f"unknown parameter(s) {', '.join(sorted(unknown))}; "
                             f"this model has {', '.join(self.parameters())}")
        inertias = tuple(values.get(n, j) for n, j in zip(self.inertia_names, self.inertias))

        def own(name: str) -> dict[str, float]:
            pre = name + "."
            return {k[len(pre):]: v for k, v in values.items() if k.startswith(pre)}

        conns = []
        for e in self.connections:
            mine = own(e.name)
            if isinstance(e, Spring):
                conns.append(replace(e, k=mine.get("k", e.k)))
            elif isinstance(e, Damper):
                conns.append(replace(e, c=mine.get("c", e.c)))
            else:
                K = mine.pop("K", e.K)
                conns.append(replace(e, K=K, clearance=e.clearance.with_values(mine)))
        torques = [replace(t, excitation=t.excitation.with_values(own(t.name)))
                   for t in self.torques]
        return replace(self, inertias=inertias, connections=tuple(conns), torques=tuple(torques))

    # -- equations ------------------------------------------------------------------------------
    def equations(self, p: Mapping[str, Any]) -> Equations:
        n = len(self.inertias)
        J = ca.vertcat(*[p[name] for name in self.inertia_names])
        if self.grounded:
            S = ca.MX.eye(n)
        else:
            P = ca.DM(self._difference())
            A = ca.vertcat(P, J.T)
            S = ca.solve(A, ca.DM(np.eye(n)[:, : n - 1]))
        M = ca.mtimes([S.T, ca.diag(J), S])
        Cf = ca.MX.zeros(n, n)
        Kf = ca.MX.zeros(n, n)
        couplings = []
        for e in self.connections:
            B = ca.DM(self._incidence(e))
            BB = ca.mtimes(B, B.T)
            if isinstance(e, Spring):
                Kf = Kf + p[f"{e.name}.k"] * BB
            elif isinstance(e, Damper):
                Cf = Cf + p[f"{e.name}.c"] * BB
            else:
                alpha, bp, bm = e.clearance.symbolic_law(p, prefix=f"{e.name}.")
                couplings.append(Coupling(e.clearance, self.selector(e), ca.mtimes(S.T, B),
                                          p[f"{e.name}.K"], alpha, bp, bm, e.name))
        mean = ca.MX.zeros(n, 1)
        harmonic: dict[int, list] = {}
        for t in self.torques:
            B = ca.DM(self._incidence(t))
            tm, terms = t.excitation.symbolic_terms(p, mean=f"{t.name}.Tm", amp=f"{t.name}.Tp",
                                                    phase=f"{t.name}.phi")
            mean = mean + tm * B
            for order, a, b in terms:
                acc = harmonic.setdefault(order, [ca.MX.zeros(n, 1), ca.MX.zeros(n, 1)])
                acc[0] = acc[0] + a * B
                acc[1] = acc[1] + b * B
        harmonics = tuple((order, ca.mtimes(S.T, a), ca.mtimes(S.T, b))
                          for order, (a, b) in sorted(harmonic.items()))
        return Equations(M=M, C=ca.mtimes([S.T, Cf, S]), K=ca.mtimes([S.T, Kf, S]),
                         couplings=tuple(couplings), mean_load=ca.mtimes(S.T, mean),
                         harmonics=harmonics)

    def reference_frequency(self) -> float:
        """Lowest natural frequency with every clearance in its second stage (slope 1).

        For one inertia on a clearance this is sqrt(K/I), the paper's w_r.
        """
        from .equations import numeric_equations

        eq = numeric_equations(self)
        K = eq.K.copy()
        for c in eq.couplings:
            K += c.stiffness * np.outer(c.direction, c.selector)
        lam = scipy.linalg.eigvals(K, eq.M)
        lam = np.sort(np.abs(lam.real))
        return float(np.sqrt(lam[0]))
