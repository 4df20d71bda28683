"""The testbed's partners and cooks by name (the ``mesh.agents`` entry point ``hidden``).

* ``signal:<split>`` (``signal:train``, ``signal:validation``, ``signal:test``): every signalling
  partner of that split, one per block of games (``mesh evaluate`` reports per partner);
  ``signal:<style>`` (e.g. ``signal:left-onion-5``): one partner;
  ``signal-switch:<split>``: the same partners, each swapping its convention half-way (step 200);
* ``signal-cook:<mode>``: the scripted cook of :mod:`mesh.experiments.hidden.cooks`
  (``matched:0``, ``matched:1``, ``onion``, ``tomato``, ``coin``, ``adaptive``, ``permuted``);
* the trained cooks of :mod:`mesh.experiments.hidden.train` (``train_seed=S`` as for every library
  policy): ``hidden_br:<c>``, ``hidden_generalist``, ``hidden_history``; and over the responses,
  ``hidden-adapt`` (the label-given adaptive cook: :class:`BeliefCook` playing the response of the
  more likely class of :class:`mesh.experiments.hidden.belief.ConventionBelief`) and
  ``hidden-permuted`` (the same with the classes swapped: the belief must point the right way);
  ``hidden-mesh`` (MESH from data, :class:`MeshCook`: strategies found by HMM + K-means in team
  games, a BC human model each, the belief over them and each strategy's response;
  :mod:`mesh.experiments.hidden.models`) and ``hidden-mesh-permuted``.

The second family (:mod:`mesh.experiments.hidden.handover`, kitchens ``handover_*``) has its own
partners, ``handover:<split|style>`` and ``handover-switch:<split|style>``, and scripted cooks
``handover-cook:<mode>``; the trained names above play on its kitchens too, each from the library
of that kitchen. They play only on the testbed's kitchens; elsewhere the name is refused in one
sentence.
"""

from __future__ import annotations

import numpy as np

from mesh.agents.ppo_agent import PPOAgent
from mesh.agents.registry import register
from mesh.env.agent import Agent, sample_actions
from mesh.env.features import N_FEATURES
from mesh.env.layout import Layout
from mesh.env.state import GameState
from mesh.errors import MeshError
from mesh.experiments.hidden.family import HANDOVER, LAYOUTS, SIGNAL, family_of
from mesh.experiments.hidden.models import load_models
from mesh.experiments.hidden.train import BR, GENERALIST, HISTORY
from mesh.learn.history import HistoryAgent
from mesh.policies import artifacts
from mesh.policies.ppo import PPOPolicy

SPLITS = ("train", "validation", "test")
SWITCH_AT = 200


class UnknownPartnerError(ValueError):
    """Raised for a signalling partner name that names no split or style."""


def partner(arg: str | None, layout: Layout, seed: int | None = None, switch_at: int | None = None) -> Agent:
    """The partners named ``arg`` (a split or one style's name) on ``layout``, of its family."""
    fam = family_of(layout.name)  # refuses a layout that is not a testbed kitchen
    styles = fam.draw_styles()
    if arg in SPLITS:
        chosen = [s for s in styles if s.split == arg]
    else:
        chosen = [s for s in styles if s.name == arg]
    if not chosen:
        what = "signalling" if fam is SIGNAL else fam.partner_tag  # as mesh.cli.options says it
        raise MeshError(f"unknown {what} partner '{arg}'; name a split ({', '.join(SPLITS)}) or a style "
                        f"({styles[0].name} … {styles[-1].name}).")
    tag = f"{fam.partner_tag}-switch" if switch_at is not None else fam.partner_tag
    return fam.partner(chosen, seed=seed, switch_at=switch_at, name=f"{tag}:{arg}")


def _partners(layout: Layout, arg: str | None = None, seed: int | None = None, **kw) -> Agent:
    return partner(arg, layout, seed)


def _switch(layout: Layout, arg: str | None = None, seed: int | None = None, **kw) -> Agent:
    return partner(arg, layout, seed, switch_at=SWITCH_AT)


def _cook(layout: Layout, arg: str | None = None, seed: int | None = None, **kw) -> Agent:
    return family_of(layout.name).cook(arg or "", seed=seed)


def load_cook_policy(name: str, layout: str, train_seed: int = 0, library: artifacts.Library = None) -> PPOPolicy:
    """A trained testbed cook's actor (``hidden_br_0``, ``hidden_generalist``, ...) from the library."""
    file = artifacts.seeded_name(name, train_seed)
    cmd = f"mesh run hidden-train --out DIR --layout {layout} --seed {int(train_seed)}"
    path = artifacts.require(artifacts.artifact_path("train", layout, file, library=library), file, layout, "train", cmd)
    return PPOPolicy.from_payload(artifacts.load_model(path))


class BeliefCook(Agent):
    """Plays, in every game, the response (``experts[c]``) of the class its belief names.

    ``mode``: ``adaptive`` (the more likely class; while the belief is even, a class drawn per game),
    ``permuted`` (the less likely one), ``oracle`` (a class drawn per game until step ``reveal_at``,
    then the partner's true class, read from ``partner.game_labels``: the caller sets ``partner``).
    """

    name = "hidden-adapt"

    def __init__(self, experts: list, mode: str = "adaptive", seed: int | None = None, greedy: bool = False,
                 reveal_at: int = 0, name: str | None = None):
        super().__init__(seed)
        self.experts, self.mode, self.greedy, self.reveal_at = experts, mode, greedy, int(reveal_at)
        self.partner: Agent | None = None
        self._state: GameState | None = None
        if name:
            self.name = name

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        fam = family_of(layout.name)
        self.belief = fam.belief(fam.kitchen(layout.name))
        self.belief.reset(self.n)
        self._coin = self.rng.integers(0, len(fam.classes), self.n)
        self._t = 0
        # responses trained with the history window see it here too (filled whichever response plays)
        self.memory = fam.window(layout.name) if any(_remembers(e) for e in self.experts) else None
        if self.memory is not None:
            self.memory.reset(self.n)

    def beliefs(self) -> np.ndarray:
        return self.belief.probs()

    def choice(self) -> np.ndarray:
        """(N,) the class whose response plays in each game now."""
        lb = self.belief.log_belief
        top = np.sort(lb, axis=1)
        even = top[:, -1] - top[:, -2] < 1e-9  # no evidence yet between the two likeliest
        best = np.argmax(lb, axis=1)
        if self.mode == "oracle":
            if self.partner is None or self._t < self.reveal_at:
                return self._coin
            return np.asarray(self.partner.game_labels, np.int64)
        chosen = 1 - best if self.mode == "permuted" else best
        return np.where(even, self._coin, chosen)

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        own = self.own_obs(obs)[:, :N_FEATURES]
        seen = own if self.memory is None else np.concatenate([own, self.memory.features()], axis=1)
        pick = self.choice()
        out = np.empty((state.n, 6))
        for c, expert in enumerate(self.experts):
            rows = np.flatnonzero(pick == c)
            if rows.size:
                out[rows] = expert.probs((seen if _remembers(expert) else own)[rows])
        return out

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        self._state = state
        self._t += 1
        probs = self.action_probs(state, obs)
        return probs.argmax(axis=1).astype(np.int64) if self.greedy else sample_actions(probs, self.rng)

    def observe(self, joint_actions: np.ndarray, result) -> None:
        if self._state is not None:
            self.belief.update(self._state, result)
            if self.memory is not None:
                self.memory.update(self._state, joint_actions, result)


def _remembers(policy) -> bool:
    """Whether a trained cook sees the history window besides the 96 features."""
    return int(np.asarray(policy.weights[0]).shape[0]) > N_FEATURES


class MeshCook(BeliefCook):
    """MESH from data: :class:`BeliefCook` over the found strategies' responses, its belief
    :class:`mesh.experiments.hidden.data_belief.DataBelief` over their BC human models."""

    name = "hidden-mesh"

    def __init__(self, experts: list, models: list, mode: str = "adaptive", **kw):
        super().__init__(experts, mode, **kw)
        self.models = models

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        fam = family_of(layout.name)
        self.belief = fam.data_belief(fam.kitchen(layout.name), self.models, layout)
        self.belief.reset(self.n)

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        self.belief.see(obs)
        return super().act(state, obs)

    def observe(self, joint_actions: np.ndarray, result) -> None:
        if self._state is not None:
            self.belief.update(self._state, result, joint_actions)
            if self.memory is not None:
                self.memory.update(self._state, joint_actions, result)


def mesh_cook(layout: Layout, mode: str = "adaptive", train_seed: int = 0, library: artifacts.Library = None,
              **kw) -> MeshCook:
    """MESH from data on ``layout``: the found strategies' BC models and each one's response."""
    record, models = load_models(layout.name, library)
    responses = [load_cook_policy(r, layout.name, train_seed, library) for r in record["responses"]]
    return MeshCook(responses, models, mode, **kw)


def experts(layout: Layout, train_seed: int = 0, library: artifacts.Library = None) -> list[PPOPolicy]:
    """The responses ``hidden_br_<c>`` of every class, in class order."""
    classes = family_of(layout.name).classes
    return [load_cook_policy(BR.format(c=c), layout.name, train_seed, library) for c in range(len(classes))]


def _trained(name: str):
    def factory(layout: Layout, arg=None, seed=None, greedy: bool = False, train_seed: int = 0,
                library: artifacts.Library = None, **kw) -> Agent:
        fam = family_of(layout.name)
        if name == "hidden_br":
            if arg is None or not str(arg).isdigit() or int(arg) >= len(fam.classes):
                raise MeshError(f"agent 'hidden_br' needs a class index 0..{len(fam.classes) - 1}, e.g. hidden_br:0.")
            policy = load_cook_policy(BR.format(c=int(arg)), layout.name, train_seed, library)
            if _remembers(policy):
                return HistoryAgent(policy, fam.window(layout.name), seed=seed, greedy=greedy, name=f"hidden_br:{int(arg)}")
            return PPOAgent(policy, seed=seed, greedy=greedy, name=f"hidden_br:{int(arg)}")
        if name == HISTORY:
            policy = load_cook_policy(HISTORY, layout.name, train_seed, library)
            return HistoryAgent(policy, fam.window(layout.name), seed=seed, greedy=greedy, name=HISTORY)
        if name == GENERALIST:
            policy = load_cook_policy(GENERALIST, layout.name, train_seed, library)
            return PPOAgent(policy, seed=seed, greedy=greedy, name=GENERALIST)
        mode = "permuted" if name.endswith("-permuted") else "adaptive"
        if name.startswith("hidden-mesh"):
            return mesh_cook(layout, mode, train_seed, library, seed=seed, greedy=greedy, name=name)
        return BeliefCook(experts(layout, train_seed, library), mode, seed=seed, greedy=greedy, name=name)
    return factory


for _name in ("hidden_br", GENERALIST, HISTORY, "hidden-adapt", "hidden-permuted", "hidden-mesh",
              "hidden-mesh-permuted"):
    register(_name, _trained(_name), layouts=LAYOUTS)

for _fam in (SIGNAL, HANDOVER):
    register(_fam.partner_tag, _partners, layouts=_fam.layouts)
    register(f"{_fam.partner_tag}-switch", _switch, layouts=_fam.layouts)
    register(_fam.cook_tag, _cook, layouts=_fam.layouts)
