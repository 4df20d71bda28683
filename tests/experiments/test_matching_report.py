"""The per-layout verdict on people: written from the numbers, with the measured reason where not."""

from __future__ import annotations

from mesh.experiments.reproduce.matching import people_verdicts


def _row(layout, idx, diff, verdict):
    return {"layout": layout, "agent_index": idx, "diff": diff, "verdict_holm": verdict}


def test_verdicts_name_each_missing_condition():
    population = {"control": {"sample/mesh-adapt": [
        _row("a", 0, 0.4, "wins"), _row("a", 1, 0.1, "ties"),
        _row("b", 0, 0.2, "ties"), _row("b", 1, -0.1, "ties"),
        _row("c", 0, 0.0, "ties"), _row("c", 1, 0.0, "ties")]}}
    unseen = {"a": {"mesh-adapt": {"label_counts": [5, 4], "kappa": {"30s": 0.5}}},
              "b": {"mesh-adapt": {"label_counts": [9, 0], "kappa": {"30s": 0.0}}},
              "c": {"mesh-adapt": {"label_counts": [3, 3], "kappa": {"30s": 0.05}}}}
    truth = {"results": [{"layout": "c", "identification": {"gt-adapt": {"kappa": {"30s": 0.95}}},
                          "oracle_gain": [{"diff": 1.5}, {"diff": 0.9}]}]}
    lines = [x for x in people_verdicts(["a", "b", "c"], population, unseen, "sample", truth) if x.startswith("* ")]
    assert lines[0].startswith("* **a: yes.**")
    assert lines[1].startswith("* **b: no.**") and "one strategy label" in lines[1] and "κ 0.00" in lines[1]
    assert "not Holm-significantly ahead" in lines[1] and "+0.20, -0.10" in lines[1]
    assert lines[2].startswith("* **c: no.**") and "one strategy label" not in lines[2]
    assert "lies in the people" in lines[2] and "+1.20 soups" in lines[2]
    truth["results"][0]["oracle_gain"] = [{"diff": 0.1}, {"diff": -0.3}]
    lines = [x for x in people_verdicts(["c"], population, unseen, "sample", truth) if x.startswith("* ")]
    assert "nothing to exploit" in lines[0] and "-0.10 soups" in lines[0]
    # gt-adapt ahead of the generalist in one seat uncorrected, in none after Holm: "a little"
    truth["results"][0]["comparisons"] = {"gt-adapt vs gt_generalist": [
        {"diff": 0.3, "verdict": "wins", "verdict_holm": "ties"}, {"diff": 0.1, "verdict": "ties", "verdict_holm": "ties"}]}
    lines = [x for x in people_verdicts(["c"], population, unseen, "sample", truth) if x.startswith("* ")]
    assert "+0.30, +0.10 over it" in lines[0] and "in 1 seat uncorrected, in none after Holm" in lines[0]
    assert "nothing to exploit" not in lines[0]
    truth["results"][0]["comparisons"]["gt-adapt vs gt_generalist"][0]["verdict_holm"] = "wins"
    lines = [x for x in people_verdicts(["c"], population, unseen, "sample", truth) if x.startswith("* ")]
    assert "lies in the people" in lines[0]


def test_the_experiment_writes_the_section_from_a_saved_summary(tmp_path):
    import json

    from mesh.experiments.matching_report import Config, main
    from mesh.paths import repo_root

    summary = repo_root() / "docs" / "figures" / "results" / "summary_train.json"
    rows = json.loads(summary.read_text())["population"]["control"]["sample/mesh-adapt"]
    (tmp_path / "control.json").write_text(json.dumps(rows))
    assert main(Config(summary=summary, control=tmp_path / "control.json", md=tmp_path / "people.md")) == 0
    text = (tmp_path / "people.md").read_text()
    assert text.startswith("### Identification of unseen people, with Cohen's κ\n")
    verdicts = [line for line in text.splitlines() if line.startswith("* **")]
    assert [v.split(":")[0] for v in verdicts] == [f"* **{lay}" for lay in json.loads(summary.read_text())[
        "identification"]["unseen"]]
    # the same verdicts, word for word up to the ground-truth clause, as the committed report
    report = (repo_root() / "docs" / "results.md").read_text()
    assert all(v.split(" On ground truth")[0] in report for v in verdicts)
