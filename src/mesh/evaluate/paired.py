"""The paired population table from two saved ``mesh evaluate --partner h_population --json`` outputs.

:func:`paired_rows` gives, per (layout, position), agent
A's and agent B's mean soups over the population members, the mean of the per-member differences
A − B, its 95% t confidence interval, the paired t-test p and the verdict (wins / ties / loses), as
:func:`mesh.evaluate.experiments.paired_population_table` does for per-game frames. Both files
must come from the same games (same ``--games``, ``--seed`` and ``--train-seed`` list), so that
each member's two means are paired. Beside the uncorrected verdict: the p-value and verdict
Holm-corrected over the file's cells (``p_holm``, ``verdict_holm``), and the difference of every
training seed's mean (``seed_diffs``, from the files' ``seed_soups_means``); :func:`markdown` the table.
``mesh run paired --a A.json --b B.json`` prints it.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from mesh.errors import MeshError
from mesh.evaluate.significance import holm, verdict


def paired_rows(rows_a: list[dict], rows_b: list[dict]) -> list[dict]:
    """One row per (layout, agent_index) present in both, members paired by name."""
    index_b = {(r["layout"], r["agent_index"]): r for r in rows_b}
    out = []
    for ra in rows_a:
        rb = index_b.get((ra["layout"], ra["agent_index"]))
        if rb is None or not ra.get("per_partner") or not rb.get("per_partner"):
            continue
        if ra.get("train_seeds") != rb.get("train_seeds") or ra.get("games_per_partner") != rb.get("games_per_partner"):
            raise MeshError(f"{ra['layout']} chef {ra['agent_index']}: the two files were not played with the same "
                            "games (--games and --train-seed differ).")
        mb = {m["member"]: m["soups_mean"] for m in rb["per_partner"]}
        pairs = [(m["soups_mean"], mb[m["member"]]) for m in ra["per_partner"] if m["member"] in mb]
        a, b = np.array(pairs, float).T
        d = a - b
        n = len(d)
        mean, se = float(d.mean()), float(d.std(ddof=1) / np.sqrt(n))
        half = float(stats.t.ppf(0.975, n - 1) * se) if se > 0 else 0.0
        p = float(stats.ttest_1samp(d, 0.0).pvalue) if se > 0 else (1.0 if mean == 0 else 0.0)
        lo, hi = mean - half, mean + half
        out.append({"layout": ra["layout"], "agent_index": int(ra["agent_index"]), "members": n,
                    "games_per_member": int(ra["games_per_partner"]), "a": ra["agent"], "b": rb["agent"],
                    "a_mean": float(a.mean()), "b_mean": float(b.mean()), "diff": mean, "ci_low": lo, "ci_high": hi,
                    "p": p, "members_better": int((d > 0).sum()), "members_worse": int((d < 0).sum()),
                    "verdict": "wins" if lo > 0 else "loses" if hi < 0 else "ties",
                    "seed_diffs": [round(x - y, 3) for x, y in zip(ra.get("seed_soups_means") or [],
                                                                   rb.get("seed_soups_means") or [], strict=False)]})
    for r, ph in zip(out, holm([r["p"] for r in out]), strict=True):
        r["p_holm"] = float(ph)
        r["verdict_holm"] = verdict(r["diff"], float(ph))
    return out


def markdown(rows: list[dict]) -> str:
    """The paired rows as a Markdown table with a summary sentence."""
    if not rows:
        return "(no paired cells)"
    a, b = rows[0]["a"], rows[0]["b"]
    lines = [f"| layout | chef | members | {a} | {b} | diff | 95% CI | p | better / worse members | verdict | "
             "Holm p | Holm verdict | per training seed |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        seeds = ", ".join(f"{d:+.2f}" for d in r.get("seed_diffs") or [])
        lines.append(f"| {r['layout']} | {r['agent_index'] + 1} | {r['members']} | {r['a_mean']:.2f} | "
                     f"{r['b_mean']:.2f} | {r['diff']:+.2f} | [{r['ci_low']:+.2f}, {r['ci_high']:+.2f}] | "
                     f"{r['p']:.3g} | {r['members_better']} / {r['members_worse']} | {r['verdict']} | "
                     f"{r['p_holm']:.3g} | {r['verdict_holm']} | {seeds} |")
    v = [r["verdict"] for r in rows]
    h = [r["verdict_holm"] for r in rows]
    lines += ["", f"{a} versus {b}: wins {v.count('wins')}, ties {v.count('ties')}, loses {v.count('loses')} "
              f"of {len(rows)} cells (after Holm: wins {h.count('wins')}, loses {h.count('loses')}); mean difference "
              f"{np.mean([r['diff'] for r in rows]):+.3f} soups per game."]
    return "\n".join(lines)
