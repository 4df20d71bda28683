"""Paper-style figures: per-layout box plots of a measure by agent with significance marks, and the
preference counts. Uses the non-interactive Agg backend."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mesh.paths import atomic_write  # noqa: E402

_COLORS = ("#4C72B0", "#DD8452", "#55A868", "#C44E52", "#8172B3")


def stars(p: float | None) -> str:
    """'***' for p < .001, '**' < .01, '*' < .05, else '' (also for missing p)."""
    if p is None or not np.isfinite(p):
        return ""
    return "***" if p < 0.001 else "**" if p < 0.01 else "*" if p < 0.05 else ""


def _pretty(layout: str) -> str:
    return (
        layout.replace("_", " ").title().replace(" ", "\n", 1)
        if len(layout) > 14
        else layout.replace("_", " ").title()
    )


def _save(fig: plt.Figure, path: Path) -> Path:
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight"))
    plt.close(fig)
    return path


def measure_boxplot(
    long: pd.DataFrame,
    dv: str,
    label: str,
    posthoc: pd.DataFrame,
    layouts: list[str],
    agents: list[str],
    path: Path,
) -> Path:
    """Box plot of ``dv`` per layout (x) and agent (colour), with post-hoc marks from ``p_corr``."""
    fig, ax = plt.subplots(figsize=(1.6 * len(layouts) + 1.5, 3.8))
    width = 0.8 / len(agents)
    top = float(long[dv].max())
    span = float(long[dv].max() - long[dv].min()) or 1.0
    for j, agent in enumerate(agents):
        data = [
            long.loc[(long["layout"] == lay) & (long["agent"] == agent), dv].to_numpy() for lay in layouts
        ]
        pos = np.arange(len(layouts)) - 0.4 + width * (j + 0.5)
        bp = ax.boxplot(data, positions=pos, widths=width * 0.85, patch_artist=True, showfliers=True)
        for box in bp["boxes"]:
            box.set_facecolor(_COLORS[j % len(_COLORS)])
            box.set_alpha(0.8)
        ax.plot([], [], "s", color=_COLORS[j % len(_COLORS)], label=agent)
    level = 0
    for _, row in posthoc.iterrows():
        mark = stars(row["p_corr"])
        if not mark:
            continue
        i = layouts.index(row["layout"])
        xa = i - 0.4 + width * (agents.index(row["A"]) + 0.5)
        xb = i - 0.4 + width * (agents.index(row["B"]) + 0.5)
        y = top + span * (0.05 + 0.08 * (level % max(1, len(agents) - 1)))
        ax.plot([xa, xa, xb, xb], [y, y + span * 0.02, y + span * 0.02, y], color="black", lw=1)
        ax.text((xa + xb) / 2, y + span * 0.025, mark, ha="center", va="bottom")
        level += 1 if len(agents) > 2 else 0
    ax.set_xticks(np.arange(len(layouts)), [_pretty(lay) for lay in layouts], fontsize=8)
    ax.set_ylabel(label)
    ax.set_ylim(top=top + span * 0.25)
    ax.legend(fontsize=8, loc="upper left", ncols=len(agents))
    ax.set_title(label)
    return _save(fig, path)


def preference_bars(pref: pd.DataFrame, agents: list[str], path: Path) -> Path:
    """Stacked bars of how many participants preferred each agent, per layout, with chi-square marks."""
    fig, ax = plt.subplots(figsize=(1.6 * len(pref) + 1.5, 3.5))
    bottom = np.zeros(len(pref))
    x = np.arange(len(pref))
    for j, agent in enumerate(agents):
        counts = pref[f"n_{agent}"].to_numpy(dtype=float)
        ax.bar(x, counts, bottom=bottom, color=_COLORS[j % len(_COLORS)], label=agent)
        bottom += counts
    for i, p in enumerate(pref["p"]):
        ax.text(x[i], bottom[i], stars(p), ha="center", va="bottom")
    ax.set_xticks(x, [_pretty(lay) for lay in pref["layout"]], fontsize=8)
    ax.set_ylabel("Participants preferring")
    ax.set_ylim(top=max(bottom.max(), 1) * 1.12)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_title("Preference")
    return _save(fig, path)
