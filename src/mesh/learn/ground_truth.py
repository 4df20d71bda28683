"""The ground-truth partner pool and the library that answers it (partners of known style).

Per layout (``python -m mesh.learn.ground_truth --layout L --out src/mesh/pretrained``):

1. **Partners.** :func:`mesh.learn.hidden_utility.draw_styles` draws ``per_class`` styles of every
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
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from mesh.agents.bc_agent import BCAgent
from mesh.agents.ground_truth import BR, GENERALIST, POOL, SPLITS, pool_agent
from mesh.agents.library import load_bc_policy
from mesh.env.layout import load_layout
from mesh.learn.hidden_utility import CLASSES, FEATURE_NAMES, Style, draw_styles, pot_cells
from mesh.learn.population_ppo import save_popgen, train_popgen
from mesh.learn.ppo import PPOConfig, train_ppo
from mesh.learn.shaping import RewardConfig
from mesh.paths import cache_dir
from mesh.policies import artifacts

PER_CLASS = 6  # styles per class: 3 train, 1 validation, 2 test
SPLIT_SIZES = (3, 1, 2)
STYLE_SEED = 21
PARTNER_SEED = 5000
PARTNER_STEPS = 250_000
RESPONSE_STEPS = 1_000_000  # as popgen and the control: equal compute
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


def pool_styles(per_class: int = PER_CLASS, seed: int = STYLE_SEED, avoid: tuple[float, float] | None = None
                ) -> list[dict]:
    """Every style of the pool with its split (the same for every layout); ``avoid``: see
    :func:`mesh.learn.hidden_utility.draw_styles`."""
    out = []
    for st in draw_styles(per_class, seed, avoid=avoid):
        i = int(st.name[len(st.klass):])
        out.append({**st.as_dict(), "split": split_of(i, per_class)})
    return out


def partner_config(layout: str, style: dict, steps: int, seed: int):
    """The PPO config of one ground-truth partner."""
    reward = RewardConfig(kind="hidden_utility", shaping_horizon=0.0,
                          utility=[float(style["weights"][f]) for f in FEATURE_NAMES],
                          pots=[int(c) for c in pot_cells(load_layout(layout))])
    return PPOConfig(total_steps=int(steps), seed=int(seed), reward=reward, **PARTNER)


def train_partner(layout: str, style: dict, steps: int, seed: int, workdir: Path, log=print) -> tuple[dict, dict]:
    """PPO from ``bc_all`` on ``style``'s hidden utility, playing with ``bc_all``: (payload, metrics)."""
    bc_all = load_bc_policy("bc_all", layout, "train")
    t0 = time.perf_counter()
    res = train_ppo(layout, BCAgent(bc_all, seed=seed + 1), partner_config(layout, style, steps, seed),
                    Path(workdir), tensorboard=False, init_policy=bc_all)
    log(f"{layout}/{POOL} {style['name']} ({style['split']}): {steps} steps in {time.perf_counter() - t0:.0f}s")
    return res.payload, dict(res.metrics)


def save_pool(layout: str, styles: list[dict], payloads: list[dict], metrics: list[dict], root: Path,
              command: str, steps: int, avoid: tuple[float, float] | None = None) -> Path:
    """``<root>/train/<layout>/ground_truth.pt`` (the partners' actors) and its manifest."""
    folder = Path(root) / "train" / layout
    pt = artifacts.save_model(folder / f"{POOL}.pt", {"format": "mesh-gt-pool-1", "layout": layout,
                                                       "partners": payloads})
    partners = [{**st, "seed": PARTNER_SEED + j, "metrics": m} for j, (st, m) in enumerate(zip(styles, metrics, strict=True))]
    artifacts.write_manifest(folder / f"{POOL}.json", command, None, {"partners": len(partners)},
                             {"partner": PARTNER, "steps": steps, "classes": list(CLASSES), "style_seed": STYLE_SEED,
                              "per_class": len(styles) // len(CLASSES), "split_sizes": list(SPLIT_SIZES),
                              "avoid": list(avoid) if avoid else None},
                             kind="ground-truth pool", layout=layout, protocol="train", name=POOL,
                             classes=list(CLASSES), partners=partners)
    return pt


def train_responses(layout: str, seed: int, root: Path, command: str, steps: int = RESPONSE_STEPS,
                    log=print, tag: str = "", overrides: dict | None = None) -> list[Path]:
    """``gt_br_<k>`` for every class and ``gt_generalist``, fine-tuned from the baseline of ``seed``
    against the pool the library holds (``root``'s first, inside :func:`artifacts.writing_to`);
    ``tag`` keeps the work folders of different pools apart; ``overrides``: PPO fields of the
    recipe replaced (:func:`mesh.learn.population_ppo.finetune_config`)."""
    out = []
    jobs = [(BR.format(k=k), k) for k in range(len(CLASSES))] + [(GENERALIST, None)]
    for file, k in jobs:
        partners = pool_agent(layout, "train", label=k, seed=seed + 1)
        work = cache_dir() / "runs" / f"{file}-{layout}-s{seed}-{steps}{tag}"
        payload, metrics = train_popgen(layout, partners, steps, seed, work, log=log, name=file, overrides=overrides)
        who = "every training partner" if k is None else f"the training partners of class {CLASSES_LIST[k]}"
        out.append(save_popgen(layout, payload, metrics, seed, root, command, file, f"ground truth: {who}"))
    return out


CLASSES_LIST = list(CLASSES)


def main(argv: list[str] | None = None) -> int:
    """``python -m mesh.learn.ground_truth --layout L [--seed S ...] --out ROOT``: the ground-truth
    partner pool of every layout (unless ``--responses-only``), then the responses and the pool
    generalist of every PPO training seed (unless ``--partners-only``)."""
    ap = argparse.ArgumentParser(prog="python -m mesh.learn.ground_truth", description=main.__doc__)
    ap.add_argument("--layout", action="append", required=True)
    ap.add_argument("--seed", type=int, action="append", help="PPO training seeds of the responses (default 0)")
    ap.add_argument("--partner-steps", type=int, default=PARTNER_STEPS)
    ap.add_argument("--steps", type=int, default=RESPONSE_STEPS, help="steps of each response (equal compute: 1M)")
    ap.add_argument("--per-class", type=int, default=PER_CLASS)
    ap.add_argument("--avoid", type=float, nargs=2, metavar=("LOW", "HIGH"),
                    help="magnitudes of the avoided events (default: as the liked ones, 3 to 8)")
    ap.add_argument("--response-config", action="append", default=[], metavar="KEY=VALUE",
                    help="replace a PPO field of the responses' recipe (e.g. n_envs=32); equal compute "
                         "with the shipped control holds only without it")
    ap.add_argument("--partners-only", action="store_true")
    ap.add_argument("--responses-only", action="store_true")
    ap.add_argument("--out", type=Path, required=True, help="library root (e.g. src/mesh/pretrained)")
    a = ap.parse_args(argv)
    if a.per_class != PER_CLASS:
        ap.error(f"the split is defined for {PER_CLASS} styles per class")
    cmd = "python -m mesh.learn.ground_truth " + " ".join(sys.argv[1:] if argv is None else argv)
    avoid = tuple(a.avoid) if a.avoid else None
    overrides = _response_overrides(a.response_config, ap)
    tag = (f"-avoid{avoid[0]:g}-{avoid[1]:g}" if avoid else "") + "".join(f"-{k}{v}" for k, v in overrides.items())
    with artifacts.writing_to(a.out):  # the responses train against the pool just written, not a shipped one
        for layout in a.layout:
            if not a.responses_only:
                styles = pool_styles(a.per_class, avoid=avoid)
                payloads, metrics = [], []
                for j, st in enumerate(styles):
                    work = cache_dir() / "runs" / f"{POOL}-{layout}-{st['name']}-{a.partner_steps}{tag}"
                    p, m = train_partner(layout, st, a.partner_steps, PARTNER_SEED + j, work)
                    payloads.append(p)
                    metrics.append(m)
                print(f"wrote {save_pool(layout, styles, payloads, metrics, a.out, cmd, a.partner_steps, avoid)}")
            if not a.partners_only:
                for seed in a.seed or [0]:
                    for path in train_responses(layout, seed, a.out, cmd, a.steps, tag=tag, overrides=overrides):
                        print(f"wrote {path}")
    return 0


def _response_overrides(items: list[str], ap: argparse.ArgumentParser) -> dict:
    """``KEY=VALUE`` pairs as PPO fields (ints, floats or text); an unknown field is a usage error."""
    fields = {f.name: f.type for f in dataclasses.fields(PPOConfig)}
    out: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in fields or key in ("total_steps", "seed", "reward"):
            ap.error(f"--response-config needs KEY=VALUE with a PPO field other than total_steps, seed and reward "
                     f"(got {item!r}).")
        try:
            out[key] = int(value)
        except ValueError:
            try:
                out[key] = float(value)
            except ValueError:
                out[key] = value
    return out


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["Style", "pool_styles", "split_of", "partner_config", "train_partner", "save_pool", "train_responses"]
