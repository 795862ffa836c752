"""The trade-off study's figure: Pareto fronts, updates/s on a log axis (matplotlib,
imported inside the function)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from .tradeoff_metrics import ERROR, RATE
from .tradeoff_plan import STRATEGY_ORDER
from .tradeoff_report import COLORS, SIM_LABEL, STRATEGY_LABEL

__all__ = ["plot_fronts"]


def plot_fronts(rows: Sequence[Mapping[str, Any]],
                per_sim: Mapping[str, Mapping[str, Sequence[Mapping[str, Any]]]]):
    """One panel per simulator: every complete point (faint) and each strategy's front,
    updates/s on a log axis against RMS ‖x‖ after the transient (log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sims = list(per_sim)
    fig, axes = plt.subplots(1, max(1, len(sims)), figsize=(6.2 * max(1, len(sims)), 4.8),
                             squeeze=False)
    for ax, sim in zip(axes[0], sims, strict=False):
        for strat in STRATEGY_ORDER:
            pts = [r for r in rows if r["simulator"] == sim and r["strategy"] == strat
                   and r.get("status") == "complete" and r.get(RATE) and r.get(ERROR)]
            if not pts:
                continue
            col = COLORS[strat]
            ax.scatter([p[RATE] for p in pts], [p[ERROR] for p in pts], s=10, alpha=0.25,
                       color=col, linewidths=0)
            fr = per_sim[sim].get(strat, [])
            marker = "*" if strat == "continuous" else "o"
            ax.plot([p[RATE] for p in fr], [p[ERROR] for p in fr], marker=marker, ms=5,
                    color=col, label=STRATEGY_LABEL[strat], drawstyle="steps-post"
                    if len(fr) > 1 else "default")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("updates per second")
        ax.set_ylabel("RMS ‖x‖ after the transient")
        ax.set_title(SIM_LABEL.get(sim, sim))
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return fig
