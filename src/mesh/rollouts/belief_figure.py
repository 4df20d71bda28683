"""The belief over time of watched games (:mod:`mesh.rollouts.watch`): one panel per game, a line per strategy."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from mesh.paths import atomic_write
from mesh.rollouts.watch import STEP_S, Watched

LINE_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")


def write_belief_png(runs: Sequence[Watched], path: str | Path, titles: Sequence[str] | None = None) -> Path:
    """Every game's belief over time, one panel per game (of the runs that keep a belief), saved as PNG."""
    matplotlib.use("Agg")
    games = [(w, g) for w in runs if w.beliefs is not None for g in range(w.games)]
    if not games:
        raise ValueError("no game of these runs keeps a belief.")
    cols = 2 if len(games) > 1 else 1
    rows = -(-len(games) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 1.7 * rows + 0.4), sharex=True, sharey=True,
                             squeeze=False)
    for i, (w, g) in enumerate(games):
        ax = axes[i // cols][i % cols]
        b = w.beliefs[1:, g]  # after every step; on a log time axis, which shows the first seconds
        secs = np.arange(1, b.shape[0] + 1) * STEP_S
        names = w.strategy_names()
        for k in range(b.shape[1]):
            ax.plot(secs, b[:, k], color=LINE_COLOURS[k % len(LINE_COLOURS)], lw=1.6, label=names[k])
        title = titles[i] if titles is not None else w.partner_title(g)
        ax.set_title(title, fontsize=9)
        ax.set_ylim(-0.03, 1.03)
        ax.set_xscale("log")
        ax.grid(alpha=0.3)
    for j in range(len(games), rows * cols):
        axes[j // cols][j % cols].axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("time in the game (s, log scale)", fontsize=8)
    for row in axes:
        row[0].set_ylabel("belief", fontsize=8)
    axes[0][0].legend(fontsize=7, loc="center right")
    agent = runs[0].agent_name
    fig.suptitle(f"{agent}'s belief over its partner's strategy ({runs[0].layout}, chef {runs[0].agent_index})",
                 fontsize=10)
    fig.tight_layout()
    path = Path(path)
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=80))
    plt.close(fig)
    return path


__all__ = ["write_belief_png"]
