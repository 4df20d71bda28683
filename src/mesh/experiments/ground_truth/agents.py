"""Ground-truth partners and the agents that answer them, by name (:mod:`mesh.experiments.ground_truth.pool`).

This module is the ``mesh.agents`` entry point ``ground-truth`` (pyproject.toml): the agent registry
imports it before it looks a name up, and it registers its names with the public
:func:`mesh.agents.registry.register`, so ``mesh.agents.load`` / ``make_agent`` know them.

Partners (stand-ins for people whose strategy is known by construction):

* ``gt:<split>`` (``gt:train``, ``gt:validation``, ``gt:test``): every partner of that split, one per
  game (:class:`mesh.agents.members.PopulationAgent` over a
  :class:`mesh.agents.members.PolicyPool`, so ``mesh evaluate`` reports per partner);
* ``gt:<name>`` (e.g. ``gt:cook4``): one partner;
* ``gt:irl``: partners trained on each found strategy's IRL weights θ_k — the library's
  ``strategy:<k>`` policies (PPO on θ_k with the task reward, training seed 0), labelled k (labels of
  the people's strategies, not of the pool's classes).

Agents (PPO training seed ``train_seed`` as for every library policy):

* ``gt_generalist``: the baseline fine-tuned with every training partner; ``gt_br:<k>``: fine-tuned
  with the training partners of class k (the best response to the class);
* ``gt-adapt``: :class:`mesh.agents.adaptive.AdaptiveAgent` over ``gt_generalist`` and the
  ``gt_br:<k>``, its belief's human model of class k the mixture of that class's training
  partners; rule and threshold from the validation choice (``gt_adapt.json``) or, without one,
  commit to the believed class's response at 0.9;
* ``gt-mesh``: Algorithm 2 over the ``gt_br:<k>`` (the experts are their own human models);
* ``gt-mesh-bayes``: the same experts with the class mixtures as human models and the discounted
  posterior (γ 0.99).
"""

from __future__ import annotations

import json

from mesh.agents.adaptive import AdaptiveAgent
from mesh.agents.members import MixtureAgent, PolicyPool, PopulationAgent
from mesh.agents.moe import MoEAgent, strategy_count
from mesh.agents.ppo_agent import load_ppo_policy, ppo_factory
from mesh.agents.registry import DEFAULT_ACTION_RULE, register
from mesh.env.agent import Agent
from mesh.env.layout import Layout
from mesh.errors import MeshError
from mesh.policies import artifacts
from mesh.policies.ppo import PPOPolicy

POOL = "ground_truth"  # file stem of the partner pool
GENERALIST = "gt_generalist"
BR = "gt_br_{k}"
SPLITS = ("train", "validation", "test")
CHOICE = "gt_adapt"  # <layout>/gt_adapt.json: gt-adapt's validated rule
DEFAULT_CHOICE = {"rule": "commit", "threshold": 0.9, "gamma": 0.99}


def pool_command(layout: str) -> str:
    """The command that trains ``layout``'s pool (named in the missing-artefact error)."""
    return f"mesh run ground-truth --layout {layout} --out src/mesh/pretrained"


def _pool_file(layout: str, library: artifacts.Library = None):
    return artifacts.require(artifacts.artifact_path("train", layout, POOL, library=library), POOL, layout, "train", pool_command(layout))


def pool_records(layout: str, library: artifacts.Library = None) -> list[dict]:
    """The partner records of the pool's manifest (name, label, class, split, weights), no policy loaded
    (the pool of the output library ``library`` first, as every function here)."""
    return json.loads(_pool_file(layout, library).with_suffix(".json").read_text())["partners"]


def load_pool(layout: str, library: artifacts.Library = None) -> tuple[list[dict], list]:
    """(partner records of the manifest: name, label, class, split, weights; their PPO policies)."""
    payload = artifacts.load_model(_pool_file(layout, library))
    return pool_records(layout, library), [PPOPolicy.from_payload(p) for p in payload["partners"]]


def class_count(layout: str, library: artifacts.Library = None) -> int:
    """How many style classes the layout's pool has."""
    pt = artifacts.require(artifacts.artifact_path("train", layout, POOL, library=library), POOL, layout, "train", pool_command(layout))
    return len(json.loads(pt.with_suffix(".json").read_text())["classes"])


def pool_agent(layout: str, split: str | None = None, label: int | None = None, name: str | None = None,
               seed: int | None = None, greedy: bool = False, library: artifacts.Library = None) -> PopulationAgent:
    """The pool's partners of ``split`` (and class ``label``), or the one partner ``name``, as one partner."""
    records, policies = load_pool(layout, library)
    keep = [j for j, r in enumerate(records)
            if (split is None or r["split"] == split) and (label is None or r["label"] == label)
            and (name is None or r["name"] == name)]
    if not keep:
        names = ", ".join(r["name"] for r in records)
        what = f"'{name}'" if name else f"of split {split}" + ("" if label is None else f" and class {label}")
        raise MeshError(f"no ground-truth partner {what} in {layout}; name a split ({', '.join(SPLITS)}, irl) "
                        f"or a partner ({names}).")
    pool = PolicyPool([policies[j] for j in keep], [f"gt:{records[j]['name']}" for j in keep],
                      [int(records[j]["label"]) for j in keep])
    return PopulationAgent(pool, seed=seed, greedy=greedy, unstick=False, name=f"gt:{name or split or 'all'}")


def class_models(layout: str, library: artifacts.Library = None) -> list[Agent]:
    """One human model per class: the mixture of that class's training partners."""
    records, policies = load_pool(layout, library)
    k = class_count(layout, library)
    return [MixtureAgent([p for r, p in zip(records, policies, strict=True) if r["split"] == "train" and r["label"] == c],
                         name=f"gt-model:{c}") for c in range(k)]


_br = ppo_factory(BR, "gt_br", index="a class index", fixed_protocol="train")
_generalist = ppo_factory(GENERALIST, GENERALIST, fixed_protocol="train")


def responses(layout: Layout, train_seed: int = 0, greedy: bool = False, library: artifacts.Library = None) -> list[Agent]:
    """``gt_br:<k>`` for every class."""
    return [_br(layout, k, greedy=greedy, train_seed=train_seed, library=library)
            for k in range(class_count(layout.name, library))]


def load_choice(layout: str, library: artifacts.Library = None) -> dict:
    """gt-adapt's validated rule (``gt_adapt.json``), or :data:`DEFAULT_CHOICE`."""
    path = artifacts.artifact_path("train", layout, CHOICE, suffix=".json", library=library)
    return json.loads(path.read_text())["choice"] if path.exists() else dict(DEFAULT_CHOICE)


def adaptive(layout: Layout, train_seed: int = 0, seed: int | None = None, action_rule: str = DEFAULT_ACTION_RULE,
             library: artifacts.Library = None, **choice) -> AdaptiveAgent:
    """gt-adapt: the generalist, or the believed class's response (see the module doc)."""
    conf = {**load_choice(layout.name, library), **{k: v for k, v in choice.items() if v is not None}}
    greedy = action_rule == "argmax"
    brs = responses(layout, train_seed, greedy, library)
    policies = [_generalist(layout, greedy=greedy, train_seed=train_seed, library=library), *brs]
    k = len(brs)
    agent = AdaptiveAgent(policies, class_models(layout.name, library), conf.get("response", list(range(1, k + 1))),
                          gamma=float(conf["gamma"]), threshold=float(conf["threshold"]), rule=conf["rule"],
                          action_rule=action_rule, seed=seed)
    agent.name = "gt-adapt"
    return agent


def irl_partners(layout: str, seed: int | None = None, greedy: bool = False,
                 library: artifacts.Library = None) -> PopulationAgent:
    """The strategy policies ``strategy:<k>`` (trained on θ_k) as one labelled pool partner."""
    k = strategy_count(layout, "train", library)
    pool = PolicyPool([load_ppo_policy(f"strategy_{j}", layout, "train", 0, library) for j in range(k)],
                      [f"gt:irl{j}" for j in range(k)], list(range(k)))
    return PopulationAgent(pool, seed=seed, greedy=greedy, unstick=False, name="gt:irl")


def _partner_factory(layout: Layout, arg=None, seed=None, greedy: bool = False, library: artifacts.Library = None, **kw) -> Agent:
    if not arg:
        raise MeshError(f"agent 'gt' needs a split or a partner, e.g. gt:test ({', '.join(SPLITS)}, irl).")
    if arg == "irl":
        return irl_partners(layout.name, seed, greedy, library)
    return pool_agent(layout.name, split=arg if arg in SPLITS else None, name=None if arg in SPLITS else arg,
                      seed=seed, greedy=greedy, library=library)


def _adapt_factory(layout: Layout, arg=None, seed=None, train_seed: int = 0, action_rule: str | None = None,
                   threshold: float | None = None, rule: str | None = None, gamma: float | None = None, library: artifacts.Library = None, **kw):
    return adaptive(layout, train_seed, seed, action_rule or DEFAULT_ACTION_RULE, library, threshold=threshold,
                    rule=rule, gamma=gamma)


def _mesh_factory(bayes: bool):
    def factory(layout: Layout, arg=None, seed=None, train_seed: int = 0, action_rule: str | None = None,
                gamma: float | None = None, library: artifacts.Library = None, **kw) -> MoEAgent:
        agent = MoEAgent(responses(layout, train_seed, library=library), gamma=(0.99 if bayes else 0.9) if gamma is None else gamma,
                         action_rule=action_rule or DEFAULT_ACTION_RULE, seed=seed,
                         human_models=class_models(layout.name, library) if bayes else None,
                         belief="likelihood" if bayes else "mismatch")
        agent.name = "gt-mesh-bayes" if bayes else "gt-mesh"
        return agent
    return factory


register("gt", _partner_factory, form="<name>")
register("gt_br", _br, form="<k>")
register(GENERALIST, _generalist)
register("gt-adapt", _adapt_factory)
register("gt-mesh", _mesh_factory(False))
register("gt-mesh-bayes", _mesh_factory(True))

__all__ = ["POOL", "GENERALIST", "BR", "SPLITS", "load_pool", "pool_records", "pool_agent", "class_models", "responses", "adaptive",
           "class_count", "load_choice"]
