"""The ground-truth experiment: partners whose strategy is known by construction (docs/ground-truth.md).

After Hidden-Utility Self-Play (Yu et al., ICLR 2023), each partner maximises a hidden linear
utility over its own events; MESH is then validated where the answer is known. Modules:

* :mod:`~mesh.experiments.ground_truth.utility` — the hidden utilities (style classes, draws,
  features) and their reward kind ``hidden_utility`` (registered with
  :func:`mesh.learn.shaping.register_reward_kind`);
* :mod:`~mesh.experiments.ground_truth.agents` — the partners and the agents that answer them by name
  (``gt:<split>``, ``gt:<name>``, ``gt-adapt``, ``gt-mesh``, ``gt-mesh-bayes``, ``gt_generalist``,
  ``gt_br:<k>``), the ``mesh.agents`` entry-point plugin;
* :mod:`~mesh.experiments.ground_truth.pool` — ``mesh run ground-truth``: the pool and the responses;
* :mod:`~mesh.experiments.ground_truth.evaluation` — ``mesh run ground-truth-eval``: the recogniser,
  the agents and the verdicts;
* :mod:`~mesh.experiments.ground_truth.why` — ``mesh run ground-truth-why``: why matching gains little;
* :mod:`~mesh.experiments.ground_truth.recipe` — ``mesh run ground-truth-recipe``: the responses'
  fine-tuning recipe compared on validation partners.
"""
