"""MESH-adapt: a generalist-first adaptive partner (beyond the paper; docs/moe.md).

The agent holds K + 1 policies, ``policies[0]`` the generalist (the PPO_BC ``baseline``, or
``popgen``, the baseline fine-tuned with a population of train-split chefs, where validation
chose it) and
``policies[1 + j]`` the strategy policy ``strategy:<j>``, and K human models ``bc_<k>`` (strategy
k's behaviour-cloned humans). For every game it keeps a discounted posterior over the partner's
strategy from the partner's actions,

    w_k ∝ exp(Σ_j γ^(t−j) log π^H_k(a_H_j | s_j))      (uniform before the first action)

and acts with one of two rules:

* ``commit`` (default): the policy ``response[i][k*]`` (i: the chef the agent plays) of the
  believed strategy k* = argmax_k w_k once w_k* ≥ ``threshold``, else the generalist; re-decided
  every step;
* ``mix``: the mixture Σ_k w_k π_response[i][k].

``response[i][k]`` names, for each position and strategy, the policy that served most soups with
validation chefs (train-split people, never the held-out population) whom the belief took for
strategy k; 0 (the generalist) wherever no policy did better. With ``response`` all 0 the agent plays exactly as the
baseline does (the same probabilities and the same random draws).

Its action rule is the library's (``sample`` by default): it samples from (or takes the argmax of)
the chosen policy's distribution, as every learned agent in a comparison does.
"""

from __future__ import annotations

import json

import numpy as np

from mesh.agents.moe import BeliefAgent, act_by_rule, likelihood_update, seat_probs, strategy_count
from mesh.agents.registry import DEFAULT_ACTION_RULE, make_agent, register
from mesh.env.agent import Agent
from mesh.env.layout import Layout
from mesh.env.state import GameState
from mesh.policies import artifacts

RULES = ("commit", "mix")
NAME = "mesh-adapt"
CHOICE_FILE = "adaptive"  # <layout>/adaptive.json in the train library: the validated choice


class AdaptiveAgent(BeliefAgent):
    """Generalist unless the belief over the partner's strategy is sure enough; see the module doc."""

    name = NAME

    def __init__(self, policies: list[Agent], human_models: list[Agent], response: list[int],
                 gamma: float = 0.99, threshold: float = 0.9, rule: str = "commit",
                 action_rule: str = "sample", record: bool = True, seed: int | None = None):
        k = len(human_models)
        super().__init__(seed, k, record)
        if len(policies) != k + 1:
            raise ValueError(f"give the generalist and one policy per strategy ({k + 1}), got {len(policies)}")
        table = np.asarray(response, np.int64)
        table = np.stack([table, table]) if table.ndim == 1 else table
        if table.shape != (2, k) or table.min() < 0 or table.max() > k:
            raise ValueError(f"response must map each of the {k} strategies (per position or for both) "
                             f"to a policy 0..{k}")
        if rule not in RULES:
            raise ValueError(f"rule must be one of {', '.join(RULES)}, got {rule!r}")
        if action_rule not in ("argmax", "sample"):
            raise ValueError(f"action_rule must be 'argmax' or 'sample', got {action_rule!r}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
        self.policies = policies
        self.human_models = human_models
        self.response = table  # (2, K): policy of strategy k when playing chef 0 / chef 1
        self.gamma = float(gamma)
        self.threshold = float(threshold)
        self.rule = rule
        self.action_rule = action_rule
        self.chosen = np.zeros(0, np.int64)

    @property
    def k(self) -> int:
        return len(self.human_models)

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        for a in self.policies + self.human_models:
            a.reset(layout, self.index)
        self._start_beliefs()
        self.chosen = np.zeros(self.n, np.int64)

    def policy_weights(self) -> np.ndarray:
        """(N, K + 1) weight of each policy in every game's action distribution at this step."""
        rows = np.arange(self.n)
        resp = self.response[self.index]  # (N, K)
        out = np.zeros((self.n, self.k + 1))
        if self.rule == "mix":
            np.add.at(out, (np.repeat(rows, self.k), resp.ravel()), self.w.ravel())
            return out
        best = self.w.argmax(axis=1)
        pick = np.where(self.w[rows, best] >= self.threshold, resp[rows, best], 0)
        self.chosen = pick
        out[rows, pick] = 1.0
        return out

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        weights = self.policy_weights()
        used = np.flatnonzero(weights.sum(axis=0) > 0)  # policies no game uses now are not evaluated
        mix = np.zeros((obs.shape[0], 6))
        for j in used:
            mix += weights[:, j : j + 1] * self.policies[j].action_probs(state, obs)
        self._human_probs = seat_probs(self.human_models, state, obs, 1 - self.index)
        return mix

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        return act_by_rule(self.action_probs(state, obs), self.action_rule, self.rng)

    def observe(self, joint_actions: np.ndarray, result) -> None:
        if self._human_probs is None:
            return
        a_h = np.asarray(joint_actions)[np.arange(self.n), 1 - self.index]
        self._believe(*likelihood_update(self.d, self._human_probs, a_h, self.gamma))


def load_choice(layout: str, protocol: str = "train", library: artifacts.Library = None) -> dict:
    """The validated configuration of ``layout`` (``<layout>/adaptive.json``: response, threshold,
    gamma, rule), written by ``mesh run select-adaptive``; a plain generalist
    (response all 0) if none is in the library."""
    path = artifacts.artifact_path(protocol, layout, CHOICE_FILE, suffix=".json", library=library)
    if path.exists():
        return json.loads(path.read_text())["choice"]
    return {"response": [0] * strategy_count(layout, protocol, library), "threshold": 0.9, "gamma": 0.99, "rule": "commit",
            "generalist": "baseline"}


def build(layout: Layout, protocol: str = "train", train_seed: int = 0, seed: int | None = None,
          action_rule: str = "sample", human_models: list[Agent] | None = None, library: artifacts.Library = None,
          **choice) -> AdaptiveAgent:
    """MESH-adapt from the library: the baseline and strategy policies of ``train_seed``, the
    ``bc_<k>`` human models (or ``human_models``), and the validated choice overridden by ``choice``."""
    conf = {**load_choice(layout.name, protocol, library), **{k: v for k, v in choice.items() if v is not None}}
    k = int(np.asarray(conf["response"]).shape[-1])
    greedy = action_rule == "argmax"
    generalist = conf.get("generalist", "baseline")
    policies = [make_agent(generalist, layout, protocol=protocol, train_seed=train_seed, greedy=greedy, library=library)]
    policies += [make_agent(f"strategy:{j}", layout, protocol=protocol, train_seed=train_seed, greedy=greedy,
                            library=library) for j in range(k)]
    humans = human_models or [make_agent(f"bc:{j}", layout, protocol=protocol, library=library) for j in range(k)]
    return AdaptiveAgent(policies, humans, np.asarray(conf["response"]).tolist(), gamma=float(conf["gamma"]),
                         threshold=float(conf["threshold"]), rule=conf["rule"], action_rule=action_rule, seed=seed)


def _factory(layout: Layout, arg=None, seed=None, protocol: str = "train", train_seed: int = 0,
             action_rule: str | None = None, gamma: float | None = None, threshold: float | None = None,
             rule: str | None = None, response: list[int] | None = None, generalist: str | None = None,
             library: artifacts.Library = None, **kw) -> AdaptiveAgent:
    return build(layout, protocol, train_seed, seed, action_rule or DEFAULT_ACTION_RULE, library=library, gamma=gamma,
                 threshold=threshold, rule=rule, response=response, generalist=generalist)


def _register() -> None:
    register(NAME, _factory)


_register()
