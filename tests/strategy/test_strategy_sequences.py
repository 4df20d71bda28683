"""Encoding event tables: the alphabet, ξ order, soups, and clear errors on bad input."""

from __future__ import annotations

import pandas as pd
import pytest

from mesh.strategy import Alphabet, StrategyError, StrategyRecogniser, TeamSequences, sequences_from_table


def test_paper_alphabet_has_fourteen_role_keeping_symbols():
    a = Alphabet()
    assert a.size == 14
    assert a.encode(0, "pickup_onion") == 0 and a.encode(1, "pickup_onion") == 7
    assert a.decode(13) == (1, "serve_soup")
    assert a.symbols[7] == "1:pickup_onion"


def test_alphabet_is_configurable():
    a = Alphabet(players=("human", "robot", "drone"), subtasks=("scan", "lift"))
    assert a.size == 6 and a.encode("drone", "lift") == 5


def test_within_a_step_player0_comes_before_player1():
    df = pd.DataFrame({
        "team": ["a"] * 4, "t": [3, 3, 1, 5], "player": [1, 0, 1, 0],
        "subtask": ["pickup_dish", "pickup_onion", "place_onion", "serve_soup"], "score": [20] * 4,
    })
    seqs = sequences_from_table(df, Alphabet(), min_length=1)
    a = Alphabet()
    expected = [a.encode(1, "place_onion"), a.encode(0, "pickup_onion"), a.encode(1, "pickup_dish"), a.encode(0, "serve_soup")]
    assert seqs.symbols[0].tolist() == expected
    assert seqs.soups == {"a": 4.0}


def _table(n_teams=4, length=12, **over):
    rows = []
    for i in range(n_teams):
        for t in range(length):
            rows.append({"team": f"team{i}", "t": t, "player": t % 2, "subtask": "pickup_onion" if t % 3 else "serve_soup"})
    df = pd.DataFrame(rows)
    for k, v in over.items():
        df[k] = v
    return df


def test_unknown_subtask_name_is_one_clear_sentence():
    df = _table()
    df.loc[5, "subtask"] = "juggle"
    with pytest.raises(StrategyError, match=r"Unknown subtask name 'juggle' in team 'team0'"):
        sequences_from_table(df, Alphabet())


def test_team_with_no_events_raises_or_is_listed_when_skipping():
    df = pd.concat([_table(), pd.DataFrame([{"team": "idle", "t": 0, "player": 0, "subtask": None}])])
    with pytest.raises(StrategyError, match="'idle' has no subtask events"):
        sequences_from_table(df, Alphabet())
    seqs = sequences_from_table(df, Alphabet(), on_bad_team="skip")
    assert "idle" not in seqs.teams and "no subtask events" in seqs.skipped["idle"]


def test_too_short_and_empty_sequences_raise():
    with pytest.raises(StrategyError, match="only 3 subtask events, fewer than the minimum of 10") as err:
        sequences_from_table(_table(length=3), Alphabet())
    assert "mesh strategies fit --skip-bad-teams" in str(err.value)  # names the option that leaves them out
    with pytest.raises(StrategyError, match="no subtask events"):
        TeamSequences.from_mapping({"a": []}, Alphabet())


def test_empty_table_and_missing_columns_raise():
    with pytest.raises(StrategyError, match="no rows"):
        sequences_from_table(_table().iloc[:0], Alphabet())
    with pytest.raises(StrategyError, match="lacks the column"):
        sequences_from_table(_table().drop(columns=["player"]), Alphabet())


def test_fewer_teams_than_clusters_raise():
    two = sequences_from_table(_table(n_teams=2), Alphabet())
    with pytest.raises(StrategyError, match="at least 3 are needed"):
        StrategyRecogniser().fit(two)
    four = sequences_from_table(_table(n_teams=4), Alphabet())
    with pytest.raises(StrategyError, match="Cannot split 4 teams into 5 strategies: K must be fewer"):
        StrategyRecogniser(k_grid=(2, 5)).fit(four)


def test_identical_teams_cannot_be_clustered():
    same = sequences_from_table(_table(n_teams=5), Alphabet())
    with pytest.raises(StrategyError, match="identical"):
        StrategyRecogniser(n_hidden_grid=(2,), n_restarts=1).fit(same)
    # an evaluation against known labels scores them as one cluster instead (ARI 0)
    rec = StrategyRecogniser(n_hidden_grid=(2,), n_restarts=1, on_identical="one_cluster").fit(same)
    assert rec.k_ == 1 and rec.labels_.tolist() == [0] * 5
    assert all(sel.k == 1 for sel in rec.selections_.values())
    with pytest.raises(StrategyError, match="on_identical"):
        StrategyRecogniser(on_identical="drop").fit(same)


def test_unknown_representation_raises():
    with pytest.raises(StrategyError, match="Unknown representation 'pca'"):
        StrategyRecogniser(representation="pca").fit(sequences_from_table(_table(), Alphabet()))
