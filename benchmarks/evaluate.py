"""The MoE agent and the evaluation harness: action-selection cost per step, and the evaluation's wall time.

One step = action selection (every expert from both chefs' seats) + the partner's action + the
engine step + the belief update, with one BLAS thread; for MESH (K = 4 strategy experts), MESH-Bayes,
MESH-adapt and, where its pool is shipped, gt-adapt, at 1, 16 and 256 games. Without ``--quick`` also
the wall time of ``mesh evaluate``'s workload (agents x 2 positions x 5 layouts x 100 games).
"""

from __future__ import annotations

import json
import time

import typer


def _experts(layout: str, k: int, protocol: str) -> tuple[list, str]:
    """K expert agents: the library's strategy policies if present, else copies of its PPO baseline
    or BC model (same network shapes, so the cost per step is representative)."""
    from mesh.agents.library import load  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature
    from mesh.agents.moe import strategy_count  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature
    from mesh.env.agent import RandomAgent  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature
    from mesh.errors import ArtifactError  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature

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
    from mesh.agents.library import load  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature
    from mesh.agents.moe import strategy_count  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature
    from mesh.errors import ArtifactError  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature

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
    from mesh.agents.moe import MoEAgent  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature

    experts, kind = _experts(layout, k, protocol)
    humans = _human_models(layout, k, protocol) if belief == "likelihood" else None
    rows = _step_cost_rows(layout, batches, steps,
                           lambda: MoEAgent(experts, record=False, human_models=humans, belief=belief))
    return {"layout": layout, "k": k, "experts": kind, "belief": belief,
            "human_models": "bc" if humans else "experts", "rows": rows}


def _step_cost_rows(layout: str, batches: tuple[int, ...], steps: int, make_agent) -> list[dict]:
    """Per batch size: a fresh agent from ``make_agent()`` plays chef 0 with a random partner for
    ``steps`` steps, one BLAS thread; ms per step and per game-step."""
    import numpy as np  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature

    from mesh.env import Engine  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature
    from mesh.env.agent import RandomAgent  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature
    from mesh.threads import single_blas_thread  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature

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
    from mesh.agents.library import load  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature

    def make():
        agent = load(name, layout, protocol=protocol, seed=0, **kwargs)
        if hasattr(agent, "record"):
            agent.record = False
        return agent

    rows = _step_cost_rows(layout, batches, steps, make)
    return {"agent": name, "layout": layout, "options": {k: str(v) for k, v in kwargs.items()}, "rows": rows}


def _timed_steps(eng, state, moe, partner, joint, steps: int) -> float:
    from mesh.env import featurize  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature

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
    from mesh.env.layout import STUDY_LAYOUTS  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature
    from mesh.errors import MeshError  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature
    from mesh.evaluate.experiments import per_game  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature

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


def _train_or_all(value: str) -> str:
    if value not in ("train", "all"):
        raise typer.BadParameter(f"'{value}' is not one of train, all.")
    return value


def main(
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON only."),
    quick: bool = typer.Option(False, "--quick", help="Fewer steps and games, and no harness timing."),
    protocol: str = typer.Option("train", callback=_train_or_all, help="Which library the experts and agents come from: train or all."),
) -> None:
    """MoE action-selection cost (K = 4 experts, 1 to 256 games) and the evaluation workload's wall time."""
    from mesh.cli.progress import progress, quiet_for  # noqa: PLC0415  heavy: as above
    from mesh.experiments.ground_truth.agents import GENERALIST  # noqa: PLC0415  heavy: `mesh bench evaluate --help` reads only main's signature
    from mesh.policies import artifacts  # noqa: PLC0415  heavy: as above

    steps = 50 if quick else 200
    with progress("timing the MoE's action selection", total=3 if quick else 4, quiet=quiet_for(as_json)) as step:
        rep = {"moe": moe_step_cost(k=4, batches=(1, 16, 256), steps=steps, protocol=protocol)}
        rep["moe_ms_per_step_one_game"] = rep["moe"]["rows"][0]["ms_per_step"]
        step(description="timing MESH-Bayes's action selection")
        rep["moe_bayes"] = moe_step_cost(k=4, batches=(1, 16, 256), steps=steps, protocol=protocol, belief="likelihood")
        rep["moe_bayes_ms_per_step_one_game"] = rep["moe_bayes"]["rows"][0]["ms_per_step"]
        step(description="timing MESH-adapt's action selection")
        # MESH-adapt at its most expensive: forced coordination (K = 4), rule mix (all 5 policies + 4 BC models)
        rep["adapt"] = agent_step_cost("mesh-adapt", "forced_coordination", steps=steps,
                                       protocol=protocol, rule="mix", response=[[1, 2, 3, 4], [1, 2, 3, 4]])
        rep["adapt_ms_per_step_one_game"] = rep["adapt"]["rows"][0]["ms_per_step"]
        # gt-adapt under rule mix (every response and the generalist, and every class's training partners as
        # its human models), where a ground-truth pool is shipped
        if protocol == "train" and artifacts.artifact_path("train", "cramped_room", GENERALIST).exists():
            step(0, description="timing gt-adapt's action selection")
            rep["gt_adapt"] = agent_step_cost("gt-adapt", "cramped_room", steps=steps, protocol=protocol, rule="mix")
            rep["gt_adapt_ms_per_step_one_game"] = rep["gt_adapt"]["rows"][0]["ms_per_step"]
        step(description=None if quick else "timing the evaluation workload (100 games)")
        if not quick:
            rep["harness"] = harness_time(games=100, protocol=protocol)
            rep["harness_seconds"] = rep["harness"]["seconds"]
            step()
    typer.echo(json.dumps(rep, indent=2) if as_json else json.dumps(rep, indent=1))
