"""A PPO minibatch's gradient in two parts, the critic's computed by whichever of two processes is free.

The ``overlap`` loop's update is most of a training's CPU time, and its rollout worker idles once
the next rollout is collected. The actor and the critic are separate networks and PPO's loss is a
sum of an actor term (clipped surrogate and entropy bonus) and a critic term (value error), so a
minibatch's gradient falls into two independent parts. The learner computes the actor's part; the
critic's is claimed, under a lock, by the helper (the rollout worker, when it has no rollout to
collect) or else by the learner itself. Both run the same single-threaded torch code on the same
shared parameters and data, so the gradient does not depend on who computed which part or when: a
run is the same, bit for bit, whatever the timing. Each part is computed as
:meth:`mesh.learn.fast_ppo.FastPPO.update` computes it inside its one loss.

Hand-written because torch's data-parallel tools (DDP) are built for one process per core each
running whole steps, not for a process that lends its idle time minibatch by minibatch.
"""

from __future__ import annotations

from multiprocessing.shared_memory import SharedMemory

import numpy as np
import torch

# integer control words (shared): which minibatch is posted, who computes its critic part, whether
# the helper's result is in
SEQ, CLAIM, SLOT, START, STOP, DONE = range(6)
FREE, BY_LEARNER, BY_HELPER = 0, 1, 2


class UpdateShare:
    """Shared memory (returns, the epoch's permutation, the helper's critic gradient and value loss,
    control words) and the lock and semaphores of one learner and one helper."""

    def __init__(self, size: int, n_critic: int, ctx):
        layout = (("ret", np.float32, size), ("perm", np.int64, size), ("grad", np.float32, n_critic),
                  ("v_loss", np.float32, 1), ("ictrl", np.int64, 6))
        total = sum(np.dtype(d).itemsize * n for _, d, n in layout)
        self.mem = SharedMemory(create=True, size=total)
        self.arrays: dict[str, np.ndarray] = {}
        off = 0
        for name, dtype, n in layout:
            self.arrays[name] = np.ndarray((n,), dtype, buffer=self.mem.buf, offset=off)
            off += np.dtype(dtype).itemsize * n
        self.arrays["ictrl"][:] = 0
        self.tensors = {k: torch.from_numpy(v) for k, v in self.arrays.items() if k != "ictrl"}
        self.lock = ctx.Lock()
        self.posted = ctx.Semaphore(0)  # one release per minibatch offered (and per message to the helper)
        self.done = ctx.Semaphore(0)  # one release per critic part of the helper's that the learner takes

    def close(self) -> None:
        self.tensors, self.arrays = {}, {}
        self.mem.close()
        try:
            self.mem.unlink()
        except FileNotFoundError:
            pass


def critic_params(model) -> list[torch.Tensor]:
    """The critic's parameters (hidden value layers, then the value head)."""
    return [*model.vf.parameters(), *model.value_head.parameters()]


def actor_loss(model, obs: torch.Tensor, acts: torch.Tensor, adv: torch.Tensor, old_logp: torch.Tensor,
               weights: torch.Tensor, ent_coef: float, clip: float) -> tuple[torch.Tensor, ...]:
    """The actor's term of the PPO loss on one minibatch (as FastPPO's), its surrogate and entropy."""
    logp_all = torch.log_softmax(model.action_head(model.pi(obs)), dim=1)
    logp = logp_all.gather(1, acts[:, None]).squeeze(1)
    entropy = -(logp_all.exp() * logp_all).sum(dim=1)
    if adv.numel() > 1:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    ratio = torch.exp(logp - old_logp)
    surrogate = torch.min(adv * ratio, adv * torch.clamp(ratio, 1 - clip, 1 + clip)) * weights
    pg_loss = -surrogate.mean()
    return pg_loss - ent_coef * entropy.mean(), pg_loss, entropy


def critic_gradient(model, obs: torch.Tensor, ret: torch.Tensor, vf_coef: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The critic's gradient (flat, over :func:`critic_params`) on one minibatch, and its value loss."""
    values = model.value_head(model.vf(obs)).squeeze(-1)
    v_loss = torch.nn.functional.mse_loss(ret, values)
    grads = torch.autograd.grad(vf_coef * v_loss, critic_params(model))
    return torch.cat([g.reshape(-1) for g in grads]), v_loss.detach()


def post(share: UpdateShare, start: int, stop: int, offer: bool) -> int:
    """Post a minibatch (in the learner): its critic part free for the helper when ``offer``."""
    ictrl = share.arrays["ictrl"]
    with share.lock:
        ictrl[START], ictrl[STOP] = start, stop
        ictrl[CLAIM] = FREE if offer else BY_LEARNER
        ictrl[DONE] = 0
        ictrl[SEQ] += 1
        seq = int(ictrl[SEQ])
    if offer:
        share.posted.release()
    return seq


def helper_result(share: UpdateShare, patience: float | None, alive) -> bool:
    """After the learner's actor part: whether the helper's critic part is (or, within ``patience``
    seconds, comes) in; if not, the part is the learner's to compute, and a late result of the
    helper's is dropped. ``patience`` None leaves every critic part to the helper and waits for it
    as long as it is ``alive()``."""
    ictrl = share.arrays["ictrl"]
    if patience is None:
        while not share.done.acquire(timeout=1.0):
            if not alive():
                return False
        return True
    with share.lock:
        if ictrl[CLAIM] == FREE:
            ictrl[CLAIM] = BY_LEARNER
            return False
        if ictrl[DONE]:
            share.done.acquire()  # released under the lock with DONE set: there
            return True
    if share.done.acquire(timeout=patience):
        return True
    with share.lock:
        if ictrl[DONE]:  # it came in between
            share.done.acquire()
            return True
        ictrl[CLAIM] = BY_LEARNER  # the helper's result, when it comes, is dropped
        return False


def help_once(share: UpdateShare, model, slots_views: list[dict[str, np.ndarray]], config) -> bool:
    """Claim and compute the posted minibatch's critic part if it is still free (in the helper);
    returns whether the learner took the result."""
    ictrl = share.arrays["ictrl"]
    with share.lock:
        if ictrl[CLAIM] != FREE or ictrl[SEQ] == 0:
            return False
        ictrl[CLAIM] = BY_HELPER
        seq, slot, start, stop = int(ictrl[SEQ]), int(ictrl[SLOT]), int(ictrl[START]), int(ictrl[STOP])
    obs = slots_views[slot]["obs"]
    idx = share.tensors["perm"][start:stop]
    grad, v_loss = critic_gradient(model, torch.from_numpy(obs.reshape(-1, obs.shape[-1])).index_select(0, idx),
                                   share.tensors["ret"].index_select(0, idx), config.vf_coef)
    with share.lock:
        if ictrl[SEQ] != seq or ictrl[CLAIM] != BY_HELPER:
            return False  # the learner did not wait for it (this process was slow)
        share.tensors["grad"].copy_(grad)
        share.tensors["v_loss"].copy_(v_loss)
        ictrl[DONE] = 1
        share.done.release()
    return True


__all__ = ["UpdateShare", "critic_params", "actor_loss", "critic_gradient", "post", "helper_result", "help_once"]
