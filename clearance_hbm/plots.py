"""Plots of single-frequency results: the time history over one response period."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from formulation.clearance import Clearance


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
        for level, name in ((clearance.b_plus, "+b"), (-clearance.b_minus, "-b")):
            ax.axhline(level, color="0.5", lw=0.8, ls="-.")
            ax.annotate(name, (t[-1], level), textcoords="offset points", xytext=(4, -3),
                        fontsize=8, color="0.4")
    ax.set_xlabel("t (the model's time unit)")
    ax.set_ylabel("delta (rad)")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
