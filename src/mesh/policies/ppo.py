"""An exported PPO actor for inference in NumPy (the ``mesh-ppo-1`` payload of
:func:`mesh.learn.ppo.export_policy`); :class:`mesh.agents.ppo_agent.PPOAgent` plays it."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from mesh.errors import MeshError
from mesh.policies.mlp import softmax_rows


class PPOPolicy:
    """An exported PPO actor for inference in NumPy: ``probs(obs (N, 96)) -> (N, 6)``."""

    def __init__(self, weights: list[np.ndarray], biases: list[np.ndarray], activation: str = "relu",
                 config: dict | None = None, obs_scale: np.ndarray | None = None):
        self.obs_scale = None if obs_scale is None else np.asarray(obs_scale, np.float32)
        self.weights = [np.ascontiguousarray(np.asarray(w, np.float32).T) for w in weights]
        self.biases = [np.asarray(b, np.float32) for b in biases]
        self.activation = activation
        self.config = config or {}

    @classmethod
    def from_payload(cls, p: dict[str, Any]) -> PPOPolicy:
        if not isinstance(p, dict) or p.get("format") != "mesh-ppo-1":
            raise MeshError("the file is not a MESH PPO policy.")
        w = [np.asarray(t) for t in p["weights"]]
        b = [np.asarray(t) for t in p["biases"]]
        scale = p.get("obs_scale")
        return cls(w, b, p.get("activation", "relu"), json.loads(p.get("config", "{}")),
                   None if scale is None else np.asarray(scale))

    def logits(self, obs: np.ndarray) -> np.ndarray:
        h = np.asarray(obs, np.float32)
        if self.obs_scale is not None:
            h = h * self.obs_scale
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = h @ w + b
            if k < last:
                h = np.maximum(h, 0.0, out=h) if self.activation == "relu" else np.tanh(h, out=h)
        return h

    def probs(self, obs: np.ndarray) -> np.ndarray:
        return softmax_rows(self.logits(obs))
