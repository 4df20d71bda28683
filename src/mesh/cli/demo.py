"""``mesh demo``: MESH adapting to partners of known strategy, beside the baseline, in about a minute.

From the shipped library only (no training, no data import): MESH's agent for the ground-truth partners
(``gt-adapt``, docs/ground-truth.md) and the baseline (PPO_BC) each play one game with every test partner
of a layout's ground-truth pool (cooks and servers of styles no policy trained with), on asymmetric
advantages (where the response to the class pays) and forced coordination (where the layout forces the
roles and it does not); then, on the hidden-order testbed (docs: src/mesh/experiments/hidden), a cook
that learns its partner's signalling convention beside one that guesses. A live line per game, a table
per layout, GIFs and the belief over time go to ``--out`` (default ``$MESH_CACHE/demo``). Built on
``mesh watch``.
"""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.agent_names import HIDDEN_LAYOUTS
from mesh.cli.options import layout as layout_option
from mesh.cli.progress import loading
from mesh.cli.watch import (
    FRAME_STEP,
    STEP_S,
    Scene,
    in_short,
    output_folder,
    play_and_show,
    pool_names,
    print_table,
    print_written,
    record_if_tested,
    scene_for,
    write_outputs,
)
from mesh.paths import portable_path

MESH, BASELINE = ("MESH", "gt-adapt"), ("baseline", "baseline")
LAYOUTS = ("asymmetric_advantages", "forced_coordination")
HIDDEN_LAYOUT = "signal_split"
ADAPTIVE_COOK, COIN_COOK = ("adaptive cook", "signal-cook:adaptive"), ("coin cook", "signal-cook:coin")
SHORT_SIGNALLERS = ["signal:left-onion-test0", "signal:left-tomato-test0"]  # one partner of each convention


def _ground_truth_scene(layout: str, short: bool) -> Scene:
    classes, test = pool_names(layout)
    members = [next(p for p in test if p.removeprefix("gt:").startswith(c)) for c in classes] if short else test
    # the whole test split as one population partner: the games `mesh evaluate --partner gt:test` plays
    scene = scene_for([MESH, BASELINE], members if short else ["gt:test"], layout)
    counts = [sum(p.removeprefix("gt:").startswith(c) for p in members) for c in classes]
    who = ", ".join(f"{n} {c}{'s' if n != 1 else ''}" for n, c in zip(counts, classes, strict=True))
    typer.echo(f"== {layout}: MESH ({MESH[1]}) and the {BASELINE[1]} with ground-truth partners whose strategy is known")
    typer.echo(f"   ({who}; styles no policy trained with)")
    return scene


def _hidden_scene(short: bool) -> Scene:
    partners = SHORT_SIGNALLERS if short else ["signal:test"]
    typer.echo(f"== {HIDDEN_LAYOUT} (hidden orders): only the partner sees each order (onion or tomato soup) and shows it")
    typer.echo("   by where it stands, in its class's convention (left-onion or left-tomato); the adaptive cook learns")
    typer.echo("   the convention from the soups it serves, the coin cook guesses")
    return scene_for([ADAPTIVE_COOK, COIN_COOK], partners, HIDDEN_LAYOUT)


def _gif_picks(runs: list) -> list[tuple[int, int]]:
    """The first agent's first game with a partner of each class."""
    firsts: dict[int, tuple[int, int]] = {}
    for r, (title, w) in enumerate(runs):
        for g, label in enumerate(w.labels):
            if title == runs[0][0] and label is not None:
                firsts.setdefault(label, (r, g))
    return [firsts[k] for k in sorted(firsts)]


def command(
    ctx: typer.Context,
    layout: list[str] | None = typer.Option(None, "--layout", callback=layout_option(), help="A kitchen with a "
                                            f"ground-truth pool (repeatable; default {', '.join(LAYOUTS)})."),
    hidden: bool = typer.Option(True, "--hidden/--no-hidden", help=f"Also the hidden-order testbed ({HIDDEN_LAYOUT})."),
    short: bool = typer.Option(False, "--short", help="A quick look: one layout, one partner per class, 15 s games."),
    games: int = typer.Option(1, "--games", min=1, help="Games per partner and agent."),
    seed: int = typer.Option(0, "--seed"),
    agent_index: int = typer.Option(0, "--agent-index", min=0, max=1, help="MESH's chef on the ground-truth "
                                    "layouts: 0 or 1 (on the hidden-order kitchen the cook is chef 0)."),
    out: Path | None = typer.Option(None, "--out", help="Folder for the GIFs, belief-<layout>.png, frame.png and "
                                    "summary-<layout>.json (default $MESH_CACHE/demo, replaced each run)."),
    force: bool = typer.Option(False, "--force", help="Write into --out even if it already holds files."),
) -> None:
    """MESH and the baseline with partners of known strategy: a live line per game (partner, MESH's belief,
    soups), a table of soups and fluency per partner, GIFs (the robot marked, its belief beside the
    kitchen) and belief-<layout>.png (the belief over time per partner)."""
    layouts = list(layout or (LAYOUTS[:1] if short else LAYOUTS))
    bad = [lay for lay in layouts if lay in HIDDEN_LAYOUTS]
    if bad:
        which = ("the hidden-order kitchen, which the demo plays with --hidden" if bad[0] == HIDDEN_LAYOUT
                 else "a testbed kitchen, which `mesh watch` shows")
        raise typer.BadParameter(f"{bad[0]} is {which}; --layout names a kitchen with a ground-truth pool ({', '.join(LAYOUTS)}, ...).",
                                 param_hint="'--layout'")
    folder = output_folder(out, "demo", force)
    with loading("mesh demo"):
        import mesh.rollouts.watch  # noqa: F401, PLC0415  heavy: torch, numba (loaded behind the spinner)
    horizon = 100 if short else 400
    typer.echo(f"{games} game(s) per partner and agent, {horizon} steps each ({horizon * STEP_S:.0f} s of play at the "
               f"study's pace), simulated; pictures in {portable_path(folder)}")
    written, lines = [], []
    for i, lay in enumerate(layouts):
        scene = _ground_truth_scene(lay, short)
        runs = play_and_show(scene, games, seed, agent_index, horizon, 0, quiet=False)
        print_table(runs)
        lines.append(in_short(runs))
        picks = _gif_picks(runs)
        with loading("drawing the pictures"):
            frame = (*picks[-1], FRAME_STEP) if i == 0 else None
            written += write_outputs(runs, folder, picks, frame=frame, stride=4 if short else 2, tag=f"-{lay}")
        record_if_tested(ctx, [a for _, a in scene.agents], scene.partners, lay, scene.test_members, seed, games,
                         folder)
    if hidden:
        scene = _hidden_scene(short)
        runs = play_and_show(scene, games, seed, 0, horizon, 0, quiet=False)
        print_table(runs)
        lines.append(in_short(runs))
        with loading("drawing the pictures"):
            written += write_outputs(runs, folder, _gif_picks(runs), frame=None, stride=4 if short else 2,
                                     tag=f"-{HIDDEN_LAYOUT}")
        record_if_tested(ctx, [a for _, a in scene.agents], scene.partners, HIDDEN_LAYOUT, [], seed, games, folder)
    typer.echo("In short:")
    for line in lines:
        typer.echo(f"  {line}")
    if games < 10:
        typer.echo(f"  ({games} game(s) per partner: a look, not a measurement; docs/ground-truth.md measures 20 games "
                   "per partner, seat and training seed)")
    typer.echo("")
    print_written(written)
