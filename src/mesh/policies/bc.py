"""A behaviour-cloning network for inference in NumPy, and its model file (``mesh-bc-1``).

Trained by :func:`mesh.learn.bc.fit_bc`; the library's ``bc_all``, ``h_proxy`` and ``bc_<k>`` and
every held-out population member (:mod:`mesh.policies.population`) are such networks.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from mesh.env.state import N_ACTIONS
from mesh.policies import artifacts
from mesh.policies.mlp import softmax_rows
from mesh.threads import single_blas_thread


class BCPolicy:
    """A trained BC network for inference in NumPy: ``probs(obs (N, 96)) -> (N, 6)``."""

    def __init__(self, weights: list[np.ndarray], biases: list[np.ndarray], mean: np.ndarray, std: np.ndarray,
                 config: dict | None = None):
        self.weights = [np.asarray(w, np.float32) for w in weights]
        self.biases = [np.asarray(b, np.float32) for b in biases]
        self.mean = np.asarray(mean, np.float32)
        self.std = np.asarray(std, np.float32)
        self.config = config or {}
        self._wt: list[np.ndarray] | None = None

    def logits(self, obs: np.ndarray) -> np.ndarray:
        """(N, 6) logits; BLAS runs single-threaded (small matmuls are far slower with threads on busy cores)."""
        if self._wt is None:
            self._wt = [np.ascontiguousarray(w.T) for w in self.weights]
        h = (np.asarray(obs, np.float32) - self.mean) / self.std
        with single_blas_thread():
            for k, (w, b) in enumerate(zip(self._wt, self.biases, strict=True)):
                h = h @ w + b
                if k < len(self._wt) - 1:
                    np.maximum(h, 0.0, out=h)
        return h

    def probs(self, obs: np.ndarray) -> np.ndarray:
        return softmax_rows(self.logits(obs))

    # -- torch conversion and files --
    def to_torch(self):
        net = make_net(self.weights[0].shape[1], tuple(w.shape[0] for w in self.weights[:-1]))

        with torch.no_grad():
            for lin, w, b in zip(linears(net), self.weights, self.biases, strict=True):
                lin.weight.copy_(torch.from_numpy(w))
                lin.bias.copy_(torch.from_numpy(b))
        return net

    @classmethod
    def from_torch(cls, net, mean: np.ndarray, std: np.ndarray, config: dict | None = None) -> BCPolicy:
        lins = linears(net)
        return cls([lin.weight.detach().cpu().numpy().copy() for lin in lins],
                   [lin.bias.detach().cpu().numpy().copy() for lin in lins], mean, std, config)

    def save(self, path: Path) -> Path:
        payload = {"format": "mesh-bc-1", "mean": torch.from_numpy(self.mean), "std": torch.from_numpy(self.std),
                   "weights": [torch.from_numpy(w) for w in self.weights],
                   "biases": [torch.from_numpy(b) for b in self.biases], "config": json.dumps(self.config)}
        return artifacts.save_model(path, payload)

    @classmethod
    def load(cls, path: Path) -> BCPolicy:
        p = artifacts.load_model(path)
        if not isinstance(p, dict) or p.get("format") != "mesh-bc-1":
            raise artifacts.ArtifactError(f"'{path}' is not a MESH BC model file.")
        return cls([w.numpy() for w in p["weights"]], [b.numpy() for b in p["biases"]], p["mean"].numpy(),
                   p["std"].numpy(), json.loads(p["config"]))


def make_net(n_in: int, hidden: tuple[int, ...]):
    layers: list[nn.Module] = []
    prev = n_in
    for h in hidden:
        layers += [nn.Linear(prev, h), nn.ReLU()]
        prev = h
    layers.append(nn.Linear(prev, N_ACTIONS))
    return nn.Sequential(*layers)


def linears(net) -> list:
    return [m for m in net if isinstance(m, nn.Linear)]


