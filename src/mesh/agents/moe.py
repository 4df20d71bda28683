"""The MESH Mixture-of-Experts agent: the paper's Algorithm 2 (online strategy-adaptive MoE).

With a library of K strategy policies {π_k}, the agent keeps belief weights w (uniform at the
start) and, for every game of a batch, at each step:

1. plays a_R = argmax_a Σ_k w_k π^R_k(a | s_t) (``action_rule="argmax"``, as the paper writes it) or
   samples from that mixture (``"sample"``, the library default, the same rule as the baseline's:
   comparisons use one rule for every learned agent, docs/results.md);
2. after the partner's action a_H, updates the discounted mismatch of each expert's human model
   d_k ← γ d_k + [max_a π^H_k(a | s_t) − π^H_k(a_H | s_t)]
   (so d_k = Σ_j γ^(t−j) [max_a π^H_k(a|s_j) − π^H_k(a_H_j|s_j)]), where π^H_k is policy k
   evaluated from the partner's position;
3. normalises d̃_k = d_k / Σ_k d_k and sets w_k = (1 − d̃_k) / Σ_k (1 − d̃_k).

Rules where the algorithm is ill-defined (documented and tested):

* all d_k = 0 (no mismatch yet, e.g. before the first partner action, or every expert predicts
  every action perfectly): the weights are uniform;
* K = 1: the single expert has weight 1.

Two documented variants of the belief (not in the paper; measured in docs/results.md):

* ``human_models``: agents that give π^H_k instead of the experts (``mesh-bc`` uses strategy k's
  behaviour-cloned model ``bc_<k>``, the model of those humans, instead of the PPO policy
  trained to play with them);
* ``belief="likelihood"``: w_k ∝ exp(Σ_j γ^(t−j) log π^H_k(a_H_j | s_j)), a discounted Bayesian
  posterior, instead of Algorithm 2's inverted mismatch, whose weights stay near 1/K.

``response`` turns the agent into MESH-complement: instead of matching the inferred strategy k
with policy k, it acts with policy ``response[k]`` (for example the policy that the cross-play
matrix says does best with strategy k's partners); the belief inference is unchanged.
"""

from __future__ import annotations

import json

import numpy as np

from mesh.agents.registry import DEFAULT_ACTION_RULE, make_agent, register
from mesh.env.agent import Agent, sample_actions
from mesh.env.layout import Layout
from mesh.env.state import GameState
from mesh.policies import artifacts
from mesh.policies.mlp import softmax_rows

BELIEFS = ("mismatch", "likelihood")
LIKELIHOOD_FLOOR = 1e-4  # smallest action probability a human model is taken to give (no -inf)


class BeliefAgent(Agent):
    """An agent with a belief ``w`` (N, K) over the partner's strategy, its evidence ``d``, and (with
    ``record``) the belief after every observed step: what MoE and MESH-adapt share."""

    k: int

    def __init__(self, seed: int | None, k: int, record: bool):
        super().__init__(seed)
        self.record = record
        self.d = np.zeros((0, k))
        self.w = np.zeros((0, k))
        self.trace: list[np.ndarray] = []
        self._human_probs: np.ndarray | None = None

    def _start_beliefs(self) -> None:
        """Uniform beliefs and no evidence for the ``n`` games just reset."""
        self.d = np.zeros((self.n, self.k))
        self.w = np.full((self.n, self.k), 1.0 / self.k)
        self.trace = [self.w.copy()] if self.record else []
        self._human_probs = None

    def _believe(self, d: np.ndarray, w: np.ndarray) -> None:
        """The evidence and beliefs after one observed step (the step's human-model cache spent)."""
        self.d, self.w = d, w
        self._human_probs = None
        if self.record:
            self.trace.append(self.w.copy())

    def beliefs(self) -> np.ndarray:
        return self.w.copy()

    def belief_trace(self) -> np.ndarray:
        """Beliefs after every observed step, shape (T + 1, N, K) (the first row is uniform)."""
        return np.stack(self.trace) if self.trace else np.zeros((0, self.n, self.k))


class MoEAgent(BeliefAgent):
    """Belief-weighted mixture over strategy experts, adapting online to the partner's actions.

    ``experts`` are agents whose ``action_probs`` depend only on (state, obs) and ``index``: the
    same objects are queried from the agent's position (π^R_k) and, with their index swapped, from
    the partner's position (π^H_k). ``gamma`` is the discounted-memory factor.
    """

    name = "mesh"

    def __init__(self, experts: list[Agent], gamma: float = 0.9, action_rule: str = "argmax",
                 record: bool = True, seed: int | None = None, response: list[int] | None = None,
                 human_models: list[Agent] | None = None, belief: str = "mismatch"):
        super().__init__(seed, len(experts), record)
        if not experts:
            raise ValueError("the MoE agent needs at least one expert")
        if human_models is not None and len(human_models) != len(experts):
            raise ValueError(f"give one human model per expert ({len(experts)}), got {len(human_models)}")
        if belief not in BELIEFS:
            raise ValueError(f"belief must be one of {', '.join(BELIEFS)}, got {belief!r}")
        self.human_models = human_models
        self.belief = belief
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
        if action_rule not in ("argmax", "sample"):
            raise ValueError(f"action_rule must be 'argmax' or 'sample', got {action_rule!r}")
        self.experts = experts
        k = len(experts)
        self.response = np.arange(k) if response is None else np.asarray(response, dtype=np.int64)
        if self.response.shape != (k,) or self.response.min() < 0 or self.response.max() >= k:
            raise ValueError(f"response must map each of the {k} strategies to one of the {k} policies")
        # robot weights = beliefs @ R, where R[k, response[k]] = 1
        self._response_matrix = np.zeros((k, k))
        self._response_matrix[np.arange(k), self.response] = 1.0
        self.gamma = float(gamma)
        self.action_rule = action_rule

    @property
    def k(self) -> int:
        return len(self.experts)

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        for e in self.experts + (self.human_models or []):
            e.reset(layout, self.index)
        self._start_beliefs()

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        """The belief-weighted mixture Σ_k w_k π^R_k(·|s) (N, 6); also caches π^H_k(·|s) for observe."""
        robot = seat_probs(self.experts, state, obs, self.index)
        self._human_probs = seat_probs(self.human_models or self.experts, state, obs, 1 - self.index)
        return np.einsum("nk,kna->na", self.w @ self._response_matrix, robot)

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        return act_by_rule(self.action_probs(state, obs), self.action_rule, self.rng)

    def observe(self, joint_actions: np.ndarray, result) -> None:
        """Update the beliefs from the partner's action at the state the agent just acted in."""
        if self._human_probs is None:
            return
        n = self.n
        a_h = np.asarray(joint_actions)[np.arange(n), 1 - self.index]
        hp = self._human_probs  # (K, N, 6)
        if self.belief == "mismatch":
            mismatch = hp.max(axis=2) - hp[:, np.arange(n), a_h]  # (K, N), >= 0
            d = self.gamma * self.d + mismatch.T
            self._believe(d, weights_from_mismatch(d))
        else:  # d holds the discounted log-likelihood of the partner's actions under each model
            self._believe(*likelihood_update(self.d, hp, a_h, self.gamma))


def seat_probs(agents: list[Agent], state: GameState, obs: np.ndarray, index: int) -> np.ndarray:
    """(K, N, 6) action probabilities of each agent as if it played the chef at ``index``."""
    out = np.empty((len(agents), state.n, 6))
    for j, e in enumerate(agents):
        saved = e.index
        e.index = index
        try:
            out[j] = e.action_probs(state, obs)
        finally:
            e.index = saved
    return out


def act_by_rule(probs: np.ndarray, rule: str, rng: np.random.Generator) -> np.ndarray:
    """Actions (N,) from action distributions (N, 6) under ``rule``: ``argmax`` or ``sample``."""
    if rule == "argmax":
        return np.argmax(probs, axis=1).astype(np.int64)
    return sample_actions(probs, rng)


def likelihood_update(d: np.ndarray, human_probs: np.ndarray, a_h: np.ndarray,
                      gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """One step of the discounted posterior: d ← γ d + log π^H_k(a_H | s) (floored); returns (d, softmax(d))."""
    like = human_probs[:, np.arange(len(a_h)), a_h]  # (K, N)
    d = gamma * d + np.log(np.maximum(like, LIKELIHOOD_FLOOR)).T
    return d, softmax_rows(d)


def weights_from_mismatch(d: np.ndarray) -> np.ndarray:
    """Algorithm 2's normalise-invert-renormalise of discounted mismatches d (N, K) into weights."""
    n, k = d.shape
    if k == 1:
        return np.ones((n, 1))
    total = d.sum(axis=1, keepdims=True)
    safe = np.where(total > 0, total, 1.0)
    d_tilde = d / safe
    inv = 1.0 - d_tilde
    w = inv / inv.sum(axis=1, keepdims=True)  # Σ(1 − d̃) = K − 1 > 0
    return np.where(total > 0, w, 1.0 / k)


def strategy_count(layout: str, protocol: str = "train", library: artifacts.Library = None) -> int:
    """How many strategy policies (``strategy_<k>.pt``) the library (``library`` first) holds for a layout."""
    k = 0
    while artifacts.artifact_path(protocol, layout, f"strategy_{k}", library=library).exists():
        k += 1
    if k == 0:
        raise artifacts.missing_error("strategy_0", layout, protocol)
    return k


def complement_response(layout: str, protocol: str = "train", library: artifacts.Library = None) -> list[int] | None:
    """MESH-complement's mapping strategy k -> best policy, from the committed cross-play matrix."""
    path = artifacts.artifact_path(protocol, layout, "crossplay", suffix=".json", library=library)
    if not path.exists():
        raise artifacts.missing_error("crossplay", layout, protocol,
                                      command=f"mesh reproduce --layout {layout} --protocol {protocol}")
    return [int(r) for r in json.loads(path.read_text())["response"]]


HUMAN_MODELS = ("policy", "bc")


def _mesh_factory(name: str, complement: bool = False, default_human_model: str = "policy",
                  default_belief: str = "mismatch", default_gamma: float = 0.9):
    def factory(layout: Layout, arg=None, seed=None, protocol: str = "train", gamma: float | None = None,
                action_rule: str | None = None, train_seed: int = 0, human_model: str | None = None,
                belief: str | None = None, library: artifacts.Library = None, **kw) -> MoEAgent:
        action_rule = action_rule or DEFAULT_ACTION_RULE
        gamma = default_gamma if gamma is None else gamma
        human = human_model or default_human_model
        if human not in HUMAN_MODELS:
            raise ValueError(f"human_model must be one of {', '.join(HUMAN_MODELS)}, got {human!r}")
        k = strategy_count(layout.name, protocol, library)
        experts = [make_agent(f"strategy:{j}", layout, seed=None if seed is None else seed + j, protocol=protocol,
                              train_seed=train_seed, library=library) for j in range(k)]
        humans = None
        if human == "bc":
            humans = [make_agent(f"bc:{j}", layout, protocol=protocol, library=library) for j in range(k)]
        response = complement_response(layout.name, protocol, library) if complement else None
        agent = MoEAgent(experts, gamma=gamma, action_rule=action_rule, seed=seed, response=response,
                         human_models=humans, belief=belief or default_belief)
        agent.name = name
        return agent

    return factory


def _register() -> None:
    register("mesh", _mesh_factory("mesh"))  # Algorithm 2 as the paper writes it
    register("mesh-complement", _mesh_factory("mesh-complement", complement=True))
    # The variants' γ = 0.99 was chosen by identification accuracy against the bc:<k> partners
    # (train-split models only; docs/results.md): 0.9 forgets too fast to tell strategies apart.
    register("mesh-bc", _mesh_factory("mesh-bc", default_human_model="bc", default_gamma=0.99))  # π^H_k = bc_<k>
    register("mesh-bayes", _mesh_factory("mesh-bayes", default_human_model="bc", default_belief="likelihood",
                                               default_gamma=0.99))


_register()
