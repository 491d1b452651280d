"""``pareto.png``: the trade-offs of a design study (matplotlib's object API on the Agg canvas, no GUI).

Left: lateral authority [% of the weight] against the single rotor losses survived; right: lateral authority
against the hover power (sum omega^3 / ideal flat), coloured by the losses survived. Grey dots are every
feasible symmetry class, large markers the final Pareto front, the star the recommended design, diamonds the
refined designs; the dashed line is the actuation verdict's threshold.
"""

from __future__ import annotations

import io
import math

import numpy as np
from matplotlib.figure import Figure

from .study import DesignStudy

_DPI = 110


def pareto_figure(study: DesignStudy) -> Figure:
    """The figure of the module docstring."""
    s = study.search
    fig = Figure(figsize=(12, 4.8), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    pool = [e for e in s.feasible if e.losses_survived is not None]
    n = s.space.n_rotors
    rng = np.random.default_rng(0)

    def jitter(k: int) -> np.ndarray:
        return rng.uniform(-0.12, 0.12, size=k)

    if pool:
        a = np.array([100 * e.lateral_authority for e in pool])
        ax1.scatter(a, np.array([e.losses_survived for e in pool]) + jitter(len(pool)), s=14, c="0.75",
                    label="feasible classes", zorder=1)
        ax2.scatter(a, [e.hover_power for e in pool], s=14, c="0.75", label="feasible classes", zorder=1)
    cmap = "viridis"
    for e in study.pareto:
        marker = "*" if e is study.chosen else ("D" if e.method.startswith("refined") else "o")
        size = 220 if e is study.chosen else 70
        color = np.array([e.losses_survived or 0], dtype=float)
        ax1.scatter([100 * e.lateral_authority], [e.losses_survived], marker=marker, s=size, c=color, cmap=cmap,
                    vmin=0, vmax=n, edgecolors="k", zorder=3)
        ax2.scatter([100 * e.lateral_authority], [e.hover_power], marker=marker, s=size, c=color, cmap=cmap,
                    vmin=0, vmax=n, edgecolors="k", zorder=3)
    for ax in (ax1, ax2):
        ax.axvline(100 * s.authority_threshold, color="tab:red", ls="--", lw=1,
                   label=f"fully actuated from {100 * s.authority_threshold:g} %")
        ax.set_xlabel("lateral authority at zero moment [% of weight]")
        ax.grid(alpha=0.3)
        vals = [100 * e.lateral_authority for e in pool + list(study.pareto)]
        pos = [v for v in vals if v > 0]
        if pos and max(pos) / min(pos) > 100:
            ax.set_xscale("symlog", linthresh=max(min(pos), 1e-3))
        right = 1.6 * max(pos + [100 * s.authority_threshold])
        ax.set_xlim(left=-0.05 * right, right=right)  # room for the markers of the flat designs at 0
    ax1.set_ylabel("single rotor losses survived")
    ax1.set_yticks(range(n + 1))
    ax1.set_ylim(-0.5, n + 0.5)
    ax2.set_ylabel("hover power  Σω³ / ideal flat")
    finite = [e.hover_power for e in pool + list(study.pareto) if math.isfinite(e.hover_power)]
    if finite:
        lo, hi = min(finite), max(finite)
        ax2.set_ylim(lo - 0.08 * max(hi - lo, 1e-3), hi + 0.08 * max(hi - lo, 1e-3))
    ax1.scatter([], [], marker="o", c="w", edgecolors="k", label="Pareto front")
    ax1.scatter([], [], marker="D", c="w", edgecolors="k", label="refined (per-rotor angles)")
    ax1.scatter([], [], marker="*", s=150, c="w", edgecolors="k", label="recommended")
    ax1.legend(loc="best", fontsize=8)
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    bar = fig.colorbar(ScalarMappable(norm=Normalize(0, n), cmap=cmap), ax=ax2)
    bar.set_label("single rotor losses survived")
    fig.suptitle(f"Design search, {n}-rotor ring: {len(s.evaluations)} symmetry classes of {s.n_labelled} designs "
                 f"(colour: losses survived)")
    return fig


def pareto_figure_png(study: DesignStudy) -> bytes:
    """The figure as PNG bytes (for an atomic write)."""
    buf = io.BytesIO()
    pareto_figure(study).savefig(buf, format="png", dpi=_DPI)
    return buf.getvalue()
