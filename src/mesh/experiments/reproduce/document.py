"""The one results report and the README's headline: where each protocol's lines go.

``mesh reproduce --protocol train`` and ``--protocol all`` each write their section of the one report
``docs/results.md`` (between markers, the other protocol's section kept as it is): the held-out
protocol without the per-pair tables :data:`DROPS` names and section 4 cut to its main table, the
paper's protocol kept to the sections :data:`PAPER_SECTIONS` names (those :data:`PAPER_TABLELESS` names
without their tables). Every number either computes is
in ``docs/figures/results/summary_<protocol>.json`` and the per-game CSVs beside it; ``--out FILE``
writes a protocol's whole report (every table) there instead. The README's headline table is
written from the two summaries' numbers, between its own markers.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mesh.paths import atomic_write_text

REPORT = Path("docs/results.md")
README = Path("README.md")
ORDER = ("train", "all")  # the sections' order in the report
TITLE = "# MESH results — "  # a protocol's own report starts so
INTRO = ["# MESH results", "",
         "One report, two protocols, every finding sentence generated from the numbers by `mesh reproduce`: "
         "first the held-out protocol (`--protocol train`: the library and its strategies come from the train "
         "split, the people it plays are unseen), then the paper's protocol (`--protocol all`: every team, the "
         "test-split people in-sample), condensed to its summary, its verdicts and the findings of MESH with the proxy "
         "partner (the paper's Figure 7), its experts and identification, without their tables. Every number either protocol computes, the tables left out here "
         "included (the other agents' pairings, fluency, per training seed, each ground-truth comparison), is in "
         "`docs/figures/results/summary_<protocol>.json` and the per-game CSVs beside it; `mesh reproduce --out "
         "FILE` writes a protocol's whole report, every table, to FILE.", ""]
# the paper's protocol keeps the sections whose heading starts so (its summary, verdicts, Figure 7, experts,
# identification); everything it computes stays in summary_all.json and the per-game CSVs
PAPER_SECTIONS = ("Provenance", "Summary", "Can an adaptive partner", "4. ", "5. ", "6. ")
PAPER_CUTS = {"4. ": "MESH-Bayes versus the baseline"}  # a kept section ends before its line that starts so
PAPER_TABLELESS = ("4. ", "5. ", "6. ")  # the paper's protocol keeps these sections' sentences, not their tables
# both protocols leave out the sub-sections whose heading starts so (the per-pair tables beside MESH's: the
# summary tables of every comparison stay; both action rules' table, whose counts the summary gives; the
# in-sample identification) and the tables after a line that
# starts with one of CAPTIONS; the held-out protocol's section 4 is cut as the paper's
DROPS = ("MESH-Bayes versus", "MESH-adapt versus", "baseline versus", "gt-adapt versus", "gt-mesh versus",
         "gt-mesh-bayes versus", "Both action rules", "In-sample: the agent's own human models")
CAPTIONS = ("MESH-complement versus MESH:", "Share of steps on which each policy chose")
HEADLINE = ("<!-- headline: written by mesh reproduce from docs/figures/results/summary_*.json; do not edit -->",
            "<!-- headline: end -->")


def markers(protocol: str) -> tuple[str, str]:
    """The lines that open and close ``protocol``'s section of the report."""
    return (f"<!-- mesh reproduce --protocol {protocol}: begin (generated; do not edit) -->",
            f"<!-- mesh reproduce --protocol {protocol}: end -->")


def _demote(lines: list[str]) -> list[str]:
    return [f"#{x}" if x.startswith("#") else x for x in lines]


def sections(lines: list[str], head: str = "## ") -> list[list[str]]:
    """``lines`` cut before every ``head`` heading (the first part: what comes before the first one)."""
    out: list[list[str]] = [[]]
    for x in lines:
        if x.startswith(head):
            out.append([])
        out[-1].append(x)
    return out


def _cut(part: list[str], protocol: str) -> list[str]:
    for head, stop in PAPER_CUTS.items():
        if part[0][3:].startswith(head):
            ends = [i for i, x in enumerate(part) if x.startswith(stop)]
            note = (f"(This section's other numbers: `docs/figures/results/summary_{protocol}.json`; "
                    "`mesh reproduce --out FILE` writes every table.)")
            return part[:ends[0]] + [note, ""] if ends else part
    return part


def _tableless(part: list[str]) -> list[str]:
    """``part`` without its tables (the blank lines around each left as one)."""
    out: list[str] = []
    for x in part:
        if x.startswith("|") or (x == "" and out and out[-1] == ""):
            continue
        out.append(x)
    return out


def _level(line: str) -> int:
    return len(line) - len(line.lstrip("#")) if line.startswith("#") and line.lstrip("#").startswith(" ") else 0


def _drop(part: list[str]) -> list[str]:
    """``part`` without its sub-sections (``### `` and deeper) whose heading starts with one of :data:`DROPS`,
    and without each line that starts with one of :data:`CAPTIONS` and the table after it."""
    out: list[str] = []
    skip, table = 0, ""
    for x in part:
        lev = _level(x)
        if skip and (not lev or lev > skip):
            continue
        skip = lev if lev >= 3 and x[lev + 1:].startswith(DROPS) else 0
        if skip:
            continue
        if x.startswith(CAPTIONS):
            table = "caption"
            continue
        if table and (x.startswith("|") or (x == "" and table == "caption")):
            table = "rows" if x.startswith("|") else table
            continue
        if table == "rows" and x == "":
            table = ""
            continue
        table = ""
        out.append(x)
    return out


def protocol_section(protocol: str, lines: list[str]) -> list[str]:
    """A protocol's report (its ``# `` title, then ``## `` sections) as its section of the one report:
    every heading one level down, the paper's protocol kept to :data:`PAPER_SECTIONS`, both without the
    sub-sections :data:`DROPS` names and the tables :data:`CAPTIONS` name, cut as :data:`PAPER_CUTS` says."""
    parts = sections(lines)
    stamp = [x for x in parts[-1] if x.startswith("_Generated by")]
    if protocol == "all":
        parts = parts[:1] + [p for p in parts[1:] if p[0][3:].startswith(PAPER_SECTIONS)]
        parts = parts[:1] + [_tableless(p) if p[0][3:].startswith(PAPER_TABLELESS) else p for p in parts[1:]]
    parts = parts[:1] + [_cut(_drop(p), protocol) for p in parts[1:]]
    body = [x for p in parts for x in p]
    while body and body[-1] == "":
        body.pop()
    if stamp and stamp[-1] not in body:
        body += ["", stamp[-1]]
    if body and body[0].startswith(TITLE):  # "# MESH results — held-out protocol: ..." -> "# Held-out protocol: ..."
        rest = body[0][len(TITLE):]
        body[0] = f"# {rest[:1].upper()}{rest[1:]}"
    begin, end = markers(protocol)
    return [begin, *_demote(body), "", end]


def merge(text: str, protocol: str, section: list[str]) -> str:
    """The report ``text`` (empty for none) with ``protocol``'s section replaced by ``section``, the
    other protocol's kept, in the order of :data:`ORDER`."""
    kept = {}
    for p in ORDER:
        begin, end = markers(p)
        if begin in text and end in text:
            kept[p] = text[text.index(begin):text.index(end) + len(end)].split("\n")
    kept[protocol] = section
    lines = list(INTRO)
    for p in ORDER:
        if p in kept:
            lines += [*kept[p], ""]
    return "\n".join(lines)


def write_section(report: Path, protocol: str, lines: list[str]) -> None:
    """Write ``protocol``'s report ``lines`` into its section of ``report``."""
    old = report.read_text(encoding="utf-8") if report.exists() else ""
    atomic_write_text(report, merge(old, protocol, protocol_section(protocol, lines)))


def replace_parts(report: Path, protocol: str, lines: list[str]) -> None:
    """Replace, in ``protocol``'s section of ``report``, each part whose heading is one of the ``## ``
    headings of ``lines`` (a protocol report's sections) by that section of ``lines``, one level down;
    every other part is kept as it is."""
    text = report.read_text(encoding="utf-8")
    begin, end = markers(protocol)
    if begin not in text or end not in text:
        raise ValueError(f"{report} has no section for protocol {protocol}.")
    block = text[text.index(begin):text.index(end)].split("\n")
    new = {p[0]: p for p in sections(_demote(lines), "### ")[1:]}
    body = [x for p in sections(block, "### ") for x in (new.get(p[0], p) if p else p)]
    atomic_write_text(report, text[:text.index(begin)] + "\n".join(body) + text[text.index(end):])


def _num(x: float, signed: bool = True) -> str:
    text = f"{x:+.2f}" if signed else f"{x:.2f}"
    return text.replace("-0.00", "0.00").replace("+0.00", "0.00")


def _counts(rows: list[dict]) -> str:
    v = [r["verdict"] for r in rows]
    return f"{v.count('wins')} / {v.count('ties')} / {v.count('loses')} ({_num(np.mean([r['diff'] for r in rows]))})"


def _people(summary: dict, who: str) -> tuple[str, str]:
    rows = {(r["agent"], r["against"]): r for r in summary["population"]["summary"] if r["rule"] == summary["action_rule"]}
    out = []
    for against in ("baseline", "baseline+1M"):
        r = rows[(who, against)]
        out.append(f"{r['wins']} / {r['ties']} / {r['loses']} ({_num(r['mean_diff'])})")
    return out[0], out[1]


def _kappa(summary: dict, who: str) -> str:
    unseen = summary["identification"]["unseen"]
    return _num(float(np.nanmean([unseen[lay][who]["kappa"]["30s"] for lay in unseen])), signed=False)


GAIN_LITTLE = 0.5  # soups per game: a mean gain over the non-adaptive generalist below this is "little"


def headline_lines(train: dict, paper: dict | None = None) -> list[str]:
    """The README's headline table, from the summaries of ``mesh reproduce --protocol train`` and ``all``."""
    rule = train["action_rule"]
    lines = [HEADLINE[0],
             "| MESH with … | names the partner's strategy (Cohen's κ at 30 s, mean over layouts) | soups per game "
             "against the PPO_BC baseline: cells ahead / level / behind (mean difference) | against the "
             "equal-compute control `baseline+1M` | against `gt_generalist` (trained with the same partners, never adapts) |",
             "|---|---|---|---|---|"]
    people = [("unseen people (held-out protocol), MESH as the paper writes it", train, "mesh")]
    if paper:
        people.append(("the test-split people, the paper's protocol (in-sample)", paper, "mesh"))
    people.append(("unseen people, `mesh-adapt` (docs/moe.md)", train, "mesh-adapt"))
    for label, summary, who in people:
        base, ctl = _people(summary, who)
        lines.append(f"| {label} | {_kappa(summary, who)} | {base} | {ctl} | — |")
    results = (train.get("ground_truth") or {}).get("results") or []
    gains = {}
    for who in ("gt-mesh", "gt-adapt") if results else ():
        comp = {k: [r for res in results for r in res["comparisons"][f"{who} vs {k}"]]
                for k in ("baseline", "baseline+1M", "gt_generalist")}
        gains[who] = float(np.mean([r["diff"] for r in comp["gt_generalist"]]))
        kap = float(np.mean([res["identification"][who]["kappa"]["30s"] for res in results]))
        lines.append(f"| partners of known strategy ({len(results)} layouts, docs/ground-truth.md), `{who}` | "
                     f"{_num(kap, signed=False)} | {_counts(comp['baseline'])} | {_counts(comp['baseline+1M'])} | "
                     f"{_counts(comp['gt_generalist'])} |")
    lines += ["", f"Cells are (layout, seat) pairs; ahead or behind: the paired 95% interval of the difference "
              f"excludes 0 (`{rule}` for every learned agent)."]
    if gains:
        oracle = float(np.mean([r["diff"] for res in results for r in res["oracle_gain"]]))
        little = max(gains["gt-adapt"], oracle) < GAIN_LITTLE
        lines[-1] += (f" With partners of known strategy `gt-adapt` names the strategy and gains "
                      f"{_num(gains['gt-adapt'])} soups per game over the generalist trained with the same partners "
                      f"(the matched response itself {_num(oracle)}): "
                      + ("recognition works, but adapting gains little, because the generalist already reads its "
                         "partner's role off the state (docs/ground-truth.md, \"Why the oracle gain stays below +1\")." if little else
                         "recognition works and adapting pays."))
    return [*lines, HEADLINE[1]]


def committed_headline(figures: Path) -> list[str]:
    """The headline made from the summaries in ``figures`` (``summary_train.json``, ``summary_all.json``)."""
    train = json.loads((figures / "summary_train.json").read_text())
    paper = figures / "summary_all.json"
    return headline_lines(train, json.loads(paper.read_text()) if paper.exists() else None)


def write_headline(readme: Path, lines: list[str]) -> bool:
    """Replace the headline block of ``readme`` by ``lines``; False where it has no block."""
    text = readme.read_text(encoding="utf-8") if readme.exists() else ""
    if HEADLINE[0] not in text or HEADLINE[1] not in text:
        return False
    head, rest = text.split(HEADLINE[0], 1)
    tail = rest.split(HEADLINE[1], 1)[1]
    atomic_write_text(readme, head + "\n".join(lines) + tail)
    return True
