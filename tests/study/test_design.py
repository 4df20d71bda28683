from collections import Counter

import pytest

from mesh.study.config import load_config
from mesh.study.design import balanced_latin_square, condition_order, plan_for
from mesh.study.errors import StudyConfigError


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_latin_square_is_balanced(n):
    rows = balanced_latin_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for row in rows:
        assert sorted(row) == list(range(n))
    for pos in range(n):  # every treatment equally often at every position
        assert len(set(Counter(r[pos] for r in rows).values())) == 1
    pairs = Counter((r[i], r[i + 1]) for r in rows for i in range(n - 1))
    assert len(pairs) == n * (n - 1) and len(set(pairs.values())) == 1  # first-order carry-over balanced


def test_plan_follows_the_study_design():
    cfg = load_config()
    plan = plan_for(cfg, 0)
    kinds = [s["kind"] for s in plan]
    assert kinds[:3] == ["consent", "instructions", "tutorial"] and kinds[-1] == "done"
    assert kinds.count("round") == 10 and kinds.count("likert") == 10 and kinds.count("preference") == 5
    for i, s in enumerate(plan):
        if s["kind"] == "round":
            assert plan[i + 1]["kind"] == "likert" and plan[i + 1]["round_index"] == s["round_index"]
    rounds = [s for s in plan if s["kind"] == "round"]
    assert [r["round_index"] for r in rounds] == list(range(10))
    for k in range(0, 10, 2):  # both agents per layout, back to back
        assert rounds[k]["layout"] == rounds[k + 1]["layout"]
        assert {rounds[k]["agent"], rounds[k + 1]["agent"]} == set(cfg.agents)


def test_agent_order_is_counterbalanced_per_layout():
    cfg = load_config()
    firsts = Counter()
    for n in range(20):
        plan = plan_for(cfg, n)
        seen = set()
        for s in plan:
            if s["kind"] == "round" and s["layout"] not in seen:
                seen.add(s["layout"])
                firsts[(s["layout"], s["agent"])] += 1
    assert set(firsts.values()) == {10}
    assert condition_order(plan_for(cfg, 0)) != condition_order(plan_for(cfg, 1))


def test_config_errors_are_one_sentence(tmp_path):
    bad = tmp_path / "s.toml"
    cases = {
        'nonsense = 1': "unknown setting 'nonsense'",
        'step_ms = "fast"': "wrong type",
        'agents = ["greedy", "nobody"]\nlabels = ["A", "B"]': "unknown agent 'nobody'",
        'layouts = ["moon_base"]': "unknown layout",
        'agent_index = 2': "agent_index",
        'labels = ["A"]': "labels",
        'this is not toml': "not valid TOML",
    }
    for text, msg in cases.items():
        bad.write_text(text)
        with pytest.raises(StudyConfigError, match=msg):
            load_config(bad)
    cfg = load_config(None, step_ms=50.0, round_s=2.0)
    assert cfg.round_steps == 40
