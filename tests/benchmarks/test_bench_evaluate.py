"""The MoE step-cost benchmark (``benchmarks/evaluate.py``, loaded by its path) times both beliefs."""

from __future__ import annotations

from mesh.cli.bench import load_benchmark

evaluate = load_benchmark("evaluate")


def test_step_cost_benchmark_times_both_beliefs():
    paper = evaluate.moe_step_cost(k=4, batches=(1, 4), steps=3)
    bayes = evaluate.moe_step_cost(k=4, batches=(1, 4), steps=3, belief="likelihood")
    assert paper["human_models"] == "experts" and bayes["human_models"] == "bc" and bayes["experts"] == "strategy"
    assert [r["games"] for r in bayes["rows"]] == [1, 4] and all(r["ms_per_step"] > 0 for r in bayes["rows"])
