"""The held-out partner population: one BC model per chef of a layout's test split, stacked in one file.

Every (test-split trial, player) of a layout is a member: the train protocol's ``bc_all``
fine-tuned (as ``bc_<k>`` is: Adam ``finetune_lr``, at most ``finetune_max_epochs``, the same
early stopping, ``bc_all``'s normalisation) on that chef's own (state, action) steps. Its
validation steps are that chef's column of :func:`mesh.learn.bc.validation_mask`, so the manifest
compares the member with ``bc_all`` on the same held-out steps (``bc_all`` of the train protocol
never saw any test-split step).

On disk (train library): ``<layout>/population.pt`` holds all members' weights stacked in float32
(one file: the batched partner reads them as one array per layer, and the members share
``bc_all``'s normalisation, stored once), ``<layout>/population.json`` the manifest. Members are
ordered by trial id (its number as a number), then player; a member is named
``<trial_id>:<player>``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import torch

from mesh.errors import ArtifactError, MeshError
from mesh.policies import artifacts
from mesh.policies.bc import BCPolicy
from mesh.policies.mlp import softmax_rows
from mesh.threads import single_blas_thread

PROTOCOL = "train"  # the population is made from (and stored in) the train library only
NAME = "population"
FORMAT = "mesh-bc-population-1"


def member_name(trial_id: str, player: int) -> str:
    """A member's name: ``<trial_id>:<player>``."""
    return f"{trial_id}:{int(player)}"


def trial_order(trial_id: str) -> tuple:
    """Sort key: the trial id with its numbers compared as numbers (test-2 before test-13)."""
    return tuple(int(p) if p.isdigit() else p for p in re.split(r"(\d+)", trial_id))


def order_members(pairs) -> list[tuple[str, int]]:
    """(trial_id, player) pairs in the population's order: trial id, then player."""
    return sorted(((str(t), int(p)) for t, p in pairs), key=lambda m: (trial_order(m[0]), m[1]))


class Population:
    """All members of a layout's population: stacked weights and batched NumPy inference.

    ``weights[k]`` is (M, out, in) and ``biases[k]`` (M, out) for layer k; ``mean``/``std`` (the
    normalisation of ``bc_all``) are shared by every member.
    """

    def __init__(self, layout: str, members: list[tuple[str, int]], weights: list[np.ndarray],
                 biases: list[np.ndarray], mean: np.ndarray, std: np.ndarray, config: dict | None = None):
        self.layout = layout
        self.members = [(str(t), int(p)) for t, p in members]
        self.weights = [np.asarray(w, np.float32) for w in weights]
        self.biases = [np.asarray(b, np.float32) for b in biases]
        self.mean = np.asarray(mean, np.float32)
        self.std = np.asarray(std, np.float32)
        self.config = config or {}
        if any(w.shape[0] != len(self.members) for w in self.weights + self.biases):
            raise ArtifactError(f"the population of {layout} has weights for a different number of members.")
        self._wt = [np.ascontiguousarray(np.swapaxes(w, 1, 2)) for w in self.weights]  # (M, in, out)

    def __len__(self) -> int:
        return len(self.members)

    @property
    def names(self) -> list[str]:
        return [member_name(t, p) for t, p in self.members]

    def index(self, name: str) -> int:
        """The position of member ``<trial_id>:<player>``; MeshError naming the members if unknown."""
        try:
            return self.names.index(name)
        except ValueError:
            trials = ", ".join(dict.fromkeys(t for t, _ in self.members))
            raise MeshError(f"no held-out chef '{name}' in the {self.layout} population; members are "
                            f"h_chef:<trial_id>:<player> with player 0 or 1 and trial_id one of {trials} "
                            f"(listed in {artifacts.artifact_path(PROTOCOL, self.layout, NAME, '.json')}).") from None

    def member_policy(self, i: int) -> BCPolicy:
        """Member ``i`` as an ordinary :class:`BCPolicy`."""
        return BCPolicy([w[i] for w in self.weights], [b[i] for b in self.biases], self.mean, self.std,
                        dict(self.config))

    def logits(self, obs: np.ndarray, member: np.ndarray) -> np.ndarray:
        """(N, 6) logits of member ``member[n]`` on observation row ``obs[n]`` (N, 96).

        Each layer is one batched product: rows are gathered into per-member blocks (a stable sort by
        member), multiplied block by block in one ``np.matmul`` over a padded (B, rows, in) stack,
        and put back in order; no Python loop over games.
        """
        member = np.asarray(member, np.int64)
        h = (np.asarray(obs, np.float32) - self.mean) / self.std
        order = np.argsort(member, kind="stable")
        used, start, counts = np.unique(member[order], return_index=True, return_counts=True)
        width = int(counts.max()) if len(counts) else 0
        # slot (b, j) holds row order[start[b] + j] for j < counts[b]
        block = np.repeat(np.arange(len(used)), counts)
        slot = np.arange(len(member)) - start[block]
        x = np.zeros((len(used), width, h.shape[1]), np.float32)
        x[block, slot] = h[order]
        with single_blas_thread():
            for k, (w, b) in enumerate(zip(self._wt, self.biases, strict=True)):
                x = np.matmul(x, w[used]) + b[used][:, None, :]
                if k < len(self._wt) - 1:
                    np.maximum(x, 0.0, out=x)
        out = np.empty((len(member), x.shape[2]), np.float32)
        out[order] = x[block, slot]
        return out

    def probs(self, obs: np.ndarray, member: np.ndarray) -> np.ndarray:
        return softmax_rows(self.logits(obs, member))

    # -- files --
    def save(self, path: Path) -> Path:
        payload = {"format": FORMAT, "layout": self.layout, "members": json.dumps(self.members),
                   "mean": torch.from_numpy(self.mean), "std": torch.from_numpy(self.std),
                   "weights": [torch.from_numpy(w) for w in self.weights],
                   "biases": [torch.from_numpy(b) for b in self.biases], "config": json.dumps(self.config)}
        return artifacts.save_model(path, payload)

    @classmethod
    def load(cls, path: Path) -> Population:
        p = artifacts.load_model(path)
        if not isinstance(p, dict) or p.get("format") != FORMAT:
            raise ArtifactError(f"'{path}' is not a MESH population file.")
        return cls(p["layout"], [tuple(m) for m in json.loads(p["members"])], [w.numpy() for w in p["weights"]],
                   [b.numpy() for b in p["biases"]], p["mean"].numpy(), p["std"].numpy(), json.loads(p["config"]))

    @classmethod
    def stack(cls, layout: str, members: list[tuple[str, int]], policies: list[BCPolicy]) -> Population:
        """Stack fine-tuned members (all with the same normalisation) into one population."""
        first = policies[0]
        if any(not (np.array_equal(p.mean, first.mean) and np.array_equal(p.std, first.std)) for p in policies):
            raise ValueError("population members must share bc_all's normalisation.")
        n_layers = len(first.weights)
        return cls(layout, members, [np.stack([p.weights[k] for p in policies]) for k in range(n_layers)],
                   [np.stack([p.biases[k] for p in policies]) for k in range(n_layers)], first.mean, first.std,
                   dict(first.config))


def population_path(layout: str, library: artifacts.Library = None) -> Path:
    return artifacts.artifact_path(PROTOCOL, layout, NAME, library=library)


_LOADED: dict[tuple[str, float], Population] = {}


def load_population(layout: str, library: artifacts.Library = None) -> Population:
    """A layout's population from the train library, the output library ``library`` first (ArtifactError
    naming ``mesh train`` if absent)."""
    path = artifacts.require(population_path(layout, library), "population", layout, PROTOCOL,
                             f"mesh train --layout {layout} --protocol train --stage bc")
    key = (str(path), path.stat().st_mtime)
    if key not in _LOADED:
        _LOADED[key] = Population.load(path)
    return _LOADED[key]


