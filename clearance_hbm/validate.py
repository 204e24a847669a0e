"""Re-check saved branch points in the time domain: shooting (Newton on the period map with the
variational equations, :mod:`simulation.shooting`) from each sampled harmonic-balance state, and
comparison of max/min/mean and of the curve's stability with the monodromy matrix's multipliers.

The comparison is with an independent method: the orbit comes from integrating the strong form
(Eq. 8), not from the harmonic balance; only its starting guess does. Besides the multipliers the
curve stored (Hill's, or the orbit monodromy's where the stability screen let it stand in), both
stability methods are computed afresh at every checked point and reported against shooting:
Hill's full eigenproblem (Eqs. 25-27, with its Liouville check) and the monodromy of the HBM
orbit (:mod:`formulation.monodromy`). Pass or fail is the stored verdict's; the two methods'
disagreements with shooting are counted beside it. The orbit monodromy's estimate of its own
error from the truncation (``uncertainty``, first order in the crossing times) says where its
largest |mu| is resolved to RESOLVED, and the table's last line compares it with shooting's
there (measured on 350 points of ten curves: within 8.4e-4 at 117 of the 118 points estimated
to 1e-3 or better, the exception a fold point of the 10-inertia chain; formulation.monodromy).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from formulation.errors import InputError, check_int, check_positive
from formulation.monodromy import solution_monodromy
from formulation.solution import HBMSolution
from simulation.shooting import ShootingOptions, shoot

from .branch import FrequencyResponse
from .frf import HILL_LIMIT, LIOUVILLE_TOL
from .stability import hill_floquet

#: |max multiplier| this close to 1 makes stability ill-conditioned: such points are reported
#: but not counted when the two methods disagree
NEAR_CRITICAL = 0.02
#: the orbit monodromy's largest |mu| counts as resolved where its estimated uncertainty
#: (formulation.monodromy) is at most this (the issue's check: agreement with shooting to 1e-3)
RESOLVED = 1e-3


@dataclass(frozen=True)
class ValidationRow:
    """One re-checked point."""

    branch: int
    q: int
    index: int
    omega: float
    Omega: float
    hbm_max: float
    hbm_min: float
    hbm_mean: float
    shoot_max: float
    shoot_min: float
    shoot_mean: float
    hill_max_multiplier: float | None
    monodromy_max_multiplier: float
    hill_stable: bool | None
    monodromy_stable: bool
    converged: bool
    near_critical: bool
    message: str = ""
    # both methods afresh at the point (None where one could not be computed)
    hill_full_max_multiplier: float | None = None
    hill_full_stable: bool | None = None
    hill_liouville_error: float | None = None
    orbit_max_multiplier: float | None = None
    orbit_stable: bool | None = None
    orbit_uncertainty: float | None = None  # its estimated error (formulation.monodromy)

    @property
    def error(self) -> float:
        """Largest |HBM - shooting| of max, min and mean."""
        return max(abs(self.hbm_max - self.shoot_max), abs(self.hbm_min - self.shoot_min),
                   abs(self.hbm_mean - self.shoot_mean))

    @property
    def stability_agrees(self) -> bool | None:
        return None if self.hill_stable is None else self.hill_stable == self.monodromy_stable

    def agrees(self, method: str) -> bool | None:
        """Does ``method`` ("hill" or "orbit", computed afresh) give shooting's verdict? None
        where it is not counted: shooting not converged, near critical, or not computed."""
        stable = self.hill_full_stable if method == "hill" else self.orbit_stable
        if stable is None or not self.converged or self.near_critical:
            return None
        return stable == self.monodromy_stable

    @property
    def orbit_difference(self) -> float | None:
        """|max |mu| of the orbit monodromy - shooting's|, None where either is missing."""
        if self.orbit_max_multiplier is None or not self.converged:
            return None
        return abs(self.orbit_max_multiplier - self.monodromy_max_multiplier)

    def passes(self, tol: float) -> bool:
        """Converged, within ``tol``, and stability agrees. A point near critical (|mu| within
        NEAR_CRITICAL of 1) is not held to either: there the orbit's sensitivity to any error
        grows like 1/|1 - mu| and its stability is decided by a multiplier at 1."""
        if self.near_critical:
            return True
        return self.converged and self.error <= tol and self.stability_agrees is not False

    def as_dict(self) -> dict:
        return {**asdict(self), "error": self.error, "stability_agrees": self.stability_agrees,
                "hill_agrees": self.agrees("hill"), "orbit_agrees": self.agrees("orbit"),
                "orbit_difference": self.orbit_difference}


def sample_points(response: FrequencyResponse, per_branch: int = 6) -> list[tuple[int, int]]:
    """(branch position, point index) pairs: up to ``per_branch`` per branch, spread evenly over
    the stable and over the unstable points so that both kinds are checked. The first point of a
    switched branch and the last of one that returned to its parent sit on the bifurcation,
    where the orbit is not isolated (two branches meet) and shooting may converge onto either:
    they are left out."""
    per_branch = check_int("per_branch", per_branch, 1)
    out = []
    for bi, b in enumerate(response.branches):
        flags = b.stable.copy()
        if b.parent is not None and flags.size:
            flags[0] = -2
        if b.rejoin is not None and flags.size:
            flags[-1] = -2
        groups = [np.flatnonzero(flags == 1), np.flatnonzero(flags == 0),
                  np.flatnonzero(flags == -1)]
        groups = [g for g in groups if g.size]
        chosen: set[int] = set()
        for g in groups:
            k = max(1, per_branch // len(groups))
            picks = g[np.unique(np.linspace(0, g.size - 1, min(k, g.size)).round().astype(int))]
            chosen.update(int(i) for i in picks)
        out += [(bi, i) for i in sorted(chosen)]
    return out


def validate_response(response: FrequencyResponse, per_branch: int = 6,
                      options: ShootingOptions = ShootingOptions(),
                      points: list[tuple[int, int]] | None = None) -> list[ValidationRow]:
    """Shoot from every sampled point and compare (see the module docstring)."""
    if not isinstance(response, FrequencyResponse):
        raise InputError(f"response must be a FrequencyResponse (got {type(response).__name__})")
    if not response.branches or not any(len(b) for b in response.branches):
        raise InputError("the response has no branch points to validate")
    w_r = response.reference_frequency
    rows = []
    for bi, i in (sample_points(response, per_branch) if points is None else points):
        b = response.branches[bi]
        sol = b.solution(i)
        res = shoot(response.model, sol.omega, sol.state(0.0), b.q, 0.0, options)
        note = ""
        if not res.converged and _at_fold(b.omega, i):
            # at a fold the ODE's own fold lies a truncation error away, so a shooting at this
            # fixed frequency may have no orbit to converge to: a neighbour off the fold is
            # checked instead, and the row says so (Case 2's curve at H 12 has such a point at
            # Omega 0.23785, whose mismatch stalls at 1.2e-4 while its neighbours converge)
            for j in (i - 1, i + 1):
                if 0 <= j < len(b) and not _at_fold(b.omega, j):
                    other = b.solution(j)
                    again = shoot(response.model, other.omega, other.state(0.0), b.q, 0.0,
                                  options)
                    if again.converged:
                        note = (f"point {i} at a fold (Omega {sol.omega / w_r:.6g}): shooting "
                                f"found no orbit there ({res.message}); its neighbour checked")
                        i, sol, res = j, other, again
                        break
        s = sol.summary()
        pt = b.points[i]
        hill = None if pt.multipliers is None else float(np.abs(pt.multipliers).max())
        mono = res.max_multiplier
        near = abs(mono - 1.0) < NEAR_CRITICAL or (hill is not None
                                                  and abs(hill - 1.0) < NEAR_CRITICAL)
        rows.append(ValidationRow(
            b.index, b.q, i, sol.omega, sol.omega / w_r, s.max, s.min, s.mean,
            res.summary.max, res.summary.min, res.summary.mean, hill, mono, pt.stable,
            bool(res.stable), bool(res.converged), bool(near),
            note if res.converged else res.message, *_both_methods(sol)))
    return rows


def _both_methods(sol: HBMSolution) -> tuple:
    """(Hill's max |mu|, stable, Liouville error, the orbit monodromy's max |mu|, stable, its
    estimated uncertainty) at a solution, None for a method that cannot be computed there (a
    Hill companion above the frequency response's HILL_LIMIT, a linear algebra failure; the
    uncertainty of a regularised law's quadrature)."""
    hill: tuple = (None, None, None)
    orbit: tuple = (None, None, None)
    if 2 * sol.coefficients.size <= HILL_LIMIT:
        try:
            fl = hill_floquet(sol)
            hill = (fl.max_abs, fl.stable, float(fl.liouville_error))
        except (InputError, MemoryError, np.linalg.LinAlgError, ValueError):
            pass
    try:
        m = solution_monodromy(sol, uncertainty=True)
        orbit = (m.max_abs, m.stable, None if np.isnan(m.uncertainty) else m.uncertainty)
    except (InputError, np.linalg.LinAlgError, ValueError):
        pass
    return (*hill, *orbit)


def _at_fold(omega: np.ndarray, i: int) -> bool:
    """Omega turns back at point i (between its two neighbours)."""
    return 0 < i < omega.size - 1 and (omega[i] - omega[i - 1]) * (omega[i + 1] - omega[i]) < 0


def format_table(rows: list[ValidationRow], tol: float) -> str:
    """The table the ``validate`` command prints."""
    check_positive("tol", tol)
    head = (f"{'branch':>6} {'q':>2} {'Omega':>9} {'HBM max':>10} {'shoot max':>10} "
            f"{'HBM min':>10} {'shoot min':>10} {'|d| max':>9} {'HBM |mu|':>9} "
            f"{'shoot |mu|':>10} {'HBM':>8} {'shooting':>8} {'Hill |mu|':>10} "
            f"{'orbit |mu|':>10}  check")
    lines = [head, "-" * len(head)]
    for r in rows:
        hill = "-" if r.hill_stable is None else ("stable" if r.hill_stable else "unstable")
        mono = "stable" if r.monodromy_stable else "unstable"
        ok = r.converged and r.error <= tol and r.stability_agrees is not False
        verdict = "ok" if ok else "FAIL"
        if not r.converged:
            verdict = "FAIL (shooting did not converge)"
        if r.near_critical:
            verdict = ("ok" if ok else "off") + " (near critical, not counted)"
        if r.converged and r.message:  # a neighbour of a fold point checked instead of it
            verdict += " (next to the fold point: shooting found no orbit at the fold)"
        hm = "-" if r.hill_max_multiplier is None else f"{r.hill_max_multiplier:9.4f}"
        lines.append(f"{r.branch:>6} {r.q:>2} {r.Omega:9.5f} {r.hbm_max:10.6f} "
                     f"{r.shoot_max:10.6f} {r.hbm_min:10.6f} {r.shoot_min:10.6f} "
                     f"{r.error:9.2e} {hm:>9} {r.monodromy_max_multiplier:10.4f} {hill:>8} "
                     f"{mono:>8} {_method(r, 'hill'):>10} {_method(r, 'orbit'):>10}  {verdict}")
    failed = sum(not r.passes(tol) for r in rows)
    near = sum(r.near_critical for r in rows)
    lines.append(f"{len(rows)} point(s) checked, {failed} failed (tolerance {tol:g} on max, min "
                 f"and mean, and the HBM's stability against shooting's monodromy; {near} "
                 f"point(s) with |mu| within {NEAR_CRITICAL:g} of 1 reported but not counted)")
    parts = []
    for method, label in (("hill", "Hill's full eigenproblem"), ("orbit", "the orbit monodromy")):
        counted = [r.agrees(method) for r in rows if r.agrees(method) is not None]
        parts.append(f"{label} disagrees with shooting's verdict at {counted.count(False)} of "
                     f"{len(counted)}")
    bad = sum(r.hill_liouville_error is not None and r.hill_liouville_error > LIOUVILLE_TOL
              for r in rows)
    lines.append("Both methods afresh (* = verdict differs from shooting's; ~ = the orbit's "
                 f"estimated uncertainty above {RESOLVED:g}): "
                 + ", ".join(parts) + f" counted point(s); Hill's set misses Liouville's product "
                 f"by more than {LIOUVILLE_TOL:.0%} at {bad} point(s)")
    lines.append(orbit_accuracy_line(rows))
    return "\n".join(lines)


def orbit_accuracy_line(rows: list[ValidationRow], resolved: float = RESOLVED) -> str:
    """How the orbit monodromy's largest |mu| compares with shooting's where its estimated
    uncertainty says it is resolved to ``resolved``, and how often the estimate was exceeded."""
    rated = [r for r in rows if r.orbit_difference is not None and
             r.orbit_uncertainty is not None]
    within = [r for r in rated if r.orbit_uncertainty <= resolved]
    off = [r for r in within if r.orbit_difference > resolved]
    # beyond what shooting itself resolves (a complex pair's |mu| of one DOF is Liouville's, an
    # estimate at rounding level, and shooting's agrees to about 1e-11)
    over = [r for r in rated if r.orbit_difference > r.orbit_uncertainty + 1e-8]
    worst = max((r.orbit_difference for r in within), default=0.0)
    return (f"The orbit monodromy's largest |mu| against shooting's: estimated to {resolved:g} "
            f"or better at {len(within)} of {len(rated)} point(s), and off by more than "
            f"{resolved:g} at {len(off)} of them (largest difference {worst:.2g}); the difference "
            f"exceeded the estimate at {len(over)} point(s)")


def _method(r: ValidationRow, method: str) -> str:
    value = r.hill_full_max_multiplier if method == "hill" else r.orbit_max_multiplier
    if value is None:
        return "-"
    # ~: the orbit's estimated uncertainty is above RESOLVED (its digits are not to be trusted)
    rough = method == "orbit" and r.orbit_uncertainty is not None and \
        r.orbit_uncertainty > RESOLVED
    return f"{value:.4f}" + ("*" if r.agrees(method) is False else "") + ("~" if rough else "")
