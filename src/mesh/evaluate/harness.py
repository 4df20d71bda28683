"""The evaluation harness: :func:`evaluate` plays library agents by name (on
:func:`mesh.rollouts.play.play`) and summarises the games (soups per game, reward, fluency means)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mesh.agents.library import load
from mesh.agents.registry import DEFAULT_ACTION_RULE
from mesh.evaluate.population import games_for, holdout_strategies, per_partner
from mesh.rollouts.play import concat_rollouts, play, summarise


def evaluate(agent_name: str, partner_name: str, layout: str, games: int = 100, seed: int = 0,
             agent_index: int = 0, horizon: int = 400, protocol: str = "train", fluency: bool = True,
             train_seeds: tuple[int, ...] = (0,), action_rule: str | None = None, library: Path | None = None) -> dict:
    """Play library agents by name (:func:`mesh.agents.library.load`) and summarise the games.

    ``action_rule`` (``sample``/``argmax``; default: the library's, ``sample``) is the agent's; the
    partner stands for a person and keeps its own (BC partners sample). Both are read from the output
    library ``library`` first (e.g. ``mesh evaluate --library DIR``), then from the shipped one.

    With several ``train_seeds`` the PPO agents (and MESH's experts) of each training seed play
    ``games`` games and the summary pools them; ``seed_soups_means`` gives each seed's mean. With the
    partner ``h_population`` every member plays ``games`` games (game i with member i // games, the
    same seeds whatever the agent: paired) and ``per_partner`` splits the games by member
    (:func:`mesh.evaluate.population.per_partner`).
    """
    rolls, game_members, population = [], [], None
    for train_seed in train_seeds:
        agent = load(agent_name, layout, protocol=protocol, seed=seed, train_seed=train_seed, action_rule=action_rule,
                     library=library)
        partner = load(partner_name, layout, protocol=protocol, seed=seed + 1, train_seed=train_seed, library=library)
        n = games_for(partner, games)  # h_population: `games` games with every member
        population = partner.population if hasattr(partner, "games_per_member") else None
        rolls.append(play(agent, partner, layout, n, seed=seed + 7919 * agent_index, agent_index=agent_index,
                          horizon=horizon))
        game_members.append(getattr(partner, "game_members", None))
    roll = rolls[0] if len(rolls) == 1 else concat_rollouts(rolls)
    out = summarise(roll, agent_name, partner_name, fluency)
    if population is not None:
        out["games_per_partner"] = games * len(rolls)
        labels = getattr(population, "labels", None)  # a ground-truth pool: every partner's own label
        out["per_partner"] = per_partner(roll.soups, np.concatenate(game_members), population.members,
                                         holdout_strategies(layout) if labels is None else
                                         dict(zip(population.names, labels, strict=True)))
    out["protocol"] = protocol
    out["action_rule"] = action_rule or DEFAULT_ACTION_RULE
    out["seed"] = seed
    out["train_seeds"] = [int(s) for s in train_seeds]
    if len(rolls) > 1:
        out["seed_soups_means"] = [float(r.soups.mean()) for r in rolls]
    return out
