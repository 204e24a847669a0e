"""Drawing in the paper's figure style: HBM curves as lines (n_max = 12 solid, n_max = 1
dash-dot; unstable parts thinner and dashed), simulation sweeps as symbols (NSD open circles,
NSU asterisks), the stage transitions +-b dash-dotted grey, Omega on the abscissa and delta in
rad on the ordinate."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from clearance_hbm.branch import FrequencyResponse
from clearance_hbm.plots import period_colour, stability_runs

from .sweeps import SimulationSweep

#: the paper's keys
HBM12 = "HBM (n_max = 12)"
HBM1 = "HBM (n_max = 1)"
SWEEP_MARKERS = {"NSU": dict(marker="*", ms=6, mfc="none", mec="k", ls="none", mew=0.8),
                 "NSD": dict(marker="o", ms=5, mfc="none", mec="tab:red", ls="none", mew=0.8)}
AXIS_LABELS = {"mean": "delta_m (rad)", "max": "delta_max (rad)", "min": "delta_min (rad)",
               "rms": "delta_rms (rad)", "p2p": "delta_p2p (rad)"}


def figure(rows: int = 1, cols: int = 1, size: tuple[float, float] | None = None,
           sharex: bool = True):
    """A figure with rows x cols axes (always returned as a flat array)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    size = size or (7.0, 2.6 * rows + 0.8 if rows > 1 else 4.5)
    fig, axes = plt.subplots(rows, cols, figsize=size, sharex=sharex, squeeze=False)
    return fig, axes.ravel()


def draw_hbm(ax, response: FrequencyResponse, quantity: str, label: str | None = None,
             style: str = "-", colour: str | None = None, lw: float = 1.3,
             periods: Sequence[int] | None = None) -> None:
    """Every branch of ``response`` (only those of period q in ``periods`` if given): stable
    runs in ``style``, unstable runs dashed and thinner, each period in its own colour unless
    ``colour`` is given. The label goes on the first stable period-1 run drawn."""
    w_r = response.reference_frequency
    labelled = False
    for b in response.branches:
        if not b.points or (periods is not None and b.q not in periods):
            continue
        x = b.omega / w_r
        y = b.column(quantity)
        c = colour or period_colour(b.q)
        for start, stop, flag in stability_runs(b.stable):
            unstable = flag == 0
            lab = None
            if label is not None and not labelled and not unstable:
                lab, labelled = label, True
            ax.plot(x[start:stop], y[start:stop], "--" if unstable else style, color=c,
                    lw=lw * (0.7 if unstable else 1.0), label=lab)
    if label is not None and not labelled:  # nothing stable drawn: label a proxy
        ax.plot([], [], style, color=colour or period_colour(1), lw=lw, label=label)


def draw_sweep(ax, sweep: SimulationSweep, quantity: str, label: str | None = None,
               periodic_only: bool = False) -> None:
    """Simulation points with the paper's symbols (NSU asterisks, NSD circles); points where no
    periodic state was found are drawn grey."""
    style = dict(SWEEP_MARKERS.get(sweep.label, SWEEP_MARKERS["NSU"]))
    ok = sweep.periodic
    ax.plot(sweep.Omega[ok], sweep[quantity][ok], label=label or sweep.label, **style)
    if not periodic_only and np.any(~ok):
        grey = {**style, "mec": "0.6"}
        ax.plot(sweep.Omega[~ok], sweep[quantity][~ok], **grey,
                label=f"{label or sweep.label}, not periodic")


def draw_transitions(ax, b_plus: float, b_minus: float | None = None) -> None:
    """The stage transitions +b and -b (a symmetric or asymmetric clearance), as every plot of
    the package draws them (:func:`clearance_hbm.plots.draw_transitions`)."""
    from clearance_hbm.plots import draw_transitions as draw
    from formulation.clearance import Clearance

    draw(ax, Clearance(1.0, b_plus, b_plus if b_minus is None else b_minus))


def finish_axes(ax, quantity: str | None = None, xlabel: bool = True, legend: bool = True,
                ylabel: str | None = None) -> None:
    if xlabel:
        ax.set_xlabel("Omega")
    if ylabel is not None or quantity is not None:
        ax.set_ylabel(ylabel if ylabel is not None else AXIS_LABELS.get(quantity, quantity))
    ax.grid(alpha=0.3)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=7)


@dataclass(frozen=True)
class Curve:
    """One HBM curve of a figure: its response, legend key, line style and colour, and the
    periods q of the branches drawn."""

    response: FrequencyResponse
    label: str
    style: str = "-"
    colour: str = "k"
    periods: tuple[int, ...] = (1,)
    lw: float = 1.3


def extremes_figure(curves: Sequence[Curve], sweeps: Sequence[SimulationSweep], clearance,
                    title: str, underlay: Callable | None = None):
    """The layout of Figs. 6, 7 and 9: (a) delta_max, (b) delta_m, (c) delta_min against Omega,
    HBM curves as lines, simulation sweeps as symbols, +-b dash-dotted. ``underlay(ax)`` draws
    behind the curves (shading, say). Returns (fig, axes)."""
    fig, axes = figure(3, 1)
    for ax, q in zip(axes, ("max", "mean", "min")):
        if underlay is not None:
            underlay(ax)
        for c in curves:
            draw_hbm(ax, c.response, q, c.label, c.style, c.colour, lw=c.lw, periods=c.periods)
        for s in sweeps:
            draw_sweep(ax, s, q)
        from clearance_hbm.plots import draw_transitions as draw

        draw(ax, clearance)
        finish_axes(ax, q, xlabel=ax is axes[-1], legend=ax is axes[0])
    axes[0].set_title(title, fontsize=10)
    return fig, axes
