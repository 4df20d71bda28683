"""Tables and figures of the simulation experiments (Figure 7 style bars, beliefs, cross-play)."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from mesh.paths import atomic_write
from mesh.rollouts.play import FLUENCY_KEYS


def summary_table(df: pd.DataFrame) -> pd.DataFrame:
    """Mean ± SD per (layout, agent, partner, position) of soups, reward and fluency."""
    cols = ["soups", "reward", *FLUENCY_KEYS]
    g = df.groupby(["layout", "agent", "partner", "agent_index"], sort=False)[cols]
    out = g.mean().add_suffix("_mean").join(g.std(ddof=1).add_suffix("_sd")).join(g.size().rename("games"))
    return out.reset_index()


def markdown_table(df: pd.DataFrame, floatfmt: str = ".2f") -> str:
    """A GitHub-flavoured Markdown table (no extra dependency)."""
    cols = list(df.columns)
    lines = ["| " + " | ".join(map(str, cols)) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, row in df.iterrows():
        cells = []
        for c in cols:
            v = row[c]
            if isinstance(v, float | np.floating):
                cells.append(format(float(v), floatfmt) if np.isfinite(v) else "—")
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _plt():
    matplotlib.use("Agg")

    return plt


def figure7(df: pd.DataFrame, path: Path, measure: str = "soups", title: str = "") -> Path:
    """Bars with SD per layout and position, one bar per agent (the paper's Figure 7 style)."""
    plt = _plt()

    layouts = list(dict.fromkeys(df["layout"]))
    agents = list(dict.fromkeys(df["agent"]))
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), sharey=True)
    width = 0.8 / max(1, len(agents))
    for ax, idx in zip(axes, (0, 1), strict=True):
        sub = df[df["agent_index"] == idx]
        for j, agent in enumerate(agents):
            means = [sub[(sub["layout"] == lay) & (sub["agent"] == agent)][measure].mean() for lay in layouts]
            sds = [sub[(sub["layout"] == lay) & (sub["agent"] == agent)][measure].std(ddof=1) for lay in layouts]
            x = np.arange(len(layouts)) + (j - (len(agents) - 1) / 2) * width
            ax.bar(x, means, width, yerr=sds, capsize=3, label=agent)
        ax.set_xticks(np.arange(len(layouts)))
        ax.set_xticklabels([lay.replace("_", "\n") for lay in layouts], fontsize=8)
        ax.set_title(f"agent plays chef {idx + 1}")
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel(f"{measure} per 400-step game")
    axes[1].legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=130))
    plt.close(fig)
    return path


def belief_figure(ident: dict, path: Path) -> Path:
    """Mean MoE belief in each strategy over time, one panel per true partner strategy."""
    plt = _plt()

    trace = np.array(ident["mean_belief_trace"])  # (k, T', k)
    k = trace.shape[0]
    horizon_s = 400 * 0.15
    fig, axes = plt.subplots(1, k, figsize=(3.2 * k, 2.6), sharey=True, squeeze=False)
    ts = np.linspace(0, horizon_s, trace.shape[1])
    for true_k in range(k):
        ax = axes[0, true_k]
        for j in range(k):
            ax.plot(ts, trace[true_k, :, j], label=f"strategy {j}", lw=2 if j == true_k else 1)
        ax.set_title(f"partner bc:{true_k}", fontsize=9)
        ax.set_xlabel("seconds")
        ax.set_ylim(0, 1)
    axes[0, 0].set_ylabel("belief")
    axes[0, -1].legend(fontsize=7)
    fig.suptitle(f"{ident['layout']}: {ident.get('agent', 'mesh')} belief over strategies", fontsize=10)
    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=120))
    plt.close(fig)
    return path


def matrix_figure(matrix: list[list[float]], path: Path, title: str, xlabel: str, ylabel: str) -> Path:
    """A labelled heat map of a small matrix (confusion or cross-play)."""
    plt = _plt()

    m = np.array(matrix, dtype=float)
    fig, ax = plt.subplots(figsize=(1.2 + 0.8 * m.shape[1], 1.0 + 0.7 * m.shape[0]))
    im = ax.imshow(m, cmap="viridis")
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            ax.text(j, i, f"{m[i, j]:.3g}", ha="center", va="center", color="w", fontsize=8)
    ax.set_xticks(range(m.shape[1]))
    ax.set_yticks(range(m.shape[0]))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=120))
    plt.close(fig)
    return path
