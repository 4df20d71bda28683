"""``mesh demo``: MESH adapting to partners of known strategy, beside the baseline, in about a minute.

From the shipped library only (no training, no data import): MESH's agent for the ground-truth partners
(``gt-adapt``, docs/ground-truth.md) and the baseline (PPO_BC) each play one game with every test partner
of the pool (cooks and servers of styles no policy trained with); a live line per game, the table, GIFs
and the belief over time go to a fresh folder (default ``./mesh-demo``). Built on ``mesh watch``.
"""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.options import layout as layout_option
from mesh.cli.progress import loading
from mesh.cli.watch import (
    FRAME_STEP,
    STEP_S,
    output_folder,
    play_and_show,
    pool_names,
    record_if_tested,
    report,
    write_outputs,
)

MESH, BASELINE = ("MESH", "gt-adapt"), ("baseline", "baseline")


def command(
    ctx: typer.Context,
    layout: str = typer.Option("asymmetric_advantages", "--layout", callback=layout_option(), help="The kitchen."),
    short: bool = typer.Option(False, "--short", help="A quick look: one partner per class, 15 s games."),
    games: int = typer.Option(1, "--games", min=1, help="Games per partner and agent."),
    seed: int = typer.Option(0, "--seed"),
    agent_index: int = typer.Option(0, "--agent-index", min=0, max=1, help="The agents' chef: 0 or 1."),
    out: Path | None = typer.Option(None, "--out", help="Folder for the GIFs, belief.png, frame.png and summary.json "
                                    "(default ./mesh-demo)."),
    force: bool = typer.Option(False, "--force", help="Write into --out even if it already holds files."),
) -> None:
    """MESH and the baseline with partners of known strategy: a live line per game (partner, MESH's belief,
    soups), a table of soups and fluency per partner, GIFs (the robot marked, its belief beside the
    kitchen) and belief.png (MESH's belief over time per partner)."""
    folder = output_folder(out, "mesh-demo", force)
    with loading("mesh demo"):
        import mesh.rollouts.watch  # noqa: F401, PLC0415  heavy: torch, numba (loaded behind the spinner)
    classes, test = pool_names(layout)
    horizon = 100 if short else 400
    if short:  # the first test partner of each class
        partners = [next(p for p in test if p.removeprefix("gt:").startswith(c)) for c in classes]
    else:
        partners = ["gt:test"]
    counts = [sum(p.removeprefix("gt:").startswith(c) for p in (partners if short else test)) for c in classes]
    who = ", ".join(f"{n} {c}{'s' if n != 1 else ''}" for n, c in zip(counts, classes, strict=True))
    typer.echo(f"MESH ({MESH[1]}) and the {BASELINE[1]} play with ground-truth partners of {layout} whose strategy is "
               f"known ({who}; styles no policy trained with), {games} game(s) each, {horizon * STEP_S:.0f} s per game:")
    runs = play_and_show([MESH, BASELINE], partners, layout, games, seed, agent_index, horizon, 0, classes, classes,
                         quiet=False)
    firsts: dict[int, tuple[int, int]] = {}  # MESH's first game with a partner of each class
    for r, (title, w) in enumerate(runs):
        for g, label in enumerate(w.labels):
            if title == MESH[0] and label is not None:
                firsts.setdefault(label, (r, g))
    picks = [firsts[k] for k in sorted(firsts)]
    with loading("drawing the pictures"):
        written = write_outputs(runs, folder, picks, frame=(*picks[-1], FRAME_STEP), stride=4 if short else 2)
    record_if_tested(ctx, [MESH[1], BASELINE[1]], partners, layout, test, seed, games, folder)
    report(runs, written, quiet=False)
