"""NLvib's example 03 (a 2-DOF chain with a unilateral spring) beside NLvib's own curve.

M q'' + D q' + K q + e1 k_c max(q1 - 1, 0) = e2 0.1 cos(W t), M = I, K = [[1, -1], [-1, 2]],
D = 0.03 K, k_c = 100, written as a one-sided contact (gap 1 on the plus side, none on the
other: clearance_hbm/examples/nlvib_ex03.toml). NLvib's curve (H 21, N 8192, tolerance 1e-10,
computed with NLvib under GNU Octave) is ../shared/reference/nlvib/ex03_H21_N8192_tol1e-10.csv.

Our curve (H 21) from W 0.8 down to 0.5 rad/s, and at each of NLvib's frequencies away from the
folds Newton from NLvib's own coefficients: the fundamental amplitude a1 of each DOF against
NLvib's. The difference is NLvib's quadrature error as much as ours (its plain-rule AFT at
N = 8192 against our kink-corrected one): issue 15 measured 1.2e-3 for NLvib at N 1024 against
1.1e-5 for us.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

import clearance_hbm
from clearance_hbm.frf import FRFOptions, frequency_response
from clearance_hbm.point import solve_point
from formulation.model_io import load_model
from formulation.residual import HBSettings

from . import figures, runner

NAME = "nlvib"
TITLE = "NLvib example 03 (2-DOF chain, unilateral spring): our curve over NLvib's"
EXAMPLE = Path(clearance_hbm.__file__).parent / "examples" / "nlvib_ex03.toml"
REFERENCE = "reference/nlvib/ex03_H21_N8192_tol1e-10.csv"


def shared_file(name: str) -> Path:
    """A file of ../shared beside the project's checkout (as in CI)."""
    return Path(__file__).resolve().parents[2] / "shared" / name


def read_nlvib(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def a1(coefficients: np.ndarray) -> np.ndarray:
    """Fundamental amplitude per DOF of (ndof, 2H+1) coefficients."""
    return np.hypot(coefficients[:, 1], coefficients[:, 2])


def run(study: runner.Study) -> None:
    model = load_model(EXAMPLE)
    study.describe("NLvib example 03", model.parameters(), inferred=False)
    H, N = (21, 1024) if not study.quick else (11, 512)
    settings = HBSettings(H, N)
    ref = read_nlvib(shared_file(REFERENCE))
    options = FRFOptions(stability=not study.quick, branch_switching=not study.quick)
    response = frequency_response(model, 0.8, 0.5, settings, options)
    study.say("  " + response.message)
    folds = sorted(sp.omega for sp in response.special_points if sp.kind == "fold")
    study.report("folds_W", [round(w, 6) for w in folds], "folds of our curve at W (rad/s)")
    study.report("special_points", [[sp.kind, round(sp.omega, 6), sp.branch]
                                    for sp in response.special_points],
                 "special points [kind, W, branch]")

    # at NLvib's frequencies away from its folds: Newton from its coefficients
    ours, theirs, W = [], [], []
    step = 1 if not study.quick else 8
    for i in range(0, ref["Om"].size, step):
        w = float(ref["Om"][i])
        if any(abs(w - f) < 0.01 for f in folds):
            continue
        c = np.array([[ref[f"dof{d}_{lab}"][i] if f"dof{d}_{lab}" in ref else 0.0
                       for lab in _labels(H)] for d in range(model.ndof)])
        sol = solve_point(model, w, settings, initial=c.ravel())
        if not sol.converged:
            continue
        W.append(w)
        ours.append(a1(sol.coefficients))
        theirs.append([ref["dof0_a1"][i], ref["dof1_a1"][i]])
    ours, theirs = np.array(ours), np.array(theirs)
    diff = np.abs(ours - theirs).max(axis=0) if len(W) else np.full(2, np.nan)
    study.report("a1_max_difference", [float(d) for d in diff],
                 f"largest |a1 ours - NLvib| per DOF at {len(W)} of NLvib's frequencies "
                 "away from the folds")
    study.write_csv("nlvib_points.csv", {"W": W, "a1_dof0_ours": ours[:, 0],
                                         "a1_dof0_nlvib": theirs[:, 0],
                                         "a1_dof1_ours": ours[:, 1],
                                         "a1_dof1_nlvib": theirs[:, 1]})

    fig, axes = figures.figure(2, 1, size=(7.0, 6.5))
    for d, ax in enumerate(axes):
        for b in response.branches:
            x = b.omega
            y = np.array([a1(pt.coefficients)[d] for pt in b.points])
            st = b.stable
            ax.plot(x, y, "-", color="tab:blue" if b.q == 1 else "tab:red", lw=1.3,
                    label=f"clearance-hbm, H {H}, period {b.q}" if d == 0 else None)
            if (st == 0).any():
                ax.plot(x[st == 0], y[st == 0], ".", ms=2, color="0.3",
                        label="unstable" if d == 0 and b.index == 0 else None)
        ax.plot(ref["Om"], ref[f"dof{d}_a1"], "--", color="tab:orange", lw=1.0,
                label="NLvib, H 21, N 8192" if d == 0 else None)
        ax.set_ylabel(f"a1 of q{d + 1}")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("W (rad/s)")
    axes[0].set_title(TITLE, fontsize=10)
    study.save_figure(fig, "nlvib_ex03.png")
    if study.quick:
        study.note(f"quick version: H = {H}, no stability, every {step}th NLvib frequency")


def _labels(H: int) -> list[str]:
    from formulation import fourier

    return fourier.labels(H)


def main(argv: Sequence[str] | None = None) -> int:
    return runner.main(run, NAME, TITLE, argv)


if __name__ == "__main__":
    sys.exit(main())
