"""Train the ground-truth partner pool of every layout and the responses that answer it.

Per layout (``mesh run ground-truth --layout L --out src/mesh/pretrained``):

1. **Partners.** :func:`mesh.experiments.ground_truth.utility.draw_styles` draws ``per_class`` styles of every
   style class; each partner is PPO fine-tuned from ``bc_all`` (a human-like start) on its hidden
   utility plus the task reward (:data:`PARTNER`), playing with ``bc_all``. Every partner carries
   its class label. Styles are split by *style*, not by seed (:func:`split_of`): within each
   class the first styles train, the next validate, the rest test, so test partners have weights
   no trained policy met, and every split holds every label.
2. **Responses** (for every PPO training seed S, each the baseline of seed S fine-tuned with
   ``popgen``'s exact recipe, :func:`mesh.learn.population_ppo.train_popgen`, 1M steps): the
   best response ``gt_br_<k>`` to class k's training partners, and the pool generalist
   ``gt_generalist`` trained with every training partner. The equal-compute control
   ``baseline+1M`` is the same recipe with ``bc_all``.

Files: ``<root>/train/<layout>/ground_truth.pt`` (every partner's actor) with
``ground_truth.json`` (styles, labels, splits, training metrics, the command), and
``gt_br_<k>[-sS].pt`` / ``gt_generalist[-sS].pt`` with manifests. Trainings are deterministic by
their seeds (partner j: seed ``PARTNER_SEED + j``).

Several policies train together in one process (``--together K``, :mod:`mesh.learn.ppo`:
each exactly as it trains alone, up to float rounding); ``--together 1`` trains one at a time with
the default PPO loop. The batches run on an executor (``--executor local|ray``, ``--workers N``,
:mod:`mesh.learn.executors`), so that Ray still spreads them over machines.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from mesh.agents.bc_agent import BCAgent
from mesh.agents.library import load_bc_policy
from mesh.env.layout import load_layout
from mesh.experiments import ConfigError, command_line
from mesh.experiments.ground_truth.agents import BR, GENERALIST, POOL, SPLITS, pool_agent
from mesh.experiments.ground_truth.utility import (
    CLASSES,
    FEATURE_NAMES,
    Style,
    avoid_range,
    draw_styles,
    pot_cells,
)
from mesh.experiments.popgen import recipe_overrides, recipe_tag
from mesh.learn.executors import EXECUTORS, make_executor
from mesh.learn.population_ppo import popgen_job, popgen_metrics, save_popgen, train_popgen
from mesh.learn.ppo import PolicyJob, PPOConfig, batches, train_many, train_ppo
from mesh.learn.shaping import RewardConfig
from mesh.paths import cache_dir
from mesh.policies import artifacts

PER_CLASS = 6  # styles per class: 3 train, 1 validation, 2 test
SPLIT_SIZES = (3, 1, 2)
STYLE_SEED = 21
# More test styles per class, drawn with STYLE_SEED + 1 and appended to the pool (indices after the
# first styles, which keep theirs): a comparison paired over 2 x 2 test partners has 3 degrees of
# freedom, too few for a Holm-corrected verdict on gains of a few tenths of a soup.
EXTRA_TEST = 2
DESIGN = 2  # of the classes (mesh.experiments.ground_truth.utility): 2 likes goal events only, no counter loop pays
PARTNER_SEED = 5000
PARTNER_STEPS = 1_000_000  # strong aversions take longer to unlearn bc_all's habits than 250k steps
RESPONSE_STEPS = 1_000_000  # as popgen and the control: equal compute
TOGETHER = 12  # policies per batch by default (all 12 partners of a layout; see docs/benchmarks.md)
PARTNER = {"learning_rate": 3e-4, "lr_final": 1e-4, "ent_coef": 0.01, "ent_coef_final": 0.005,
           "actor_warmup_steps": 50_000, "init_actor": "bc"}


def split_of(i: int, per_class: int = PER_CLASS, sizes: tuple[int, ...] = SPLIT_SIZES) -> str:
    """The split of the ``i``-th style of its class: the first ``sizes[0]`` train, and so on."""
    if sum(sizes) != per_class:
        raise ValueError(f"split sizes {sizes} do not add up to {per_class} styles per class")
    edge = 0
    for name, size in zip(SPLITS, sizes, strict=True):
        edge += size
        if i < edge:
            return name
    raise ValueError(f"style {i} is beyond the {per_class} styles of a class")


def pool_styles(per_class: int = PER_CLASS, seed: int = STYLE_SEED, avoid: tuple[float, float] | None = None,
                extra_test: int = EXTRA_TEST) -> list[dict]:
    """Every style of the pool with its split: ``per_class`` styles of every class split by
    :func:`split_of`, then ``extra_test`` more test styles per class drawn with ``seed + 1`` (named
    on from ``per_class``: cook6, cook7, ...); ``avoid``: see :func:`mesh.experiments.ground_truth.utility.draw_styles`."""
    out = []
    for st in draw_styles(per_class, seed, avoid=avoid):
        i = int(st.name[len(st.klass):])
        out.append({**st.as_dict(), "split": split_of(i, per_class)})
    for st in draw_styles(extra_test, seed + 1, avoid=avoid) if extra_test else []:
        i = int(st.name[len(st.klass):]) + per_class
        out.append({**st.as_dict(), "name": f"{st.klass}{i}", "split": "test"})
    return out


def partner_config(layout: str, style: dict, steps: int, seed: int):
    """The PPO config of one ground-truth partner."""
    reward = RewardConfig(kind="hidden_utility", shaping_horizon=0.0,
                          utility=[float(style["weights"][f]) for f in FEATURE_NAMES],
                          pots=[int(c) for c in pot_cells(load_layout(layout))])
    return PPOConfig(total_steps=int(steps), seed=int(seed), reward=reward, **PARTNER)


def train_partner(layout: str, style: dict, steps: int, seed: int, workdir: Path, log=print,
                  ppo: dict | None = None) -> tuple[dict, dict]:
    """PPO from ``bc_all`` on ``style``'s hidden utility, playing with ``bc_all``: (payload, metrics)."""
    bc_all = load_bc_policy("bc_all", layout, "train")
    t0 = time.perf_counter()
    res = train_ppo(layout, BCAgent(bc_all, seed=seed + 1), replace(partner_config(layout, style, steps, seed), **(ppo or {})),
                    Path(workdir), init_policy=bc_all)
    log(f"{layout}/{POOL} {style['name']} ({style['split']}): {steps} steps in {time.perf_counter() - t0:.0f}s")
    return res.payload, dict(res.metrics)


def partner_workdir(layout: str, style: dict, steps: int, together: int, tag: str = "") -> Path:
    """Work folder of one partner's training (a batch's own, as each PPO loop checkpoints in its own);
    ``tag`` keeps pools of other weights (``--avoid``) apart."""
    return cache_dir() / "runs" / (f"{POOL}-{layout}-{style['name']}-{steps}{tag}" + ("-multi" if together > 1 else ""))


@dataclass
class PoolBatch:
    """Partners of one layout trained in one process: ``(index in the pool, style)`` pairs."""

    layout: str
    members: list[tuple[int, dict]]
    steps: int
    together: int
    env: dict = field(default_factory=dict)  # environment a worker on another machine needs (MESH_CACHE)
    ppo: dict = field(default_factory=dict)  # PPO settings over the partner config's (smaller runs)
    tag: str = ""  # work-folder tag of the pool (partner_workdir)


def train_partner_batch(batch: PoolBatch) -> list[tuple[dict, dict]]:
    """(payload, metrics) of every partner of ``batch``: trained together (:func:`train_many`), or
    one at a time with the default loop (:func:`train_partner`) when ``together`` is 1."""
    layout, steps = batch.layout, batch.steps
    if batch.together == 1:
        return [train_partner(layout, st, steps, PARTNER_SEED + j, partner_workdir(layout, st, steps, batch.together, batch.tag),
                              ppo=batch.ppo) for j, st in batch.members]
    bc_all = load_bc_policy("bc_all", layout, "train")
    jobs = [PolicyJob(layout, BCAgent(bc_all, seed=PARTNER_SEED + j + 1),
                      replace(partner_config(layout, st, steps, PARTNER_SEED + j), **batch.ppo),
                      partner_workdir(layout, st, steps, batch.together, batch.tag), bc_all) for j, st in batch.members]
    t0 = time.perf_counter()
    results = train_many(jobs)
    print(f"{layout}/{POOL} {', '.join(st['name'] for _, st in batch.members)}: {steps} steps each, together, "
          f"in {time.perf_counter() - t0:.0f}s")
    return [(r.payload, dict(r.metrics)) for r in results]


def train_pool(layout: str, styles: list[dict], steps: int, together: int = TOGETHER, executor=None,
               ppo: dict | None = None, tag: str = "") -> tuple[list[dict], list[dict]]:
    """Every partner of the pool, ``together`` per batch, the batches on ``executor`` (default: here,
    one after another): (payloads, metrics) in pool order. ``ppo`` overrides PPO settings (tests)."""
    env = {"MESH_CACHE": os.environ["MESH_CACHE"]} if "MESH_CACHE" in os.environ else {}
    jobs = [PoolBatch(layout, b, steps, together, env, dict(ppo or {}), tag)
            for b in batches(list(enumerate(styles)), together)]
    executor = executor or make_executor("local", workers=1)
    out = [pm for res in executor.run(train_partner_batch, jobs) for pm in res]
    return [p for p, _ in out], [m for _, m in out]


def save_pool(layout: str, styles: list[dict], payloads: list[dict], metrics: list[dict], root: Path,
              command: str, steps: int, avoid: tuple[float, float] | None = None) -> Path:
    """``<root>/train/<layout>/ground_truth.pt`` (the partners' actors) and its manifest."""
    folder = Path(root) / "train" / layout
    pt = artifacts.save_model(folder / f"{POOL}.pt", {"format": "mesh-gt-pool-1", "layout": layout,
                                                       "partners": payloads})
    partners = [{**st, "seed": PARTNER_SEED + j, "metrics": m} for j, (st, m) in enumerate(zip(styles, metrics, strict=True))]
    artifacts.write_manifest(folder / f"{POOL}.json", command, None, {"partners": len(partners)},
                             {"partner": PARTNER, "steps": steps, "classes": list(CLASSES), "style_seed": STYLE_SEED,
                              "per_class": PER_CLASS, "split_sizes": list(SPLIT_SIZES),
                              "extra_test": (len(styles) - PER_CLASS * len(CLASSES)) // len(CLASSES),
                              "extra_style_seed": STYLE_SEED + 1,
                              "avoid": list(avoid) if avoid else None, "design": DESIGN},
                             kind="ground-truth pool", layout=layout, protocol="train", name=POOL,
                             classes=list(CLASSES), partners=partners)
    return pt


def train_responses(layout: str, seed: int | list[int], root: Path, command: str, steps: int = RESPONSE_STEPS,
                    log=print, together: int = TOGETHER, tag: str = "", overrides: dict | None = None) -> list[Path]:
    """``gt_br_<k>`` for every class and ``gt_generalist``, fine-tuned from the baseline of each
    ``seed`` against the pool the library holds (``root``'s first: its pool and baselines are read
    before the shipped ones); ``together`` of them per batch in one process (1: one at a time).
    ``tag`` keeps the work folders of different pools apart; ``overrides``: PPO fields of the
    recipe replaced (:func:`mesh.learn.population_ppo.finetune_config`)."""
    seeds = [seed] if isinstance(seed, int) else list(seed)
    kinds = [(BR.format(k=k), k) for k in range(len(CLASSES))] + [(GENERALIST, None)]
    specs = [(s, file, k) for s in seeds for file, k in kinds]
    out = []
    for batch in batches(specs, together):
        if together == 1:
            results = []
            for s, file, k in batch:
                work = cache_dir() / "runs" / f"{file}-{layout}-s{s}-{steps}{tag}"
                results.append(train_popgen(layout, pool_agent(layout, "train", label=k, seed=s + 1, library=root), steps,
                                            s, work, log=log, name=file, overrides=overrides, library=root))
        else:
            jobs = [popgen_job(layout, pool_agent(layout, "train", label=k, seed=s + 1, library=root), steps, s,
                               cache_dir() / "runs" / f"{file}-{layout}-s{s}-{steps}{tag}-multi", overrides, root)
                    for s, file, k in batch]
            t0 = time.perf_counter()
            trained = train_many(jobs)
            log(f"{layout}/{', '.join(f'{file} seed {s}' for s, file, _ in batch)}: {steps} steps each, together, "
                f"in {time.perf_counter() - t0:.0f}s")
            results = [(r.payload, popgen_metrics(r, job.partner)) for r, job in zip(trained, jobs, strict=True)]
        for (s, file, k), (payload, metrics) in zip(batch, results, strict=True):
            who = "every training partner" if k is None else f"the training partners of class {CLASSES_LIST[k]}"
            out.append(save_popgen(layout, payload, metrics, s, root, command, file, f"ground truth: {who}"))
    return out


CLASSES_LIST = list(CLASSES)


@dataclass
class Config:
    """``mesh run ground-truth``'s options."""

    layout: list[str] = field(metadata={"help": "layouts (repeat the option for more)"})
    out: Path = field(metadata={"help": "library root (e.g. src/mesh/pretrained)"})
    seed: list[int] = field(default_factory=list, metadata={"help": "PPO training seeds of the responses (default 0)"})
    partner_steps: int = field(default=PARTNER_STEPS, metadata={"help": "PPO steps of each partner"})
    steps: int = field(default=RESPONSE_STEPS, metadata={"help": "steps of each response (equal compute: 1M)"})
    per_class: int = field(default=PER_CLASS, metadata={"help": f"styles per class (the split needs {PER_CLASS})"})
    avoid: tuple[float, float] | None = field(default=None, metadata={
        "help": "LOW HIGH: magnitudes of the avoided events (default per layout: 10 to 16, forced coordination "
                "3 to 8; mesh.experiments.ground_truth.utility.AVOID_BY_LAYOUT)"})
    response_config: list[str] = field(default_factory=list, metadata={
        "help": "KEY=VALUE: replace a PPO field of the responses' recipe (e.g. n_envs=32); equal compute with "
                "the shipped control holds only without it"})
    partners_only: bool = field(default=False, metadata={"help": "train the pool only"})
    responses_only: bool = field(default=False, metadata={"help": "train the responses only (against --out's pool)"})
    together: int = field(default=TOGETHER, metadata={
        "help": f"policies trained together in one process (default {TOGETHER}; 1: one at a time)"})
    executor: str = field(default="local", metadata={"help": f"where the partner batches run ({', '.join(EXECUTORS)})"})
    workers: int = field(default=1, metadata={"help": "local processes for the partner batches"})
    address: str | None = field(default=None, metadata={"help": "Ray cluster address (--executor ray)"})

    def __post_init__(self) -> None:
        if self.per_class != PER_CLASS:
            raise ConfigError(f"the split is defined for {PER_CLASS} styles per class.")
        if self.together < 1:
            raise ConfigError("--together must be at least 1.")
        if self.executor not in EXECUTORS:
            raise ConfigError(f"unknown executor {self.executor!r}; choose one of {', '.join(EXECUTORS)}.")
        recipe_overrides(self.response_config)


def main(config: Config) -> int:
    """The ground-truth partner pool of every layout (unless ``responses_only``), then the responses
    and the pool generalist of every PPO training seed (unless ``partners_only``), into ``out``."""
    a = config
    cmd = command_line("ground-truth", config)
    overrides = recipe_overrides(a.response_config)
    executor = make_executor(a.executor, a.address, a.workers)
    try:
        for layout in a.layout:  # the responses train against the pool just written (a.out), not a shipped one
            avoid = tuple(a.avoid) if a.avoid else avoid_range(layout)
            tag = f"-v{DESIGN}-avoid{avoid[0]:g}-{avoid[1]:g}" + recipe_tag(overrides)
            if not a.responses_only:
                styles = pool_styles(a.per_class, avoid=avoid)
                payloads, metrics = train_pool(layout, styles, a.partner_steps, a.together, executor, tag=tag)
                print(f"wrote {save_pool(layout, styles, payloads, metrics, a.out, cmd, a.partner_steps, avoid)}")
            if not a.partners_only:
                for path in train_responses(layout, a.seed or [0], a.out, cmd, a.steps, together=a.together,
                                            tag=tag, overrides=overrides):
                    print(f"wrote {path}")
    finally:
        executor.close()
    return 0


__all__ = ["Config", "main", "Style", "TOGETHER", "EXTRA_TEST", "PoolBatch", "pool_styles", "split_of", "partner_config", "train_partner",
           "train_partner_batch", "train_pool", "save_pool", "train_responses"]
