"""What the learning-curve figures share (:func:`mesh.learn.pipeline.learning_curve_figure`): one panel per layout with Carroll et al.'s PPO_BC level, saved as PNG."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt

from mesh.learn.runners import CARROLL_PPO_BC


def layout_panels(n: int, width: float):
    """A figure of ``n`` panels side by side, ``width`` inches each (the Agg backend: no display)."""
    matplotlib.use("Agg")
    return plt.subplots(1, n, figsize=(width * n, 3.4), squeeze=False)


def finish_panel(ax, layout: str, carroll_scale: float, carroll_label: str) -> None:
    """Carroll et al.'s PPO_BC level of ``layout`` (the sum of its two positions divided by
    ``carroll_scale``) as a dashed line, the layout as title, env steps in millions below."""
    target = CARROLL_PPO_BC.get(layout)
    if target:
        ax.axhline(sum(target) / carroll_scale, color="grey", ls="--", lw=0.8, label=carroll_label)
    ax.set_title(layout.replace("_", " "), fontsize=9)
    ax.set_xlabel("env steps (M)", fontsize=8)
    ax.tick_params(labelsize=7)


def save_figure(fig, out: Path | str) -> Path:
    """Lay out ``fig``, write it to ``out`` (PNG, 130 dpi; folders created) and close it."""
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out
