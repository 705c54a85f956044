"""The layer study's figure: L2[F] per controller set and plant condition (:mod:`sim.batch.study`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from sim.batch.study.ladder import CONDITION_LABELS, CONDITIONS, run_word
from sim.report import AXES, controller_label

__all__ = ["plot_study"]


def plot_study(metrics: Mapping[str, Any], path: Any) -> Any:
    """L2[F] per controller set (bars) and condition (groups), log scale, one panel per axis;
    a hatched bar is a saturated run, a cross above its bar a diverged one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = [c for c in CONDITIONS if c in metrics]
    ctrls = list(next(iter(metrics.values()), {}).keys())
    fig, axes = plt.subplots(len(AXES), 1, figsize=(11, 7), sharex=True)
    width = 0.8 / max(1, len(ctrls))
    values = [
        v
        for cond in conds
        for rec in metrics[cond].values()
        for axis in AXES
        if (v := ((rec or {}).get(axis) or {}).get("l2")) is not None and v > 0 and math.isfinite(v)
    ]
    for ax, axis in zip(axes, AXES, strict=True):
        for j, ctrl in enumerate(ctrls):
            xs, ys, hatch, div = [], [], [], []
            for i, cond in enumerate(conds):
                rec = metrics[cond].get(ctrl) or {}
                v = (rec.get(axis) or {}).get("l2")
                if v is None or not (v > 0 and math.isfinite(v)):
                    continue
                xs.append(i + (j - (len(ctrls) - 1) / 2) * width)
                ys.append(v)
                hatch.append(run_word(rec) == "saturated")
                div.append(rec.get("status") == "diverged")
            bars = ax.bar(xs, ys, width, label=controller_label(ctrl), color=f"C{j}")
            for bar, h, d in zip(bars, hatch, div, strict=True):
                if h:
                    bar.set_hatch("//")
                if d:
                    ax.plot(bar.get_x() + bar.get_width() / 2, bar.get_height() * 1.5, "kx")
        ax.set_yscale("log")
        if values:
            ax.set_ylim(min(values) / 3.0, max(values) * 4.0)
        ax.set_ylabel(f"L2[F] {axis} (N)")
        ax.grid(True, axis="y", which="both", alpha=0.3)
    axes[-1].set_xticks(range(len(conds)), [CONDITION_LABELS.get(c, c) for c in conds])
    axes[0].legend(fontsize=8, ncol=3)
    axes[0].set_title(
        "L2[F] per controller set and plant condition (hatched: saturated, x: diverged)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
