"""``mesh evaluate``: play a library agent with a partner on the batched engine and summarise."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mesh.cli.ledger import invocation, say_recorded
from mesh.cli.options import agent_layouts, check_agent, choice, train_seed_problem
from mesh.cli.options import layout as layout_option
from mesh.cli.progress import loading, progress, quiet_for
from mesh.layout_names import FIXED_AGENT_SEATS, STUDY_LAYOUTS
from mesh.paths import portable_path

_click = typer.core._click  # the click that typer >= 0.29 ships


def _gt_test_members(names: list[str], layouts: list[str]) -> list[str]:
    """The ground-truth test partners among ``gt:<name>`` names (only those read the pool's manifest)."""
    from mesh.experiments.ground_truth.agents import SPLITS, pool_records  # noqa: PLC0415  heavy: torch

    named = [n.partition(":")[2] for n in names if n.startswith("gt:") and n.partition(":")[2] not in (*SPLITS, "irl")]
    if not named:
        return []
    return [r["name"] for lay in layouts for r in pool_records(lay) if r["split"] == "test" and r["name"] in named]


def command(
    ctx: typer.Context,
    agent: str = typer.Option(..., "--agent", help="Agent name (bc_all, h_proxy, h_all, bc:<k>, baseline, ...)."),
    partner: str = typer.Option(..., "--partner", help="Partner name (treated as the human for fluency): "
                                 "h_proxy, h_population, h_chef:<trial_id>:<player>, ..."),
    layout: str | None = typer.Option(None, "--layout", callback=layout_option(), help="One layout."),
    all_layouts: bool = typer.Option(False, "--all", help="All five study layouts."),
    games: int = typer.Option(100, "--games", min=1, help="Games per layout and player order (with "
                              "--partner h_population: per population member)."),
    seed: int = typer.Option(0, "--seed"),
    protocol: str = typer.Option("train", "--protocol", callback=choice("train", "all"), help="train or all: which library to load."),
    agent_index: list[int] | None = typer.Option(None, "--agent-index", help="0 or 1 (default both)."),
    horizon: int = typer.Option(400, "--horizon", min=1),
    train_seed: list[int] | None = typer.Option(None, "--train-seed", help="PPO training seed of the library "
                                                "(repeatable: games of every seed pooled; default 0)."),
    action_rule: str = typer.Option("sample", "--action-rule", callback=choice("sample", "argmax"), help="How the agent acts on its policy: sample "
                                    "(default, every learned agent) or argmax; partners always sample."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list, one object per (layout, agent_index)."),
    library: Path | None = typer.Option(None, "--library", exists=True, file_okay=False, help="Read agents from DIR/<protocol>/<layout>/ first "
                                        "(e.g. a `mesh train --out DIR` library), then from the shipped library."),
) -> None:
    """Soups, reward and fluency means of AGENT with PARTNER, both player orders, G games each."""
    if all_layouts == (layout is not None):
        raise _click.exceptions.UsageError("give exactly one of --layout NAME or --all.", ctx)
    indices = agent_index or [0, 1]
    if any(i not in (0, 1) for i in indices):
        raise typer.BadParameter("a chef is 0 or 1 (the engine's player index).", ctx, param_hint="'--agent-index'")
    train_seeds = tuple(train_seed or [0])
    if any(s < 0 for s in train_seeds):
        raise typer.BadParameter("a training seed is at least 0.", ctx, param_hint="'--train-seed'")
    # --all: the five study layouts, or the only layouts a name plays on (the hidden-order kitchens' agents)
    own = agent_layouts([partner, agent])
    layouts = list(own or STUDY_LAYOUTS) if all_layouts else [layout]
    for name, option in ((agent, "--agent"), (partner, "--partner")):  # before anything heavy loads
        check_agent(name, option, layouts, protocol, library)
    if (why := train_seed_problem([agent, partner], layouts, train_seeds, protocol, library)) is not None:
        raise typer.BadParameter(why, ctx, param_hint="'--train-seed'")
    # On a handover kitchen the agent is always the cook (chef 0); the partner's side has the pots.
    fixed = [lay for lay in layouts if lay in FIXED_AGENT_SEATS and FIXED_AGENT_SEATS[lay] not in indices]
    if fixed:
        raise typer.BadParameter(f"on {fixed[0]} the agent plays chef {FIXED_AGENT_SEATS[fixed[0]]} only.", ctx,
                                 param_hint="'--agent-index'")
    with loading("mesh evaluate", quiet=quiet_for(as_json)):
        from mesh.evaluate import test_ledger  # noqa: PLC0415  heavy: the evaluate floor
        from mesh.evaluate.harness import evaluate  # noqa: PLC0415  heavy: torch, numba
    read_first = None if library is None else Path(library).resolve()  # DIR first, then the shipped library
    rows = []
    with progress(f"evaluating {agent} with {partner}", quiet=quiet_for(as_json)) as step:
        from mesh.agents import registry  # noqa: PLC0415  heavy: loads the agent plugins
        from mesh.env.layout import load_layout  # noqa: PLC0415  heavy: numba

        if all_layouts and own is None:  # a plugin beyond the known ones may name its own layouts
            layouts = list(registry.agent_layouts(partner) or registry.agent_layouts(agent) or STUDY_LAYOUTS)
        # On a kitchen with hidden orders the seats are fixed: the agent plays the chef who does not see them;
        # on a handover kitchen, the cook's.
        cells = [(lay, i) for lay in layouts for i in indices
                 if load_layout(lay).order_seer != i and FIXED_AGENT_SEATS.get(lay, i) == i]
        step(0, total=len(cells))
        for lay, i in cells:
            step(0, description=f"evaluating {agent} with {partner} on {lay} (chef {i})")
            rows.append(evaluate(agent, partner, lay, games=games, seed=seed, agent_index=i, horizon=horizon,
                                 protocol=protocol, train_seeds=train_seeds, action_rule=action_rule,
                                 library=read_first))
            step()
        members = _gt_test_members([agent, partner], layouts)
        tested = test_ledger.test_split_names([agent, partner], protocol, members)
    if tested:  # before the numbers are shown: they have reached the test split
        say_recorded(test_ledger.record(invocation(ctx), [agent], [partner], layouts,
                                        {"seed": seed, "train_seeds": list(train_seeds)}, games=games,
                                        protocol=protocol, action_rule=action_rule, agent_index=indices,
                                        library=None if library is None else portable_path(library)))
    if as_json:
        typer.echo(json.dumps(rows))
        return
    for r in rows:
        typer.echo(f"{r['layout']:<22} agent={r['agent']} (chef {r['agent_index']}) partner={r['partner']}: "
                   f"soups {r['soups_mean']:.2f} ± {r['soups_sd']:.2f}, reward {r['reward_mean']:.1f} "
                   f"over {r['games']} game{'' if r['games'] == 1 else 's'}")
        if "human_idle_s" in r:  # the partner stands for the human (docs/fluency.md)
            typer.echo(f"  fluency per game: the partner idle {r['human_idle_s']:.1f} s, the agent idle "
                       f"{r['robot_idle_s']:.1f} s, both active {r['concurrent_s']:.1f} s, functional delay "
                       f"{r['functional_delay_s']:.2f} s")
        if r.get("per_partner"):
            typer.echo(f"  {len(r['per_partner'])} population members, {r['games_per_partner']} game{'' if r['games_per_partner'] == 1 else 's'} each; per member: "
                       + ", ".join(f"{m['member']} {m['soups_mean']:.2f}" for m in r["per_partner"]))
