"""What ``mesh evaluate`` does once it runs (its options: :mod:`mesh.cli.evaluate`)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mesh.agents.registry import check_action_rule
from mesh.cli.actions.ledger import invocation
from mesh.cli.progress import progress, quiet_for
from mesh.env.layout import STUDY_LAYOUTS
from mesh.errors import MeshError
from mesh.evaluate import test_ledger
from mesh.evaluate.harness import evaluate
from mesh.experiments.ground_truth.agents import SPLITS, pool_records
from mesh.paths import portable_path
from mesh.policies.artifacts import writing_to


def _gt_test_members(names: list[str], layouts: list[str]) -> list[str]:
    """The ground-truth test partners among ``gt:<name>`` names (only those read the pool's manifest)."""
    named = [n.partition(":")[2] for n in names if n.startswith("gt:") and n.partition(":")[2] not in (*SPLITS, "irl")]
    if not named:
        return []
    return [r["name"] for lay in layouts for r in pool_records(lay) if r["split"] == "test" and r["name"] in named]


def command(ctx: typer.Context, agent: str, partner: str, layout: str | None, all_layouts: bool, games: int,
            seed: int, protocol: str, agent_index: list[int] | None, horizon: int,
            train_seed: list[int] | None, action_rule: str, as_json: bool, library: Path | None) -> None:
    """The work of ``mesh evaluate`` (its options: :mod:`mesh.cli.evaluate`)."""
    if all_layouts == (layout is not None):
        raise MeshError("give exactly one of --layout NAME or --all.")
    indices = agent_index or [0, 1]
    if any(i not in (0, 1) for i in indices):
        raise MeshError("--agent-index must be 0 or 1.")
    train_seeds = tuple(train_seed or [0])
    if any(s < 0 for s in train_seeds):
        raise MeshError("--train-seed must be at least 0.")
    rows = []
    with progress(f"evaluating {agent} with {partner}", quiet=quiet_for(as_json)) as step:
        with writing_to(None if library is None else Path(library).resolve()):  # DIR first, then shipped
            check_action_rule(action_rule)
            layouts = list(STUDY_LAYOUTS) if all_layouts else [layout]
            cells = [(lay, i) for lay in layouts for i in indices]
            step(0, total=len(cells))
            for lay, i in cells:
                step(0, description=f"evaluating {agent} with {partner} on {lay} (chef {i})")
                rows.append(evaluate(agent, partner, lay, games=games, seed=seed, agent_index=i, horizon=horizon,
                                     protocol=protocol, train_seeds=train_seeds, action_rule=action_rule))
                step()
            members = _gt_test_members([agent, partner], layouts)
            tested = test_ledger.test_split_names([agent, partner], protocol, members)
    if tested:  # before the numbers are shown: they have reached the test split
        test_ledger.record(invocation(ctx), [agent], [partner], layouts,
                           {"seed": seed, "train_seeds": list(train_seeds)}, games=games, protocol=protocol,
                           action_rule=action_rule, agent_index=indices,
                           library=None if library is None else portable_path(library))
    if as_json:
        typer.echo(json.dumps(rows))
        return
    for r in rows:
        typer.echo(f"{r['layout']:<22} agent={r['agent']} (chef {r['agent_index']}) partner={r['partner']}: "
                   f"soups {r['soups_mean']:.2f} ± {r['soups_sd']:.2f}, reward {r['reward_mean']:.1f} "
                   f"over {r['games']} games")
        if r.get("per_partner"):
            typer.echo(f"  {len(r['per_partner'])} population members, {r['games_per_partner']} games each; per member: "
                       + ", ".join(f"{m['member']} {m['soups_mean']:.2f}" for m in r["per_partner"]))
