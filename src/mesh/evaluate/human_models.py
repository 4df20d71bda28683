"""Do the human models differ as people do? Likelihood confusion and behaviour spread of a population.

For the held-out population (one BC model per test-split chef, :mod:`mesh.learn.population`):

* :func:`likelihood_confusion`: ``ll[i, j]`` is the mean log-likelihood per step of chef i's
  held-out steps (the validation steps its own model never trained on) under chef j's model;
  a chef is *recognisable from its own model* when ``ll[i, i]`` is the row's largest. Reported:
  that share (chance 1/M), the mean margin of the own model over the best other and over
  ``bc_all``, all in nats per step;
* :func:`behaviour_spread`: on the states every chef visited (all chefs' held-out steps pooled),
  the mean total-variation distance between two members' action distributions, beside the mean
  distance of a member from ``bc_all``;
* :func:`collapsed_members`: members whose fine-tuning stopped at epoch 0 (they *are* ``bc_all``).
"""

from __future__ import annotations

import json

import numpy as np

from mesh.agents.library import load_bc_policy
from mesh.learn.bc import BCConfig
from mesh.learn.population import chef_dataset, heldout_trials
from mesh.policies import artifacts
from mesh.policies.population import load_population


def _held_out(layout: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(X, y) of every member's held-out steps, in member order."""
    cfg = BCConfig(**json.loads(artifacts.artifact_path("train", layout, "population", ".json").read_text())["config"]["bc"])
    out = []
    for tr in heldout_trials(layout):
        for player in (0, 1):
            X, y, v = chef_dataset(tr, player, cfg)
            out.append((X[v], y[v]))
    return out


def likelihood_confusion(layout: str) -> dict:
    """The (M, M) mean log-likelihood table and what it says (see the module doc)."""
    pop = load_population(layout)
    base = load_bc_policy("bc_all", layout, "train")
    data = _held_out(layout)
    m = len(pop)
    ll = np.zeros((m, m))
    base_ll = np.zeros(m)
    for i, (X, y) in enumerate(data):
        rows = np.arange(len(y))
        for j in range(m):
            p = pop.probs(X, np.full(len(y), j))
            ll[i, j] = float(np.mean(np.log(np.maximum(p[rows, y], 1e-9))))
        base_ll[i] = float(np.mean(np.log(np.maximum(base.probs(X)[rows, y], 1e-9))))
    own = np.diag(ll)
    others = np.where(np.eye(m, dtype=bool), -np.inf, ll)
    return {"layout": layout, "members": pop.names, "loglik": ll.round(4).tolist(),
            "own_is_best": float(np.mean(ll.argmax(axis=1) == np.arange(m))), "chance": 1.0 / m,
            "margin_over_best_other": float(np.mean(own - others.max(axis=1))),
            "margin_over_mean_other": float(np.mean(own - (ll.sum(axis=1) - own) / (m - 1))),
            "margin_over_bc_all": float(np.mean(own - base_ll))}


def behaviour_spread(layout: str) -> dict:
    """Mean total-variation distance between members, and from bc_all, on the pooled held-out states."""
    pop = load_population(layout)
    base = load_bc_policy("bc_all", layout, "train")
    X = np.concatenate([x for x, _ in _held_out(layout)])
    probs = np.stack([pop.probs(X, np.full(len(X), j)) for j in range(len(pop))])  # (M, S, 6)
    m = len(pop)
    pair = [0.5 * np.abs(probs[i] - probs[j]).sum(axis=1).mean() for i in range(m) for j in range(i + 1, m)]
    to_base = 0.5 * np.abs(probs - base.probs(X)[None]).sum(axis=2).mean(axis=1)
    return {"layout": layout, "states": int(len(X)), "between_members_tv": float(np.mean(pair)),
            "member_to_bc_all_tv": float(np.mean(to_base)), "member_to_bc_all_tv_each": to_base.round(4).tolist()}


def collapsed_members(layout: str) -> list[str]:
    """Members whose best epoch is 0: their fine-tuning never improved on ``bc_all``."""
    doc = json.loads(artifacts.artifact_path("train", layout, "population", ".json").read_text())
    return [r["member"] for r in doc["metrics"]["members"] if int(r["best_epoch"]) == 0]


def report(layouts: list[str]) -> tuple[list[str], dict]:
    """The report lines and numbers for every layout."""
    data = {lay: {"confusion": likelihood_confusion(lay), "spread": behaviour_spread(lay),
                  "collapsed": collapsed_members(lay)} for lay in layouts}
    lines = ["## Do the human models differ?", "",
             "Each held-out chef's own BC model against the other chefs' models on that chef's held-out steps "
             "(mean log-likelihood per step, nats; `mesh.evaluate.human_models`), and the spread of behaviour "
             "between members on the states all chefs visited (total variation of the action distributions).", "",
             "| layout | members | own model best | chance | own − best other | own − mean other | own − bc_all | "
             "TV between members | TV member to bc_all | collapsed to bc_all |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for lay, d in data.items():
        c, s = d["confusion"], d["spread"]
        lines.append(f"| {lay} | {len(c['members'])} | {c['own_is_best']:.2f} | {c['chance']:.2f} | "
                     f"{c['margin_over_best_other']:+.3f} | {c['margin_over_mean_other']:+.3f} | "
                     f"{c['margin_over_bc_all']:+.3f} | {s['between_members_tv']:.3f} | {s['member_to_bc_all_tv']:.3f} | "
                     f"{', '.join(d['collapsed']) or 'none'} |")
    best = [d["confusion"]["own_is_best"] for d in data.values()]
    gap = [d["confusion"]["margin_over_mean_other"] for d in data.values()]
    tv = [d["spread"]["between_members_tv"] for d in data.values()]
    collapsed = sum(len(d["collapsed"]) for d in data.values())
    members = sum(len(d["confusion"]["members"]) for d in data.values())
    lines += ["", f"A chef's own model predicts its held-out steps best in {min(best):.0%}–{max(best):.0%} of chefs by "
              f"layout, by {min(gap):+.3f} to {max(gap):+.3f} nats per step over the other chefs' models on average; "
              f"two members' action distributions differ by a total variation of {min(tv):.3f}–{max(tv):.3f} on common "
              f"states. {collapsed} of {members} members stopped at epoch 0 and are `bc_all` itself.", ""]
    return lines, data


__all__ = ["likelihood_confusion", "behaviour_spread", "collapsed_members", "report"]
