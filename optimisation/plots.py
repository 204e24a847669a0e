"""Pictures of an optimisation result: the objective measure's response before and after, and
the design's path on a map of the objective over the first two design variables."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from clearance_hbm.plots import stability_runs
from formulation.measures import parse_measure

from .problem import MEASURE
from .scan import MAXIMA, OBJECTIVE, Scan

if TYPE_CHECKING:
    from .result import OptimisationResult


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_response(ax, result: "OptimisationResult", scan: Scan, case: int, colour: str,
                  label: str, unit_scale: float = 1.0, unit: str = "Omega") -> None:
    """The objective measure on every branch of one load case's response at a scan, stable
    solid, unstable dashed, its objective items marked. ``unit_scale`` turns rad/s into the
    abscissa's unit (default Omega = w / w_r)."""
    problem = result.problem
    cr = scan.cases[case]
    labelled = False
    for b in cr.branches:
        m = parse_measure(problem.objective, b.model, b.settings)
        y = np.array([m.value(pt.coefficients.ravel(), pt.omega) for pt in b.points])
        x = b.omega * unit_scale
        for start, stop, flag in stability_runs(b.stable):
            ax.plot(x[start:stop], y[start:stop], "-" if flag != 0 else "--", color=colour,
                    lw=1.3 if flag != 0 else 0.8, alpha=1.0 if b.q == 1 else 0.7,
                    label=None if labelled else label)
            labelled = True
    pts = [(it.omega * unit_scale, it.value) for it in scan.items
           if it.role == OBJECTIVE and it.case == case and it.kind in MAXIMA]
    if pts:
        ax.plot(*zip(*pts), "o", ms=4, mfc="none", mec=colour, ls="none")
        top = max(pts, key=lambda p: p[1])
        ax.plot([top[0]], [top[1]], "v", ms=7, color=colour)


def plot_responses(result: "OptimisationResult", path: str | Path,
                   unit_scale: float | None = None, unit: str = "Omega") -> Path:
    """Response before (start design) and after (optimum), one panel per load case."""
    plt = _pyplot()
    problem = result.problem
    shown = [i for i, lc in enumerate(problem.load_cases) if lc.dynamic]
    n = len(shown)
    fig, axes = plt.subplots(n, 1, figsize=(7.5, 3.4 * n + 0.6), squeeze=False)
    for case, ax in zip(shown, axes[:, 0]):
        scale = unit_scale if unit_scale is not None else \
            1.0 / problem.case_model(case).reference_frequency()
        start = ", ".join(f"{k} {v:.4g}" for k, v in problem.parameters(result.start.mu).items())
        best = ", ".join(f"{k} {v:.4g}" for k, v in result.parameters.items())
        draw_response(ax, result, result.start, case, "0.55", f"start: {start}", scale, unit)
        draw_response(ax, result, result.optimum, case, "tab:blue", f"optimum: {best}", scale,
                      unit)
        lo, hi = problem.band
        ax.axvspan(lo * scale, hi * scale, color="tab:green", alpha=0.07, lw=0,
                   label="objective band")
        for c in problem.constraints:
            if c.kind == MEASURE and case in problem.cases_of(c):
                if c.band is None:
                    ax.axvline(c.omega * scale, color="tab:red", lw=0.8, ls=":")
                else:
                    ax.axvspan(c.band[0] * scale, c.band[1] * scale, color="tab:red",
                               alpha=0.05, lw=0)
        ax.axhline(result.objective, color="tab:blue", lw=0.6, ls=":")
        ax.set_ylabel(problem.objective)
        ax.set_title(f"load case {problem.load_cases[case].name}: objective "
                     f"{result.start.objective:.5g} -> {result.objective:.5g}", fontsize=9)
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel(unit)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_design_path(result: "OptimisationResult", path: str | Path,
                     grid: Sequence[tuple[np.ndarray, float, Sequence[float]]] | None = None,
                     title: str | None = None, labels: Sequence[str] | None = None) -> Path:
    """The path of the design over a map of the objective: filled contours of ``grid`` (rows
    (mu, objective, margins), margins sign (value - limit) / scale per constraint, <= 0 met;
    default the coarse start grid), each constraint's boundary (margin 0) as a labelled line
    with its infeasible designs crossed, every NLP iterate (dots) and the accepted designs
    joined in order, start and optimum marked. With one variable, the objective against it.
    ``labels``: the constraints' names in the legend (default their texts)."""
    plt = _pyplot()
    problem = result.problem
    if grid is None:
        grid = [(g.mu, g.objective, g.margins) for g in result.grid]
    names = problem.names
    fig, ax = plt.subplots(figsize=(6.8, 6.4))
    mus = np.array([g[0] for g in grid]) if grid else np.zeros((0, len(names)))
    vals = np.array([g[1] for g in grid], float) if grid else np.zeros(0)
    margins = np.array([list(g[2]) for g in grid], float).reshape(len(grid), -1)
    bad = np.array([np.any(np.nan_to_num(m, nan=-1.0) > 0.0) for m in margins], bool)
    path_mu = np.array(result.path) if result.path else np.array([result.mu])
    nlp = np.array([[row[n] for n in names] for row in result.history if row["kind"] == "nlp"])
    if len(names) == 1:
        order = np.argsort(mus[:, 0]) if len(mus) else []
        if len(mus):
            ax.plot(mus[order, 0], vals[order], "-o", color="0.6", ms=3,
                    label="objective (map)")
            if bad.any():
                ax.plot(mus[bad, 0], vals[bad], "x", color="tab:red", label="infeasible")
        for x in path_mu[:, 0]:
            ax.axvline(x, color="k", lw=0.4, alpha=0.4)
        ax.axvline(result.start.mu[0], color="0.5", ls="--", label="start")
        ax.axvline(result.mu[0], color="tab:blue", label="optimum")
        ax.set_xlabel(names[0])
        ax.set_ylabel(f"highest {problem.objective} in the band")
    else:
        finite = np.isfinite(vals)
        if finite.sum() >= 3 and len(np.unique(mus[finite, 0])) > 1 and \
                len(np.unique(mus[finite, 1])) > 1:
            cs = ax.tricontourf(mus[finite, 0], mus[finite, 1], vals[finite], levels=20,
                                cmap="viridis")
            fig.colorbar(cs, ax=ax, label=f"highest {problem.objective} in the band")
        styles = ["--", "-.", ":", (0, (5, 1))]
        for j, c in enumerate(problem.constraints):
            m = margins[:, j] if margins.shape[1] > j else np.zeros(0)
            ok = np.isfinite(m)
            if ok.sum() >= 3 and np.nanmin(m) < 0.0 < np.nanmax(m):
                ax.tricontour(mus[ok, 0], mus[ok, 1], m[ok], levels=[0.0], colors="tab:red",
                              linewidths=1.4, linestyles=[styles[j % len(styles)]])
                name = labels[j] if labels is not None and j < len(labels) else c.text
                ax.plot([], [], color="tab:red", ls=styles[j % len(styles)],
                        label=f"boundary: {name}")
        if bad.any():
            ax.plot(mus[bad, 0], mus[bad, 1], "x", color="tab:red", ms=3, ls="none",
                    alpha=0.6, clip_on=False, label="infeasible map designs")
        if len(nlp):
            ax.plot(nlp[:, 0], nlp[:, 1], ".", color="white", ms=2.5, alpha=0.8,
                    label="NLP iterates")
        ax.plot(path_mu[:, 0], path_mu[:, 1], "-o", color="white", mec="k", ms=3.5, lw=1.2,
                clip_on=False, label="accepted designs")
        ax.plot([result.start.mu[0]], [result.start.mu[1]], "s", color="orange", mec="k",
                ms=7, clip_on=False, label="start")
        ax.plot([result.mu[0]], [result.mu[1]], "*", color="red", mec="k", ms=13,
                clip_on=False, label="optimum")
        lo, hi = problem.lower, problem.upper
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        if len(names) > 2:
            rest = ", ".join(names[2:])
            ax.set_title(f"map over {names[0]}, {names[1]} (the others, {rest}, at the "
                         "grid's values)", fontsize=9)
    if title:
        ax.set_title(title, fontsize=8)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2,
              frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
