"""Benchmarks of the MoE agent and the evaluation harness (``mesh bench evaluate``)."""

from __future__ import annotations

import time

import numpy as np

from mesh.agents.library import load
from mesh.agents.moe import MoEAgent, strategy_count
from mesh.env import Engine, featurize
from mesh.env.agent import RandomAgent
from mesh.env.layout import STUDY_LAYOUTS
from mesh.errors import ArtifactError, MeshError
from mesh.evaluate.experiments import per_game
from mesh.threads import single_blas_thread


def _experts(layout: str, k: int, protocol: str) -> tuple[list, str]:
    """K expert agents: the library's strategy policies if present, else copies of its PPO baseline
    or BC model (same network shapes, so the cost per step is representative)."""
    try:
        have = strategy_count(layout, protocol)
        return [load(f"strategy:{j % have}", layout, protocol=protocol) for j in range(k)], "strategy"
    except ArtifactError:
        pass
    for fallback in ("baseline", "bc_all"):
        try:
            return [load(fallback, layout, protocol=protocol) for _ in range(k)], fallback
        except ArtifactError:
            continue

    return [RandomAgent() for _ in range(k)], "random"


def _human_models(layout: str, k: int, protocol: str) -> list | None:
    """K BC models ``bc:<k>`` for the likelihood belief (cycled if the layout has fewer), or None."""
    try:
        have = strategy_count(layout, protocol)
        return [load(f"bc:{j % have}", layout, protocol=protocol) for j in range(k)]
    except ArtifactError:
        return None


def moe_step_cost(layout: str = "cramped_room", k: int = 4, batches: tuple[int, ...] = (1, 16, 256),
                  steps: int = 200, protocol: str = "train", belief: str = "mismatch") -> dict:
    """Seconds per step of MoE action selection plus belief update, for batches of games.

    ``belief="likelihood"`` times the MESH-Bayes variant (K BC human models as well as K experts).
    """
    experts, kind = _experts(layout, k, protocol)
    humans = _human_models(layout, k, protocol) if belief == "likelihood" else None
    rows = _step_cost_rows(layout, batches, steps,
                           lambda: MoEAgent(experts, record=False, human_models=humans, belief=belief))
    return {"layout": layout, "k": k, "experts": kind, "belief": belief,
            "human_models": "bc" if humans else "experts", "rows": rows}


def _step_cost_rows(layout: str, batches: tuple[int, ...], steps: int, make_agent) -> list[dict]:
    """Per batch size: a fresh agent from ``make_agent()`` plays chef 0 with a random partner for
    ``steps`` steps, one BLAS thread; ms per step and per game-step."""
    eng = Engine(layout)
    rows = []
    for n in batches:
        agent = make_agent()
        partner = RandomAgent(seed=0)
        state = eng.reset(n)
        agent.reset(eng.layout, 0, n=n)
        partner.reset(eng.layout, 1, n=n)
        joint = np.zeros((n, 2), np.int64)
        with single_blas_thread():
            spent = _timed_steps(eng, state, agent, partner, joint, steps)
        rows.append({"games": n, "ms_per_step": 1e3 * spent / steps, "ms_per_game_step": 1e3 * spent / steps / n})
    return rows


def agent_step_cost(name: str, layout: str = "forced_coordination", batches: tuple[int, ...] = (1, 16, 256),
                    steps: int = 200, protocol: str = "train", **kwargs) -> dict:
    """Seconds per step of a registered agent's action selection and update (``act`` + ``observe``)
    against a random partner, for batches of games; ``kwargs`` go to :func:`mesh.agents.make_agent`."""
    def make():
        agent = load(name, layout, protocol=protocol, seed=0, **kwargs)
        if hasattr(agent, "record"):
            agent.record = False
        return agent

    rows = _step_cost_rows(layout, batches, steps, make)
    return {"agent": name, "layout": layout, "options": {k: str(v) for k, v in kwargs.items()}, "rows": rows}


def _timed_steps(eng, state, moe, partner, joint, steps: int) -> float:
    spent = 0.0
    for t in range(steps + 5):
        obs = featurize(eng.layout, state)
        t0 = time.perf_counter()
        joint[:, 0] = moe.act(state, obs)
        joint[:, 1] = partner.act(state, obs)
        res = eng.step(state, joint)
        moe.observe(joint, res)
        if t >= 5:  # warm-up excluded
            spent += time.perf_counter() - t0
    return spent


def harness_time(agents: tuple[str, ...] = ("mesh", "baseline"), partner: str = "h_proxy", games: int = 100,
                 layouts: tuple[str, ...] | None = None, protocol: str = "train") -> dict:
    """Wall time of evaluating agents × 2 positions × layouts × games (the ``mesh evaluate`` workload)."""
    layouts = layouts or STUDY_LAYOUTS
    t0 = time.perf_counter()
    done = []
    skipped = []
    for layout in layouts:
        for agent in agents:
            try:
                for idx in (0, 1):
                    per_game(agent, partner, layout, games, 0, idx, protocol)
                done.append(f"{agent}@{layout}")
            except MeshError as exc:  # a missing artefact (ArtifactError) is reported, not fatal
                skipped.append(f"{agent}@{layout}: {exc}")
    return {"seconds": time.perf_counter() - t0, "games_per_position": games, "evaluated": done, "skipped": skipped}
