"""``mesh watch``: an agent with a partner, game by game, with its belief live, a summary table, a GIF
and the belief over time; what ``mesh demo`` shows for MESH and the baseline (docs/cli.md)."""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import typer

import mesh
from mesh.cli.agent_names import HIDDEN_LAYOUTS, check, keeps_belief
from mesh.cli.ledger import invocation, say_recorded
from mesh.cli.options import choice
from mesh.cli.options import layout as layout_option
from mesh.cli.outputs import check_output
from mesh.cli.progress import loading, stderr_console
from mesh.errors import MeshError
from mesh.layout_names import HANDOVER_KITCHENS, SIGNAL_KITCHENS
from mesh.paths import atomic_write_text, cache_dir, portable_path

LIVE_EVERY = 10  # steps between redraws of the live lines
FRAME_STEP = 60  # frame.png: the game after 60 steps (9 s), when the belief has settled
STEP_S = 0.15  # seconds per step, as the study plays (mesh.rollouts.watch.STEP_S)


def output_folder(out: Path | None, default: str, force: bool) -> Path:
    """The folder the outputs go to, checked before any work: ``out`` (never inside the installed package;
    an existing non-empty one only with ``--force``), else ``$MESH_CACHE/<default>`` (the last run's
    pictures there are replaced). Never a tracked file of the checkout unless the user names one."""
    if out is None:
        path = cache_dir() / default
        check_output(path, "--out", kind="dir")
        for old in (*path.glob("*.gif"), *path.glob("*.png"), *path.glob("summary.json")) if path.is_dir() else ():
            old.unlink()
        return path
    path = Path(out).expanduser()
    check_output(path, "--out", kind="dir")
    package = Path(mesh.__file__).resolve().parent
    if path.resolve().is_relative_to(package):
        raise MeshError(f"--out {path} lies inside the mesh package ({package}); give a folder outside it.")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise MeshError(f"{path} already exists and is not empty; give another --out, or --force to write over it.")
    return path


def pool_names(layout: str) -> tuple[list[str], list[str]]:
    """(the class names of ``layout``'s ground-truth pool by label, its test partners as ``gt:<name>``)."""
    from mesh.experiments.ground_truth.agents import pool_records  # noqa: PLC0415  heavy: the pool's manifest

    records = pool_records(layout)
    classes = {int(r["label"]): str(r["class"]) for r in records}
    return [classes[k] for k in sorted(classes)], [f"gt:{r['name']}" for r in records if r["split"] == "test"]


def game_line(w, game: int, t: int, title: str | None = None) -> str:  # noqa: ANN001 - a mesh.rollouts.watch.Watched
    """One game's line: who plays, the partner, the belief over strategies and the soups after step ``t``."""
    beliefs = w.beliefs
    if beliefs is None:
        belief = "no belief"
    else:
        row = beliefs[t + 1, game]
        belief = "belief " + " ".join(f"{n} {p:.2f}" for n, p in zip(w.strategy_names(), row, strict=True))
    return (f"{title or w.agent_name:<18} with {w.partner_title(game):<30} {belief:<28} "
            f"soups {int(w.soups[t + 1][game]):>2}  ({(t + 1) * STEP_S:4.1f} s)")


@contextmanager
def live_lines(quiet: bool, title: str | None = None):
    """``(on_step, finish)`` for :func:`mesh.rollouts.watch.watch`: on a terminal the games' lines redrawn
    on stderr as they play; ``finish(w)`` prints every game's final line on stdout."""
    console = stderr_console()
    live = None
    if not quiet and console.is_terminal:
        from rich.live import Live  # noqa: PLC0415  heavy: rich's live display, only on a terminal

        live = Live(console=console, transient=True, refresh_per_second=12, redirect_stdout=False)
        live.start()

    def on_step(t: int, w) -> None:  # noqa: ANN001
        if live is not None and t >= 0 and (t % LIVE_EVERY == LIVE_EVERY - 1 or t == w.horizon - 1):
            live.update("\n".join(game_line(w, g, t, title) for g in range(w.games)), refresh=True)

    def finish(w) -> None:  # noqa: ANN001
        if live is not None:
            live.update("")
        if not quiet:
            for g in range(w.games):
                typer.echo(game_line(w, g, w.steps - 1, title))
            sys.stdout.flush()

    try:
        yield on_step, finish
    finally:
        if live is not None:
            live.stop()


def summary_table(rows: list[dict], names: list[str]) -> list[str]:
    """The per-partner table: each agent's soups and fluency (both chefs active, the partner idle; docs/fluency.md)."""
    measures = (("soups_mean", "soups per game"), ("concurrent_s", "both active (s)"), ("human_idle_s", "partner idle (s)"))
    col = max(10, *(len(n) + 2 for n in names))
    block = max(col * len(names), *(len(m) + 2 for _, m in measures))
    first = max(26, *(len(r["title"]) + 2 for r in rows))
    head1 = " " * first + "".join(f"{m:>{block}}" for _, m in measures)
    head2 = f"{'partner':<{first}}" + "".join(f"{''.join(f'{n:>{col}}' for n in names):>{block}}" for _ in measures)
    lines = [head1, head2, "-" * len(head2)]
    by_partner: dict[str, dict[str, list[dict]]] = {}
    for r in rows:
        by_partner.setdefault(r["title"], {}).setdefault(r["who"], []).append(r)

    def cells(groups: dict[str, list[dict]]) -> str:
        out = ""
        for key, _ in measures:
            vals = "".join(f"{sum(r[key] for r in groups[n]) / len(groups[n]):>{col}.2f}" if groups.get(n) else " " * col
                           for n in names)
            out += f"{vals:>{block}}"
        return out

    for partner, groups in by_partner.items():
        lines.append(f"{partner:<{first}}" + cells(groups))
    everyone = {n: [r for r in rows if r["who"] == n] for n in names}
    return [*lines, "-" * len(head2), f"{'mean':<{first}}" + cells(everyone)]


@dataclass
class Scene:
    """What one table shows: ``agents`` ((title, name) pairs) each with every partner on ``layout``;
    ``classes`` name the partners' labels (a ground-truth pool's or the testbed's classes)."""

    layout: str
    agents: list[tuple[str, str]]
    partners: list[str]
    classes: list[str] | None = None
    test_members: list[str] = field(default_factory=list)  # the ground-truth pool's test partners


def scene_for(agents: list[tuple[str, str]], partners: list[str], layout: str) -> Scene:
    """A :class:`Scene` with its class names: the hidden-order testbed's conventions on its kitchens, a
    ground-truth pool's classes where a ``gt`` name plays."""
    if layout in HIDDEN_LAYOUTS:
        from mesh.experiments.hidden.family import family_of  # noqa: PLC0415  heavy: the testbed (numba)

        return Scene(layout, agents, partners, list(family_of(layout).classes))
    if any(n.startswith("gt") for n in [*partners, *(a for _, a in agents)]):
        classes, test = pool_names(layout)
        return Scene(layout, agents, partners, classes, test)
    return Scene(layout, agents, partners)


def play_and_show(scene: Scene, games: int, seed: int, agent_index: int, horizon: int, train_seed: int,
                  quiet: bool) -> list[tuple[str, object]]:
    """Every agent of ``scene`` with every partner, each game's line live; the (title,
    :class:`mesh.rollouts.watch.Watched`) runs. An agent's belief is named by the scene's classes where
    it is over them (the ground-truth agents', the testbed's cooks'), else ``strategy k``."""
    from mesh.rollouts.watch import watch  # noqa: PLC0415  heavy: torch, numba

    runs = []
    for title, name in scene.agents:
        over_classes = scene.layout in HIDDEN_LAYOUTS or name.startswith("gt")
        for partner in scene.partners:
            with live_lines(quiet, title) as (on_step, finish):
                w = watch(name, partner, scene.layout, games=games, seed=seed, agent_index=agent_index,
                          horizon=horizon, train_seed=train_seed, strategies=scene.classes if over_classes else None,
                          classes=scene.classes, belief=keeps_belief(name), on_step=on_step)
                finish(w)
            runs.append((title, w))
    return runs


def seat(agent_index: int | None, layout: str) -> int:
    """The agent's chef: as given (0 or 1; on a testbed kitchen only chef 0: on a hidden-order kitchen the
    one who does not see the orders, on a handover kitchen the one who hands onions over), else chef 0."""
    if layout in HIDDEN_LAYOUTS and agent_index == 1:
        why = "sees the orders" if layout in SIGNAL_KITCHENS else "takes the onions from a handover counter"
        kind = "hidden-order" if layout in SIGNAL_KITCHENS else "handover"
        raise typer.BadParameter(f"on the {kind} kitchen {layout} the agent is chef 0; chef 1, the partner, {why}.",
                                 param_hint="'--agent-index'")
    return agent_index or 0


def _rows(runs: list) -> list[dict]:
    return [{**w.game_summary(g), "layout": w.layout, "title": w.partner_title(g), "who": title}
            for title, w in runs for g in range(w.games)]


def gif_name(title: str, w, game: int, tag: str = "") -> str:  # noqa: ANN001 - a mesh.rollouts.watch.Watched
    """``mesh-with-gt-cook4<tag>.gif``: who played whom, as a file name."""
    return f"{title}-with-{w.members[game]}".replace(":", "-").replace(" ", "-").lower() + f"{tag}.gif"


def write_outputs(runs: list, folder: Path, gif_games: list[tuple[int, int]], frame: tuple[int, int, int] | None,
                  stride: int, tag: str = "") -> list[Path]:
    """summary<tag>.json, a GIF per (run, game) of ``gif_games``, ``frame`` (run, game, step) as frame.png,
    and belief<tag>.png (every game of the runs that keep a belief); the paths written."""
    from mesh.rollouts.belief_figure import write_belief_png  # noqa: PLC0415  heavy: matplotlib
    from mesh.rollouts.watch_render import write_frame, write_gif  # noqa: PLC0415  heavy: Pillow, the engine

    folder.mkdir(parents=True, exist_ok=True)
    written = [atomic_write_text(folder / f"summary{tag}.json", json.dumps(_rows(runs), indent=1) + "\n")]
    for r, g in gif_games:
        title, w = runs[r]
        written.append(write_gif(w, g, folder / gif_name(title, w, g, tag), stride=stride))
    if frame is not None:
        r, g, t = frame
        written.append(write_frame(runs[r][1], g, min(t, runs[r][1].steps), folder / "frame.png"))
    if any(w.beliefs is not None for _, w in runs):
        written.append(write_belief_png([w for _, w in runs], folder / f"belief{tag}.png"))
    return written


def record_if_tested(ctx: typer.Context, agents: list[str], partners: list[str], layout: str, test_members: list[str],
                     seed: int, games: int, folder: Path) -> None:
    """A line in the user's test ledger (and a note on stderr) when the games reached the test split."""
    from mesh.evaluate import test_ledger  # noqa: PLC0415  heavy: the evaluate floor

    members = [m.removeprefix("gt:") for m in test_members]
    if test_ledger.test_split_names([*agents, *partners], "train", members):
        say_recorded(test_ledger.record(invocation(ctx), agents, partners, [layout], {"seed": seed}, games=games,
                                        result=str(folder)))


def print_table(runs: list) -> None:
    """The per-partner table of ``runs`` (one layout), on stdout."""
    names = list(dict.fromkeys(title for title, _ in runs))
    first = runs[0][1]
    typer.echo("")
    typer.echo(f"per partner ({first.layout}, the agent as chef {first.agent_index}, {first.horizon} steps = "
               f"{first.horizon * STEP_S:.0f} s per game; fluency in seconds per game, docs/fluency.md):")
    for line in summary_table(_rows(runs), names):
        typer.echo(line)
    typer.echo("")


def named_share(runs: list, at_s: float = 10.0) -> tuple[int, int] | None:
    """(games whose partner's class the first agent's belief names after ``at_s`` seconds, games with a
    known class), or None where that agent keeps no belief over the classes."""
    import numpy as np  # noqa: PLC0415  heavy: numpy (not for --help)

    title = runs[0][0]
    hits = total = 0
    for who, w in runs:
        if who != title or w.beliefs is None or w.classes is None or w.strategies != w.classes:
            continue
        t = min(round(at_s / STEP_S), w.steps)
        for g, label in enumerate(w.labels):
            if label is not None:
                total += 1
                hits += int(np.argmax(w.beliefs[t, g]) == label)
    return (hits, total) if total else None


def in_short(runs: list) -> str:
    """One line: how often the belief named the class, and the mean soups of each agent."""
    first = runs[0][1]
    rows = _rows(runs)
    names = list(dict.fromkeys(title for title, _ in runs))
    mean = lambda xs: sum(xs) / len(xs)  # noqa: E731
    soups = ", ".join(f"{n} {mean([r['soups_mean'] for r in rows if r['who'] == n]):.2f}" for n in names)
    share = named_share(runs)
    named = "" if share is None else f"{names[0]}'s belief named the partner's class after 10 s in {share[0]} of {share[1]} games; "
    return f"{first.layout}: {named}soups per game {soups}"


def print_written(written: list[Path]) -> None:
    for path in written:
        typer.echo(f"wrote {portable_path(path)}")


def report(runs: list, written: list[Path], quiet: bool) -> None:
    """The summary table and the files written, on stdout."""
    if not quiet:
        print_table(runs)
        print_written(written)


def command(
    ctx: typer.Context,
    agent: str = typer.Option(..., "--agent", help="Agent name (gt-adapt, mesh, mesh-adapt, baseline, "
                              "signal-cook:adaptive, handover-cook:adaptive, ...)."),
    partner: str = typer.Option(..., "--partner", help="Partner name (gt:test, gt:server4, h_proxy, h_population, "
                                "signal:test, handover:test, ...)."),
    layout: str = typer.Option(..., "--layout", callback=layout_option(), help="The kitchen (also the "
                               f"hidden-order kitchens {', '.join(SIGNAL_KITCHENS)} and the handover kitchens "
                               f"{', '.join(HANDOVER_KITCHENS)})."),
    beside: str | None = typer.Option(None, "--beside", help="A second agent played with the same partners, "
                                      "for the table (e.g. baseline)."),
    games: int = typer.Option(1, "--games", min=1, help="Games (with a population partner: per member)."),
    seed: int = typer.Option(0, "--seed"),
    agent_index: int | None = typer.Option(None, "--agent-index", min=0, max=1, help="The agent's chef: 0 "
                                           "(default) or 1."),
    horizon: int = typer.Option(400, "--horizon", min=1, help="Steps per game (400 = 60 s)."),
    train_seed: int = typer.Option(0, "--train-seed", min=0, help="PPO training seed of the library's agents."),
    out: Path | None = typer.Option(None, "--out", help="Folder for the GIF, belief.png, frame.png and "
                                    "summary.json (default $MESH_CACHE/watch, replaced each run)."),
    force: bool = typer.Option(False, "--force", help="Write into --out even if it already holds files."),
    gif: str = typer.Option("first", "--gif", callback=choice("first", "all", "none"),
                            help="GIFs of the agent's games: first, all or none."),
) -> None:
    """Watch AGENT play with PARTNER: a live line per game (partner, belief, soups), a table, a GIF with the
    robot marked and its belief beside the kitchen, and belief.png (the belief over time per game)."""
    for name, option in ((agent, "--agent"), (partner, "--partner"), (beside, "--beside")):
        check(name, option, layout)
    index = seat(agent_index, layout)
    folder = output_folder(out, "watch", force)
    with loading("mesh watch"):
        import mesh.rollouts.watch  # noqa: F401, PLC0415  heavy: torch, numba (loaded behind the spinner)
    scene = scene_for([(agent, agent)] + ([(beside, beside)] if beside else []), [partner], layout)
    runs = play_and_show(scene, games, seed, index, horizon, train_seed, quiet=False)
    picks = {"first": [(0, 0)], "all": [(0, g) for g in range(runs[0][1].games)], "none": []}[gif]
    with loading("drawing the pictures"):
        written = write_outputs(runs, folder, picks, frame=(0, 0, FRAME_STEP), stride=2)
    record_if_tested(ctx, [a for _, a in scene.agents], [partner], layout, scene.test_members, seed, games, folder)
    report(runs, written, quiet=False)
