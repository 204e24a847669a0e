"""Bordered linear systems: a scalar test function that vanishes where a square matrix is
singular, and its derivative ("minimally augmented" defining systems of bifurcations).

Generic linear algebra; nothing here knows what the matrix stands for. For a square A (n x n,
real or complex) and border vectors b, c (n), the bordered matrix and its adjoint are

    M = [[A, b], [c^H, 0]],         M [v; g] = [0; 1],
    M^H = [[A^H, c], [b^H, 0]],     M^H [w; h] = [0; 1],   h = conj(g).

(^H is the conjugate transpose; for real data it is the transpose.) By Cramer's rule
g = det(A) / det(M), so g = 0 exactly when A is singular, provided M itself is regular there. M is
regular at a simple singular A (one-dimensional null spaces, right null vector phi, left null
vector psi) if and only if c^H phi != 0 and psi^H b != 0, which is why the borders are taken
from (approximations of) those null vectors: c ~ phi, b ~ psi. At such a point v is the right
null vector (A v = -g b = 0, c^H v = 1) and w the left one.

Derivative. For A = A(z) depending on a real variable z, differentiate A v + b g = 0,
c^H v = 1 (borders fixed):  A_z v + A v_z + b g_z = 0, c^H v_z = 0. Multiply by w^H: from the
adjoint system w^H A = -g c^H and w^H b = 1, so w^H A v_z = -g c^H v_z = 0 and

    g_z = -w^H A_z v,

one matrix-vector product per variable, no derivative of v or w needed, and valid whether or
not A is singular (the identity is exact for fixed borders). When A_z v is available as an
automatic-differentiation gradient of the bilinear form u^H A(z) v at fixed u, v (as in
:mod:`clearance_hbm.bifurcation_systems`), g_z costs one reverse sweep for every z at once.

Borders are kept fixed while a point is being corrected (the equations must not change under
Newton's feet) and refreshed to the current, normalised v and w after each accepted
continuation point (:meth:`Borders.refresh`), so that M stays well conditioned along the curve.
Initial borders come from the SVD of A at a point that is (close to) the singular one: the
right and left singular vectors of its smallest singular value (:meth:`Borders.from_svd`).

References: W. J. F. Govaerts, Numerical Methods for Bifurcations of Dynamical Equilibria,
SIAM, Philadelphia, 2000, Sections 3.2-3.4 (bordered matrices and their derivatives) and
Chapter 4 (minimally extended systems for folds); Yu. A. Kuznetsov, Elements of Applied
Bifurcation Theory, 3rd ed., Springer 2004, Section 10.2 (the bordering technique for fold and
Hopf continuation), with the complex bordering of A - i omega I for the Hopf case.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg


@dataclass(frozen=True)
class BorderedSolution:
    """Solution of the bordered system and its adjoint.

    ``g`` is real for real data and complex otherwise; ``v`` solves A v + g b = 0, c^H v = 1;
    ``w`` solves A^H w + conj(g) c = 0, b^H w = 1; ``condition`` is the 1-norm condition
    estimate of M (large when the borders are poor or A is nearly doubly singular).
    """

    g: float | complex
    v: np.ndarray
    w: np.ndarray
    condition: float

    def derivative(self, A_z_v: np.ndarray) -> float | complex:
        """g_z = -w^H (A_z v), given the product A_z v of the derivative of A with v."""
        value = -np.vdot(self.w, A_z_v)  # vdot conjugates its first argument
        return float(value.real) if np.isrealobj(A_z_v) and np.isrealobj(self.w) else value


def bordered_solve(A: np.ndarray, b: np.ndarray, c: np.ndarray) -> BorderedSolution:
    """Solve M [v; g] = [0; 1] and M^H [w; h] = [0; 1] with one LU factorisation of
    M = [[A, b], [c^H, 0]] (module docstring). Real if A, b, c are real, complex otherwise.

    Raises numpy.linalg.LinAlgError if M is exactly singular (the borders are orthogonal to
    the null vectors, or A has a null space of dimension two or more) or not finite (A at a
    diverged iterate).
    """
    A = np.asarray(A)
    b = np.asarray(b).ravel()
    c = np.asarray(c).ravel()
    n = A.shape[0]
    if A.shape != (n, n) or b.shape != (n,) or c.shape != (n,):
        raise ValueError(f"need a square A and borders of its size (got A {A.shape}, "
                         f"b {b.shape}, c {c.shape})")
    complex_case = np.iscomplexobj(A) or np.iscomplexobj(b) or np.iscomplexobj(c)
    dtype = complex if complex_case else float
    M = np.zeros((n + 1, n + 1), dtype=dtype)
    M[:n, :n] = A
    M[:n, n] = b
    M[n, :n] = np.conj(c)
    if not np.all(np.isfinite(M)):
        raise np.linalg.LinAlgError("bordered matrix is not finite")
    with warnings.catch_warnings():
        # an exactly singular M is reported by the check below, as an exception
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        lu = scipy.linalg.lu_factor(M, check_finite=True)
    if np.any(np.diag(lu[0]) == 0):
        raise np.linalg.LinAlgError("bordered matrix is singular")
    e = np.zeros(n + 1, dtype=dtype)
    e[n] = 1.0
    x = scipy.linalg.lu_solve(lu, e)
    # trans=2 solves with the conjugate transpose (the plain transpose for real data)
    y = scipy.linalg.lu_solve(lu, e, trans=2 if complex_case else 1)
    rcond = _rcond(M, lu)
    g = x[n] if complex_case else float(x[n])
    return BorderedSolution(g, x[:n], y[:n], 1.0 / rcond if rcond > 0 else np.inf)


def _rcond(M: np.ndarray, lu: tuple[np.ndarray, np.ndarray]) -> float:
    """Reciprocal 1-norm condition number estimate of M from its LU factors (LAPACK gecon)."""
    gecon = scipy.linalg.get_lapack_funcs("gecon", (lu[0],))
    rcond, info = gecon(lu[0], np.linalg.norm(M, 1))
    return float(rcond) if info == 0 else 0.0


class Borders:
    """The border vectors b, c of one bordered test function, kept between continuation steps.

    ``solve(A)`` evaluates the test function at A with the current borders; ``refresh(sol)``
    replaces them by the normalised null-vector approximations of a solution
    (c = v / |v|, b = w / |w|), which keeps M well conditioned as the singular point moves;
    ``from_svd(A)`` makes initial borders from the smallest singular triplet of A.
    """

    def __init__(self, b: np.ndarray, c: np.ndarray) -> None:
        b = np.array(b).ravel()
        c = np.array(c).ravel()
        if b.shape != c.shape:
            raise ValueError(f"borders must have the same size (got {b.shape}, {c.shape})")
        self.b, self.c = b, c

    @classmethod
    def from_svd(cls, A: np.ndarray) -> tuple["Borders", float]:
        """Borders from the SVD A = U S V^H: c = the right singular vector v_n and b = the left
        singular vector u_n of the smallest singular value s_n (A v_n = s_n u_n), so that
        c^H phi and psi^H b are as large as can be where A is exactly singular. Returns the
        borders and s_n / s_1 (how nearly singular A is)."""
        U, S, Vh = np.linalg.svd(np.asarray(A))
        ratio = float(S[-1] / S[0]) if S[0] > 0 else 0.0
        return cls(U[:, -1], np.conj(Vh[-1])), ratio

    def solve(self, A: np.ndarray) -> BorderedSolution:
        return bordered_solve(A, self.b, self.c)

    def refresh(self, solution: BorderedSolution) -> None:
        """Borders from the current null-vector approximations (after an accepted point)."""
        for name, vec in (("v", solution.v), ("w", solution.w)):
            if not np.all(np.isfinite(vec)) or np.linalg.norm(vec) == 0:
                raise ValueError(f"cannot refresh borders from a zero or non-finite {name}")
        self.c = solution.v / np.linalg.norm(solution.v)
        self.b = solution.w / np.linalg.norm(solution.w)

    def copy(self) -> "Borders":
        return Borders(self.b.copy(), self.c.copy())


__all__ = ["BorderedSolution", "Borders", "bordered_solve"]
