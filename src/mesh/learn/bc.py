"""Behaviour cloning on the 2019 human trials (Carroll et al. 2019's BC, re-implemented).

A 2x64 ReLU MLP maps one chef's 96 features (:func:`mesh.env.features.featurize`, the chef's own
row) to logits over the 6 actions. Features are normalised by the training mean/std, stored in the
model. Both chef positions of every trial in a set are training samples; Adam, batch 64, early
stopping on a random 15% validation split.

Models of the library (trained by :func:`mesh.learn.bc_library.train_bc_models`): ``bc_all`` (all teams of the protocol's data),
``h_proxy`` (the test split only: the held-out human stand-in) and ``bc_<k>`` (``bc_all``
fine-tuned on strategy k's teams).

Idle steps: about 60% of recorded actions are STAY (a step is logged every 150 ms whether or not a
key is pressed). ``stay_policy="keep"`` trains on all steps (Carroll et al.); ``"drop"`` leaves
out every STAY step. ``"drop"`` gave more BC+BC soups on all five layouts (docs/policies.md), so it
is the default; the held-out report scores both all steps and non-STAY steps.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from mesh.env.features import N_FEATURES, featurize
from mesh.env.state import N_ACTIONS, STAY
from mesh.policies.bc import BCPolicy, make_net

STAY_POLICIES = ("keep", "drop")


@dataclass
class BCConfig:
    """Every BC hyperparameter (saved in each model file and manifest)."""

    hidden: tuple[int, ...] = (64, 64)
    lr: float = 1e-3
    batch_size: int = 64
    val_frac: float = 0.15
    max_epochs: int = 60
    patience: int = 5  # epochs without a better validation loss before stopping
    stay_policy: str = "drop"  # "keep" (Carroll et al.) or "drop" STAY steps (measured better; see above)
    finetune_lr: float = 3e-4  # bc_<k>: fine-tuning rate from bc_all's weights
    finetune_max_epochs: int = 30
    eval_games: int = 100  # BC+BC games (400 steps) reported per model
    seed: int = 0
    threads: int = 1  # torch threads (small batches are faster on one)

    def __post_init__(self) -> None:
        if self.stay_policy not in STAY_POLICIES:
            raise ValueError(f"stay_policy must be one of {STAY_POLICIES}, got {self.stay_policy!r}")
        self.hidden = tuple(int(h) for h in self.hidden)


# ---- data -------------------------------------------------------------------------------------

_FEATURE_CACHE: dict[str, np.ndarray] = {}


def trial_features(trial) -> np.ndarray:
    """(T, 2, 96) features of a trial's recorded states (cached by trial id)."""
    key = f"{trial.trial_id}:{trial.n_steps}"
    out = _FEATURE_CACHE.get(key)
    if out is None:
        out = featurize(trial.layout_obj, trial.states)[: trial.n_steps]
        _FEATURE_CACHE[key] = out
    return out


def validation_mask(trial, val_frac: float, seed: int) -> np.ndarray:
    """(T, 2) bool: which samples of a trial are validation samples.

    Fixed by (seed, trial id), so a model fine-tuned from ``bc_all`` is validated on samples that
    ``bc_all`` never trained on.
    """
    key = zlib.crc32(trial.trial_id.encode())
    return np.random.default_rng([seed, key]).random((trial.n_steps, 2)) < val_frac


def bc_dataset(trials, stay_policy: str = "keep", val_frac: float | None = None,
               seed: int = 0) -> tuple[np.ndarray, ...]:
    """Samples (X (M, 96) float32, y (M,) int64) from both chefs of every trial.

    With ``val_frac`` also returns the (M,) validation mask of :func:`validation_mask`.
    """
    xs, ys, vs = [], [], []
    for tr in trials:
        f = trial_features(tr)
        vm = validation_mask(tr, val_frac, seed) if val_frac is not None else None
        for i in range(2):
            a = tr.actions[:, i].astype(np.int64)
            keep = np.ones(len(a), bool) if stay_policy == "keep" else a != STAY
            xs.append(f[keep, i])
            ys.append(a[keep])
            if vm is not None:
                vs.append(vm[keep, i])
    if not xs:
        X, y, v = np.zeros((0, N_FEATURES), np.float32), np.zeros(0, np.int64), np.zeros(0, bool)
    else:
        X, y = np.concatenate(xs).astype(np.float32), np.concatenate(ys)
        v = np.concatenate(vs) if vs else None
    return (X, y) if val_frac is None else (X, y, v)


def norm_stats(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = X.mean(axis=0).astype(np.float32)
    std = X.std(axis=0).astype(np.float32)
    std[std < 1e-6] = 1.0
    return mean, std


@dataclass
class FitInfo:
    epochs: int
    best_epoch: int
    val_loss: float
    val_accuracy: float
    n_train: int
    n_val: int
    seconds: float
    history: list[float] = field(default_factory=list)


def fit_bc(X: np.ndarray, y: np.ndarray, config: BCConfig | None = None, init: BCPolicy | None = None,
           finetune: bool = False, val_mask: np.ndarray | None = None) -> tuple[BCPolicy, FitInfo]:
    """Train (or, from ``init``, fine-tune) a BC policy with early stopping on a validation split.

    The split is ``val_mask`` when given, else a random ``config.val_frac`` of the samples. A
    fine-tuned model keeps ``init``'s normalisation; otherwise mean/std come from the training part.
    """
    cfg = config or BCConfig()
    if len(y) < 10:
        raise ValueError(f"BC needs at least 10 samples, got {len(y)}.")
    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    if val_mask is not None and 0 < int(val_mask.sum()) < len(y):
        val, tr = np.flatnonzero(val_mask), np.flatnonzero(~val_mask)
    else:
        perm = rng.permutation(len(y))
        n_val = max(1, int(round(cfg.val_frac * len(y))))
        val, tr = perm[:n_val], perm[n_val:]
    n_val = len(val)
    if init is not None:
        mean, std = init.mean, init.std
        net = init.to_torch()
    else:
        mean, std = norm_stats(X[tr])
        net = make_net(X.shape[1], cfg.hidden)
    Xn = torch.from_numpy((X - mean) / std)
    yt = torch.from_numpy(y.astype(np.int64))
    Xtr, ytr, Xva, yva = Xn[tr], yt[tr], Xn[val], yt[val]
    opt = torch.optim.Adam(net.parameters(), lr=cfg.finetune_lr if finetune else cfg.lr, fused=True)
    max_epochs = cfg.finetune_max_epochs if finetune else cfg.max_epochs

    def val_stats() -> tuple[float, float]:
        with torch.no_grad():
            out = net(Xva)
            return float(F.cross_entropy(out, yva)), float((out.argmax(1) == yva).float().mean())

    best_loss, best_acc = val_stats()
    best_state = {k: v.clone() for k, v in net.state_dict().items()}
    best_epoch, bad, history, epoch = 0, 0, [best_loss], 0
    gen = torch.Generator().manual_seed(cfg.seed)
    for epoch in range(1, max_epochs + 1):
        order = torch.randperm(len(ytr), generator=gen)
        xe, ye = Xtr[order], ytr[order]
        for s in range(0, len(order), cfg.batch_size):
            loss = F.cross_entropy(net(xe[s : s + cfg.batch_size]), ye[s : s + cfg.batch_size])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        vl, va = val_stats()
        history.append(vl)
        if vl < best_loss - 1e-5:
            best_loss, best_acc, best_epoch, bad = vl, va, epoch, 0
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        else:
            bad += 1
            if bad >= cfg.patience:
                break
    net.load_state_dict(best_state)
    policy = BCPolicy.from_torch(net, mean, std, asdict(cfg))
    info = FitInfo(epoch, best_epoch, best_loss, best_acc, len(tr), n_val, time.perf_counter() - t0, history)
    return policy, info


# ---- metrics ----------------------------------------------------------------------------------

def action_metrics(policy: BCPolicy, X: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """Accuracy (argmax) and mean negative log-likelihood of actions ``y`` under ``policy``."""
    if len(y) == 0:
        return {"accuracy": float("nan"), "nll": float("nan"), "n": 0}
    p = policy.probs(X)
    nll = -np.log(np.clip(p[np.arange(len(y)), y], 1e-12, None))
    return {"accuracy": float((p.argmax(1) == y).mean()), "nll": float(nll.mean()), "n": int(len(y))}


def majority_metrics(y_train: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """The majority-action predictor: accuracy of always predicting the commonest training action,
    NLL of predicting the training action frequencies (add-one smoothed)."""
    counts = np.bincount(y_train, minlength=N_ACTIONS).astype(np.float64) + 1.0
    freq = counts / counts.sum()
    if len(y) == 0:
        return {"accuracy": float("nan"), "nll": float("nan"), "majority_action": int(freq.argmax())}
    return {"accuracy": float((y == freq.argmax()).mean()), "nll": float(-np.log(freq[y]).mean()),
            "majority_action": int(freq.argmax())}


def heldout_report(policy: BCPolicy, train_trials, test_trials, stay_policy: str) -> dict:
    """Held-out accuracy/NLL of ``policy`` on ``test_trials``, on all steps and on non-STAY steps, each
    against the majority predictor fitted to the training trials' steps of the same kind."""
    _, y_tr_all = bc_dataset(train_trials, "keep")
    _, y_tr_mov = bc_dataset(train_trials, "drop")
    X_all, y_all = bc_dataset(test_trials, "keep")
    X_mov, y_mov = bc_dataset(test_trials, "drop")
    return {"heldout_trials": [t.trial_id for t in test_trials], "stay_policy": stay_policy,
            "all_steps": action_metrics(policy, X_all, y_all),
            "all_steps_majority": majority_metrics(y_tr_all, y_all),
            "non_stay_steps": action_metrics(policy, X_mov, y_mov),
            "non_stay_steps_majority": majority_metrics(y_tr_mov, y_mov)}
