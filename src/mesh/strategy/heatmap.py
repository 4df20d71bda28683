"""Silhouette heat maps over (hidden states N, clusters K): the paper's Figure 5, top row."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

from mesh.paths import atomic_write


def grid_matrix(grid: Sequence[dict]) -> tuple[list[int], list[int], np.ndarray]:
    """(N values, K values, silhouette matrix N × K with NaN for empty cells)."""
    ns = sorted({g["n_hidden"] for g in grid})
    ks = sorted({g["k"] for g in grid})
    mat = np.full((len(ns), len(ks)), np.nan)
    for g in grid:
        if g["silhouette"] is not None:
            mat[ns.index(g["n_hidden"]), ks.index(g["k"])] = g["silhouette"]
    return ns, ks, mat


def _draw(ax, result: dict, vmin: float, vmax: float, ylabel: bool = True):
    ns, ks, mat = grid_matrix(result["grid"])
    im = ax.imshow(mat, origin="lower", cmap="viridis", vmin=vmin, vmax=vmax, aspect="auto")
    ax.set_xticks(range(len(ks)), [str(k) for k in ks])
    ax.set_yticks(range(len(ns)), [str(n) for n in ns])
    ax.set_xlabel("clusters K")
    if ylabel:
        ax.set_ylabel("hidden states N")
    for i in range(len(ns)):
        for j in range(len(ks)):
            if not np.isnan(mat[i, j]):
                ax.text(j, i, f"{mat[i, j]:.2f}", ha="center", va="center", fontsize=7,
                        color="black" if mat[i, j] > (vmin + vmax) / 2 else "white")
    bi, bj = ns.index(result["n_hidden"]), ks.index(result["k"])
    ax.add_patch(_rect(bj, bi))
    ax.set_title(f"{result['layout']}\nN={result['n_hidden']}, K={result['k']}", fontsize=9)
    return im


def _rect(x: int, y: int):
    return Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, edgecolor="red", linewidth=2)


def _save(fig, path: Path) -> Path:
    atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=120, bbox_inches="tight"))
    plt.close(fig)
    return path


def plot_silhouette(result: dict, path: Path) -> Path:
    """Heat map of one layout's grid (colours scaled to its best cell, which is outlined), as PNG."""
    matplotlib.use("Agg")

    fig, ax = plt.subplots(figsize=(4, 3.4))
    _, _, mat = grid_matrix(result["grid"])
    top = float(np.nanmax(mat)) if np.isfinite(mat).any() else 1.0
    im = _draw(ax, result, 0.0, max(top, 1e-6))
    fig.colorbar(im, ax=ax, label="silhouette")
    return _save(fig, Path(path))


def plot_silhouette_row(results: Sequence[dict], path: Path) -> Path:
    """All layouts side by side on one colour scale (Figure 5, top row)."""
    matplotlib.use("Agg")

    fig, axes = plt.subplots(1, len(results), figsize=(3.3 * len(results), 3.2), squeeze=False)
    im = None
    for i, (ax, res) in enumerate(zip(axes[0], results, strict=True)):
        im = _draw(ax, res, 0.0, 1.0, ylabel=i == 0)
    fig.colorbar(im, ax=list(axes[0]), label="silhouette", shrink=0.9)
    fig.suptitle(f"Silhouette over (N, K), {results[0]['protocol']} teams, {results[0]['representation']}",
                 fontsize=10, y=1.05)
    return _save(fig, Path(path))
