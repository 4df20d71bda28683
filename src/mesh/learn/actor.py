"""The actor of a PPO policy (SB3's or the ``fast`` loop's network): its Linear layers and their parameters."""

from __future__ import annotations


def actor_linears(policy) -> list:
    """The actor's Linear layers in order: the hidden policy layers, then the action head (an SB3
    policy or the ``fast`` loop's network)."""
    if hasattr(policy, "actor_linears"):
        return policy.actor_linears()
    return [m for m in policy.mlp_extractor.policy_net if hasattr(m, "weight")] + [policy.action_net]


def actor_parameters(policy) -> list:
    """The parameters of the actor alone (the hidden policy layers and the action head)."""
    return [param for lin in actor_linears(policy) for param in lin.parameters()]
