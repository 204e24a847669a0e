"""Plots of results: the time history of a single-frequency solve over one response period, and
frequency-response branches (a recipe on the result object, not code in the solver)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from formulation.clearance import Clearance
from formulation.equations import numeric_equations
from formulation.errors import InputError
from formulation.solution import HBMSolution

from .branch import FrequencyResponse


def plot_time_history(path: str | Path, t: np.ndarray, series: dict[str, np.ndarray],
                      clearance: Clearance | None, title: str) -> Path:
    """delta(t) curves with the stage transitions +b_plus and -b_minus marked (Fig. 2 style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, ax = plt.subplots(figsize=(7, 4))
    styles = ["-", "--", ":"]
    for k, (label, values) in enumerate(series.items()):
        ax.plot(t, values, styles[k % len(styles)], label=label)
    if clearance is not None:
        draw_transitions(ax, clearance)
    ax.set_xlabel("t (the model's time unit)")
    ax.set_ylabel("delta (rad)")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, ax, path)


def draw_transitions(ax, clearance: Clearance) -> None:
    """The clearance's stage transitions (+b and -b; one for a one-sided contact),
    dash-dotted grey, labelled at the right edge."""
    for side, level in clearance.transitions:
        ax.axhline(level, color="0.5", lw=0.8, ls="-.")
        # clipped: a label of a level outside the y-limits would push tight_layout around
        ax.annotate("+b" if side > 0 else "-b", (0.999, level),
                    xycoords=("axes fraction", "data"), textcoords="offset points",
                    xytext=(4, -3), fontsize=8, color="0.4", annotation_clip=True)


# -- frequency responses ------------------------------------------------------------------------
#: colour of period-1 branches, then of q = 2, 3, ... (cycled)
PERIOD1_COLOUR = "tab:blue"
SUBHARMONIC_COLOURS = ("tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown",
                       "tab:pink", "tab:olive", "tab:cyan")
#: line style per stability flag of Branch.stable (1 stable, 0 unstable, -1 not computed)
STABILITY_STYLES = {1: "-", 0: "--", -1: ":"}
STABILITY_LABELS = {1: "stable", 0: "unstable", -1: "stability not computed"}
SPECIAL_MARKERS = {"fold": ("o", "fold"), "period_doubling": ("s", "period doubling"),
                   "neimark_sacker": ("D", "Neimark-Sacker")}
QUANTITIES = {"extremes": ("max", "mean", "min"), "rms": ("rms",)}


def period_colour(q: int) -> str:
    """One colour for period 1, and its own for each sub-harmonic period q >= 2."""
    return PERIOD1_COLOUR if q == 1 else SUBHARMONIC_COLOURS[(q - 2) % len(SUBHARMONIC_COLOURS)]


def stability_runs(stable: Sequence[int] | np.ndarray) -> list[tuple[int, int, int]]:
    """Split a branch into runs of equal stability flag, as (start, stop, flag) slices.

    Each run's slice reaches one point into the next run, so drawn one after the other the runs
    leave no gap (the segment across a change of stability takes the earlier run's style).
    """
    s = np.asarray(stable).ravel()
    n = s.size
    if n == 0:
        return []
    starts = [0] + [int(k) for k in np.flatnonzero(s[1:] != s[:-1]) + 1]
    ends = starts[1:] + [n]
    return [(a, min(e + 1, n), int(s[a])) for a, e in zip(starts, ends)]


def plot_frequency_response(response: FrequencyResponse, path: str | Path,
                            quantity: str = "extremes", title: str | None = None) -> Path:
    """Frequency-response curves over Omega = omega / w_r in the style of the paper's figures.

    ``quantity`` "extremes" draws max, mean and min of the primary response of every branch
    (with the transitions +b and -b of the first clearance dash-dotted), "rms" its rms about the
    mean. Stable runs solid, unstable dashed; one colour per response period q; special points
    marked by kind (fold circle, period doubling square, Neimark-Sacker diamond).
    """
    if quantity not in QUANTITIES:
        raise InputError(f"quantity must be one of {', '.join(QUANTITIES)} (got {quantity!r})")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    path = Path(path)
    w_r = response.reference_frequency
    curve = response.vary != "omega"  # a curve in a model parameter: that parameter on x
    names = QUANTITIES[quantity]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    periods: set[int] = set()
    flags: set[int] = set()
    kinds: list[str] = []
    for b in response.branches:
        if not b.points:
            continue
        colour = period_colour(b.q)
        periods.add(b.q)
        x = b.values if curve else b.omega / w_r
        runs = stability_runs(b.stable)
        for name in names:
            y = b.column(name)
            lw = 0.9 if name == "mean" else 1.4
            for start, stop, flag in runs:
                flags.add(flag)
                ax.plot(x[start:stop], y[start:stop], STABILITY_STYLES[flag], color=colour,
                        lw=lw, marker="." if stop - start == 1 and len(runs) == 1 else None)
        for sp in b.special:
            marker, label = SPECIAL_MARKERS.get(sp.kind, ("*", sp.kind))
            if sp.kind not in kinds:
                kinds.append(sp.kind)
            summary = HBMSolution(b.model_at(sp.parameter), b.settings, sp.omega,
                                  np.asarray(sp.coefficients, dtype=float), True, 0, 0.0).summary()
            for name in names:
                ax.plot([sp.value if curve else sp.omega / w_r], [getattr(summary, name)],
                        marker, ms=7, mfc=colour,
                        mec="k", mew=0.8, ls="none", zorder=5)
    couplings = numeric_equations(response.model).couplings
    if quantity == "extremes" and couplings:
        draw_transitions(ax, couplings[0].clearance)
    handles = [Line2D([], [], color=period_colour(q), lw=1.4, label=f"period {q}")
               for q in sorted(periods)]
    if len(flags) > 1 or flags - {1}:
        handles += [Line2D([], [], color="k", ls=STABILITY_STYLES[f], lw=1.2,
                           label=STABILITY_LABELS[f]) for f in (1, 0, -1) if f in flags]
    for kind in kinds:
        marker, label = SPECIAL_MARKERS.get(kind, ("*", kind))
        handles.append(Line2D([], [], marker=marker, ls="none", mfc="w", mec="k", ms=7,
                              label=label))
    ax.set_xlabel(response.vary if curve else "Omega")
    ax.set_ylabel("delta (rad)" if quantity == "extremes" else "delta rms (rad)")
    default = (f"{', '.join(names)} of delta against {response.vary} at Omega "
               f"{response.options.get('omega', float('nan')) / w_r:.6g}" if curve else
               f"frequency response: {', '.join(names)} of delta")
    ax.set_title(title if title is not None else default, fontsize=10)
    if handles:
        ax.legend(handles=handles, loc="best", fontsize=8)
    return _save(fig, ax, path)


def _save(fig, ax, path: Path) -> Path:
    """Grid, layout, write (creating the folder), close: the end of every plot here."""
    import matplotlib.pyplot as plt

    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
