"""Train the testbed's cooks: a response per convention and the two generalists, for either family.

Per kitchen and PPO training seed S (``mesh run hidden-train --out src/mesh/pretrained``), all from
a random start against the scripted partners of the *training* split of the kitchen's family
(:mod:`mesh.experiments.hidden.family`; the ``--recipe bc`` responses against BC models of them). On the signal kitchens the reward is by order, with the 2019
shaping paid only for the ordered ingredient (:class:`mesh.learn.games.TrainingGames`); on the
handover kitchens the cook always plays chef 0 and is paid the team's shaping (it never touches a
pot itself). The cooks:

* ``hidden_models`` (first, per kitchen): MESH from data — strategies found by HMM + K-means in
  team games of the training partners and a BC human model per strategy
  (:mod:`mesh.experiments.hidden.models`); a strategy whose partners are not one class's gets its own
  response ``hidden_cluster_<j>`` (``--steps``), trained with the responses;
* ``hidden_base`` (``--steps``): a cook trained with every training partner, the start of the
  responses;
* ``hidden_br_<c>``: the best response to class c's training partners, ``hidden_base`` fine-tuned
  against them for ``--steps`` / 2 steps (the project's fine-tuning recipe,
  :func:`mesh.learn.population_ppo.finetune_config`), the signal family's recipe; the handover
  family's is ``scratch`` (each family's default, :attr:`mesh.experiments.hidden.family.Family.recipe`). Each was chosen on the family's
  validation partners (``benchmarks/hidden_recipe.py``) over ``--recipe memory`` (base and responses also see
  the history window, so that a response could remember a signal once the partner has left its cell)
  ``--recipe shaped`` (the fine-tune paid the 2019 shaping for the ordered ingredient again, annealed
  to 0 over it) and ``--recipe scratch`` (each response from a random start, ``--steps`` steps), all
  kept to reproduce that choice; ``--recipe bc`` is the paper's (the 2019 pipeline's ``strategy_<k>``):
  per found strategy j, MaxEnt IRL fits θ_j over the 6 event features on the team games recognised as
  j (:mod:`mesh.experiments.hidden.irl`, ``hidden_irl_theta.json``), and the response is trained from a
  random start for ``--steps`` steps with the BC model ``hidden_bc_<j>`` as its fixed partner, paid the
  soups plus θ_j rescaled to largest weight 5 (:data:`mesh.learn.pipeline.STRATEGY_REWARD`) and the
  family's annealed shaping. It is saved under the name the recognition record gives strategy j
  (``hidden_br_<c>`` where its partners are class c's) and needs ``hidden_models`` in ``--out``
  (trained first when named too);
* ``hidden_generalist`` (2 × ``--steps``): every training partner; as many steps as the base and both
  responses together (or both scratch responses), which is all an adaptive cook over the responses
  holds (equal total compute);
* ``hidden_history`` (2 × ``--steps``): the same, seeing also a window of the last 8 history tokens
  (:mod:`mesh.experiments.hidden.history`): the strongest single policy, one that can read the
  convention off past soups.

Trainings are resumable (a rerun continues from the work folder's checkpoint in the cache) and
deterministic by their seeds. Files: ``<out>/train/<layout>/<name>[-sS].pt`` with a manifest (a
``--recipe bc`` response's names its BC partner, θ and their hashes; θ of every strategy is in
``hidden_irl_theta.json``).
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from mesh.agents.bc_agent import BCAgent
from mesh.errors import MeshError
from mesh.experiments import ConfigError, command_line
from mesh.experiments.hidden import irl, models
from mesh.experiments.hidden.family import FAMILIES, LAYOUTS, family_of
from mesh.learn.irl_features import FEATURE_NAMES
from mesh.learn.pipeline import STRATEGY_REWARD
from mesh.learn.population_ppo import ActorAsBC, finetune_config
from mesh.learn.ppo import PolicyJob, PPOConfig, train_many
from mesh.learn.shaping import RewardConfig
from mesh.paths import cache_dir
from mesh.policies import artifacts
from mesh.policies.bc import BCPolicy

STEPS = 1_000_000
BASE = "hidden_base"
BR = "hidden_br_{c}"
GENERALIST = "hidden_generalist"
HISTORY = "hidden_history"
MODELS = "hidden_models"  # MESH from data: recognition and a BC human model per found strategy
RECIPES = ("finetune", "shaped", "memory", "scratch", "bc")  # the first is the default, chosen on validation partners
FROM_SCRATCH = ("scratch", "bc")  # recipes whose responses start from a random actor (no hidden_base)
NAMES = (MODELS, BASE, *(BR.format(c=c) for c in range(2)), GENERALIST, HISTORY)  # two classes in every family


def ppo_config(steps: int, seed: int, layout: str | None = None) -> PPOConfig:
    """The recipe of every testbed cook: PPO's defaults, shaping annealed to 0 over the training. On
    the handover kitchens the cook never touches a pot, so it is paid the team's shaping (its
    partner's onions into a pot, dishes and soups: ``shaping_mode="shared"``), else its own."""
    return PPOConfig(total_steps=steps, seed=seed, ent_coef=0.02, checkpoint_every=250_000,
                     reward=shaped_reward(steps, layout))


def shaped_reward(horizon: int, layout: str | None = None) -> RewardConfig:
    """The 2019 shaping annealed to 0 over ``horizon`` steps: the team's on a handover kitchen, else the cook's own."""
    shared = layout is not None and family_of(layout).name == "handover"
    return RewardConfig(kind="baseline", shaping_horizon=float(horizon), **({"shaping_mode": "shared"} if shared else {}))


@dataclass(frozen=True)
class BCSource:
    """What a ``--recipe bc`` response trains against: found strategy j's BC model and IRL weights."""

    strategy: int
    partner: str  # hidden_bc_<j>
    path: Path
    sha256: str  # of the BC model file
    theta: list[float]  # θ_j, raw (per event)
    theta_sha256: str
    cloned_from: list[str]  # the training partners whose games the BC model and θ_j were fitted on


def bc_source(layout: str, name: str, root: Path) -> BCSource:
    """The BC model and θ of the strategy whose response ``name`` is, in the library ``root`` (one
    sentence naming the command to run when something is missing)."""
    folder = Path(root) / "train" / layout
    rec_path = folder / f"{models.RECOGNITION}.json"
    if not rec_path.is_file():
        raise MeshError(f"--recipe bc trains each response against a found strategy's BC model, and {root} holds "
                        f"none of {layout}; fit them first (mesh run hidden-train --out {root} --layout {layout} "
                        f"--name {MODELS}) or add --name {MODELS}.")
    record = json.loads(rec_path.read_text())
    if name not in record["responses"]:
        raise MeshError(f"no strategy found in {layout}'s team games has {name} as its response (theirs: "
                        f"{', '.join(record['responses'])}); --recipe bc trains one response per found strategy.")
    j = record["responses"].index(name)
    bc = folder / f"{models.BC.format(j=j)}.pt"
    doc = irl.current(layout, root)
    if not bc.is_file() or doc is None or str(j) not in doc["theta"]:
        what = bc.name if not bc.is_file() else f"a current {irl.THETA}.json"
        raise MeshError(f"{name} on {layout} needs {what} in {root}; run mesh run hidden-train --out {root} "
                        f"--layout {layout} --recipe bc --name {MODELS} --name {name}.")
    theta = [float(v) for v in doc["theta"][str(j)]]
    return BCSource(j, models.BC.format(j=j), bc, hashlib.sha256(bc.read_bytes()).hexdigest(), theta,
                    irl.theta_sha256(theta), sorted(p for p, c in record["partner_cluster"].items() if c == j))


def _job(layout: str, name: str, steps: int, seed: int, members: list[str] | None = None,
         recipe: str = "finetune", root: Path | None = None) -> PolicyJob:
    """``members``: the partners of a found strategy (a ``hidden_cluster_<j>`` response); ``root``: the
    library the base is read from (a ``finetune`` response starts from ``hidden_base`` of its seed) and,
    with ``recipe="bc"``, the BC models and θ (:func:`bc_source`)."""
    fam = family_of(layout)
    label = int(name.rsplit("_", 1)[1]) if name.startswith("hidden_br_") else None
    response = label is not None or members is not None or name.startswith("hidden_cluster_")
    seat = None if fam.name == "signal" else fam.cook_seat  # the signal kitchens fix the seats by their orders
    if response and recipe == "bc":
        return _bc_job(layout, name, steps, seed, root, seat)
    partners = [s for s in fam.styles_of("train") if (label is None or s.label == label)
                and (members is None or s.name in members)]
    start, base_hash = None, None
    if response and recipe in ("finetune", "shaped", "memory"):
        cfg = finetune_config(steps // 2, seed)
        if recipe == "shaped":  # the 2019 shaping (ordered ingredient only) again, annealed over the fine-tune
            cfg = replace(cfg, reward=shaped_reward(steps // 2, layout))
        base = Path(root) / "train" / layout / f"{artifacts.seeded_name(BASE, seed)}.pt"
        if not base.is_file():
            raise MeshError(f"{name} starts from {base.name}, which is not in {root}; train {BASE} first "
                            f"(mesh run hidden-train --out {root} --layout {layout} --seed {seed} --name {BASE}).")
        start, base_hash = ActorAsBC(artifacts.load_model(base)), hashlib.sha256(base.read_bytes()).hexdigest()
    else:
        cfg = ppo_config(steps if response or name == BASE else 2 * steps, seed, layout)
    memory = fam.window(layout) if name == HISTORY or (recipe == "memory" and (response or name == BASE)) else None
    key = hashlib.sha256(json.dumps([layout, name, cfg.to_dict(), [s.to_dict() for s in partners],
                                     memory and [list(fam.tokens), fam.window_size]] + ([base_hash] if base_hash else []),
                                    sort_keys=True).encode()).hexdigest()[:12]
    work = cache_dir() / "runs" / f"hidden-{name}-{layout}-s{seed}-{key}"
    tag = f"-{label}" if label is not None else (f"-{name}" if members is not None else "")
    partner = fam.partner(partners, seed=10_000 + seed, name=f"{fam.partner_tag}:train{tag}")
    return PolicyJob(layout, partner, cfg, work, init_policy=start, memory=memory, seat=seat)


def _bc_job(layout: str, name: str, steps: int, seed: int, root: Path | None, seat: int | None) -> PolicyJob:
    """The paper's response to a found strategy: from a random start, the strategy's BC model as the
    fixed partner, the soups + θ_j (rescaled) + the family's annealed shaping (:func:`ppo_config`).

    On the signal kitchens the BC models play the seer as the scripted partners do: they were fitted on
    the seer's features with its order appended (:mod:`mesh.experiments.hidden.data`), which is the view
    :class:`mesh.learn.games.TrainingGames` gives the partner there, so they show the order in their
    strategy's convention (a BC model with the matched scripted cook serves nearly as many paid soups as
    its partners do, and with the wrong cook almost none)."""
    if root is None:
        raise MeshError("--recipe bc needs the library holding the BC models (--out).")
    src = bc_source(layout, name, root)
    base = ppo_config(steps, seed, layout)
    cfg = replace(base, reward=replace(base.reward, kind="strategy", theta=src.theta, **STRATEGY_REWARD))
    key = hashlib.sha256(json.dumps([layout, name, cfg.to_dict(), "bc", src.partner, src.sha256, src.theta_sha256,
                                     seat], sort_keys=True).encode()).hexdigest()[:12]
    work = cache_dir() / "runs" / f"hidden-{name}-{layout}-s{seed}-bc-{key}"
    partner = BCAgent(BCPolicy.load(src.path), seed=10_000 + seed, name=src.partner)
    return PolicyJob(layout, partner, cfg, work, seat=seat)


def save(layout: str, name: str, seed: int, result, job: PolicyJob, root: Path, command: str,
         source: BCSource | None = None) -> Path:
    """The trained actor and its manifest in the library ``root`` (``source``: a ``--recipe bc``
    response's partner and θ)."""
    file = artifacts.seeded_name(name, seed)
    payload = dict(result.payload)
    extra = {}
    if source is not None:
        extra.update(recipe="bc", partner=source.partner, partner_sha256=source.sha256, strategy=source.strategy,
                     theta=source.theta, theta_features=list(FEATURE_NAMES), theta_file=f"{irl.THETA}.json",
                     theta_sha256=source.theta_sha256, cloned_from=source.cloned_from)
    if job.memory is not None:
        fam = family_of(layout)
        payload["memory"] = {"tokens": list(fam.tokens), "window": fam.window_size}
        extra["memory"] = payload["memory"]
    if job.init_policy is not None:  # a response fine-tuned from the base: what it started from
        extra["start"] = artifacts.seeded_name(BASE, seed)
    folder = Path(root) / "train" / layout
    pt = artifacts.save_model(folder / f"{file}.pt", payload)
    artifacts.write_manifest(folder / f"{file}.json", command, seed, dict(result.metrics), job.config.to_dict(),
                             kind="hidden-order cook", layout=layout, protocol="train", name=file,
                             partners=getattr(job.partner, "members", None) or [job.partner.name], **extra)
    return pt


def _progress(title: str, total: int, every: float = 0.1):
    """``train_many``'s callback: a line on stderr each tenth of the steps (the first policy's curve)."""
    shown = [0.0]

    def report(j: int, row: dict) -> None:
        done = float(row.get("env_steps", 0)) / total
        if j == 0 and (done - shown[0] >= every - 1e-9 or done >= 1.0):
            shown[0] = done
            print(f"  {title}: {min(done, 1.0):4.0%} of {total:,} steps, soups {row.get('soups_mean', 0.0):.2f}",
                  file=sys.stderr, flush=True)
    return report


def _bc_sources(layout: str, names: list[str], root: Path, command: str) -> dict[str, BCSource]:
    """``--recipe bc`` on one kitchen: θ of its found strategies (fitted now when absent or made on other
    strategies) and the partner and θ of each response to train: the requested ``hidden_br_<c>`` and
    every found strategy's own ``hidden_cluster_<j>``."""
    rec_path = Path(root) / "train" / layout / f"{models.RECOGNITION}.json"
    if not rec_path.is_file():
        bc_source(layout, BR.format(c=0), root)  # the one sentence naming the command
    record = json.loads(rec_path.read_text())
    t0 = time.perf_counter()
    doc, fitted = irl.ensure(layout, root, command)
    if fitted:
        print(f"wrote {Path(root) / 'train' / layout / irl.THETA}.json ({time.perf_counter() - t0:.0f}s)", flush=True)
    for j, unit in doc["theta_unit"].items():
        print(f"  θ_{j} ({record['responses'][int(j)]}, unit): "
              + ", ".join(f"{n}={v:+.2f}" for n, v in zip(FEATURE_NAMES, unit, strict=True)), flush=True)
    wanted = [n for n in names if n.startswith("hidden_br_")]
    wanted += [r for r in record["responses"] if r.startswith("hidden_cluster_")]
    return {n: bc_source(layout, n, root) for n in wanted}


@dataclass
class Config:
    """``mesh run hidden-train``'s options."""

    out: Path = field(metadata={"help": "library root (e.g. src/mesh/pretrained)", "output": "dir"})
    layout: list[str] = field(default_factory=list, metadata={"help": "kitchens (default: every kitchen of --family)"})
    family: list[str] = field(default_factory=list, metadata={"help": f"testbed families (default all: {', '.join(FAMILIES)})"})
    seed: list[int] = field(default_factory=list, metadata={"help": "PPO training seeds (default 0 1 2)"})
    steps: int = field(default=STEPS, metadata={"help": "steps of each response (the generalists get twice)"})
    name: list[str] = field(default_factory=list, metadata={"help": f"cooks to train (default all: {', '.join(NAMES)})"})
    recipe: str = field(default="", metadata={
        "help": "responses (default: each family's, chosen on its validation partners: signal finetune, handover "
                "scratch): finetune (from hidden_base), shaped (the same with the "
                "order's shaping), memory (base and responses seeing the history window), scratch (from a random "
                "start) or bc (the paper's: from a random start against each found strategy's BC model, paid its "
                "IRL reward; needs hidden_models)"})

    def __post_init__(self) -> None:
        bad = [x for x in self.family if x not in FAMILIES]
        if bad:
            raise ConfigError(f"unknown testbed family '{bad[0]}'; known: {', '.join(FAMILIES)}.")
        bad = [x for x in self.layout if x not in LAYOUTS]
        if bad:
            raise ConfigError(f"unknown testbed kitchen '{bad[0]}'; known: {', '.join(LAYOUTS)}.")
        bad = [x for x in self.name if x not in NAMES]
        if bad:
            raise ConfigError(f"unknown testbed cook '{bad[0]}'; known: {', '.join(NAMES)}.")
        if self.recipe and self.recipe not in RECIPES:
            raise ConfigError(f"unknown recipe '{self.recipe}'; use {' or '.join(RECIPES)}.")
        if self.steps < 1 or any(s < 0 for s in self.seed):
            raise ConfigError("--steps must be at least 1 and --seed at least 0.")


def recipe_for(layout: str, recipe: str = "") -> str:
    """``recipe``, or by default the recipe chosen for the responses of ``layout``'s family."""
    return recipe or family_of(layout).recipe


def main(config: Config) -> int:
    """Every requested cook of every kitchen and seed, into ``out``: first each kitchen's found
    strategies and BC models (``hidden_models``), with ``--recipe bc`` then each kitchen's θ (fitted
    when absent or made on other strategies) and every response's BC model checked, then per seed the
    responses together in one batch (with any found strategy's own response), each generalist in its own."""
    cmd = command_line("hidden-train", config)
    families = config.family or list(FAMILIES)
    layouts = config.layout or [lay for f in families for lay in FAMILIES[f].layouts]
    seeds = config.seed or [0, 1, 2]
    names = config.name or list(NAMES)
    clusters: dict[str, dict[str, list[str]]] = {lay: {} for lay in layouts}
    for layout in layouts:
        if MODELS in names:
            t0 = time.perf_counter()
            record = models.build(layout, config.out, cmd)
            print(f"wrote {Path(config.out) / 'train' / layout / models.RECOGNITION}.json (ARI {record['ari']:.3f}, "
                  f"N={record['n_hidden']}, K={record['k']}, responses {', '.join(record['responses'])}; "
                  f"{time.perf_counter() - t0:.0f}s)", flush=True)
            for j, r in enumerate(record["responses"]):
                if r.startswith("hidden_cluster_"):
                    clusters[layout][r] = sorted(p for p, c in record["partner_cluster"].items() if c == j)
    sources: dict[str, dict[str, BCSource]] = {lay: {} for lay in layouts}
    if config.recipe == "bc" and (MODELS in names or any(n.startswith("hidden_br_") for n in names)):
        for layout in layouts:  # every kitchen's models and θ checked before anything trains
            sources[layout] = _bc_sources(layout, names, config.out, cmd)
    for seed in seeds:  # every kitchen's seed 0 first
        for layout in layouts:
            recipe = recipe_for(layout, config.recipe)
            base = [n for n in names if n == BASE and recipe not in FROM_SCRATCH]
            responses = (list(sources[layout]) if recipe == "bc"
                         else [n for n in names if n.startswith("hidden_br_")] + list(clusters[layout]))
            groups = [base, responses, [n for n in names if n == GENERALIST], [n for n in names if n == HISTORY]]
            for group in (g for g in groups if g):
                jobs = [_job(layout, n, config.steps, seed, clusters[layout].get(n), recipe, config.out)
                        for n in group]
                t0 = time.perf_counter()
                results = train_many(jobs, progress=_progress(f"{layout} seed {seed}: {', '.join(group)}",
                                                              jobs[0].config.total_steps))
                for n, job, res in zip(group, jobs, results, strict=True):
                    path = save(layout, n, seed, res, job, config.out, cmd, sources[layout].get(n))
                    print(f"wrote {path} ({job.config.total_steps} steps, final soups "
                          f"{res.metrics.get('final_soups_mean')}, {time.perf_counter() - t0:.0f}s)", flush=True)
    return 0


__all__ = ["Config", "main", "recipe_for", "NAMES", "BASE", "RECIPES", "FROM_SCRATCH", "BR", "GENERALIST", "HISTORY", "MODELS",
           "BCSource", "bc_source", "ppo_config", "STEPS"]
