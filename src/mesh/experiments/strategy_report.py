"""Print Markdown summaries of saved strategy results and of the synthetic recovery check (docs/strategies.md).

``mesh run strategy-report [--results DIR] [--synthetic] [--describe]`` prints them;
``--describe-out docs/figures/strategies`` writes the results tables there as ``results.md`` (and, with
``--describe``, each result's descriptions, one file each: what ``mesh strategies show`` prints).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sklearn.metrics import adjusted_rand_score

from mesh.paths import atomic_write_text
from mesh.strategy.alphabet import Alphabet
from mesh.strategy.artefacts import PROTOCOLS, committed_results_dir, load_result
from mesh.strategy.batch import STUDY_LAYOUTS
from mesh.strategy.describe import format_descriptions
from mesh.strategy.recogniser import StrategyRecogniser
from mesh.strategy.representations import REPRESENTATIONS
from mesh.strategy.sequences import TeamSequences
from mesh.strategy.synthetic import generating_family, sample_teams


def _cell(rep: dict) -> str:
    return f"N={rep['n_hidden']} K={rep['k']} s={rep['silhouette']:.2f} {rep['sizes']} (ARI {rep['ari_vs_chosen']:.2f})"


def results_table(root: Path, protocol: str, layouts: Sequence[str] = STUDY_LAYOUTS) -> str:
    """One row per layout: chosen N, K, silhouette, sizes, stability; the other representations."""
    lines = [
        "| layout | teams | trim | N | K | silhouette | sizes | stability ARI (mean / min) | onehot | occupancy |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for layout in layouts:
        r = load_result(layout, protocol, root)
        st = r["stability"] or {}
        reps = r["representations"]
        lines.append(
            f"| {layout} | {r['n_teams']} | {r['trim_length']} | {r['n_hidden']} | {r['k']} | {r['silhouette']:.3f} "
            f"| {r['sizes']} | {st.get('mean', float('nan')):.2f} / {st.get('min', float('nan')):.2f} "
            f"| {_cell(reps['onehot'])} | {_cell(reps['occupancy'])} |"
        )
    return "\n".join(lines)


def synthetic_table(seeds: Sequence[int] = (0, 1, 2), families: Sequence[str] = ("roles2", "roles", "tempo")) -> str:
    """ARI between recovered and generating groups, per family, seed and representation."""
    reps = list(REPRESENTATIONS)
    lines = ["| family | seed | " + " | ".join(reps) + " |", "|---|---|" + "---|" * len(reps)]
    for fam in families:
        for seed in seeds:
            seqs, truth = sample_teams(generating_family(fam), teams_per_group=6, seed=seed)
            rec = StrategyRecogniser(n_restarts=3, random_state=seed).fit(TeamSequences.from_mapping(seqs, Alphabet()))
            y = [truth[t] for t in rec.teams_]
            cells = []
            for name in reps:
                sel = rec.selections_[name]
                cells.append(f"{adjusted_rand_score(y, sel.labels):.2f} (N={sel.n_hidden}, K={sel.k})")
            lines.append(f"| {fam} | {seed} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def tables(root: Path, layouts: Sequence[str] = STUDY_LAYOUTS) -> str:
    """The results table of every protocol, as ``mesh run strategy-report`` prints them."""
    return "".join(f"### protocol `{protocol}`\n\n{results_table(root, protocol, layouts)}\n\n" for protocol in PROTOCOLS)


def description_files(root: Path, layouts: Sequence[str] = STUDY_LAYOUTS, describe: bool = True) -> dict[str, str]:
    """``results.md`` -> the results tables (docs/strategies.md), and with ``describe``
    ``<protocol>/<layout>.txt`` -> the descriptions `mesh strategies show` prints for that result."""
    files = {f"{protocol}/{layout}.txt": format_descriptions(load_result(layout, protocol, root)) + "\n"
             for protocol in PROTOCOLS for layout in layouts} if describe else {}
    files["results.md"] = ("# Strategy recognition on the 2019 trials\n\n_Written by `mesh run strategy-report "
                           "--describe-out docs/figures/strategies` from the committed results; "
                           "docs/strategies.md says how to read it._\n\n" + tables(root, layouts).rstrip("\n") + "\n")
    return files


@dataclass
class Config:
    """Which results to summarise."""

    results: Path | None = field(default=None, metadata={
        "help": "A folder of strategy results (default: the committed ones)."})
    synthetic: bool = field(default=False, metadata={
        "help": "Print the synthetic recovery table instead (fits HMMs on sequences from known models)."})
    describe: bool = field(default=False, metadata={
        "help": "Also print (or, with --describe-out, write) what sets each strategy apart."})
    describe_out: Path | None = field(default=None, metadata={"output": "dir", "help": (
        "Write the results tables to DIR/results.md (with --describe also each result's descriptions, what "
        "`mesh strategies show` prints, to DIR/<protocol>/<layout>.txt) instead of printing anything "
        "(docs/figures/strategies holds the committed tables).")})


def main(config: Config) -> int:
    """Print the tables (and descriptions) of the results folder."""
    root = config.results or committed_results_dir()
    if config.describe_out is not None:
        for path, text in description_files(root, describe=config.describe).items():
            out = config.describe_out / path
            out.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(out, text)
        return 0
    if config.synthetic:
        print(synthetic_table())
        return 0
    print(tables(root), end="")
    if config.describe:
        for protocol in PROTOCOLS:
            for layout in STUDY_LAYOUTS:
                print(f"```text\n{format_descriptions(load_result(layout, protocol, root))}\n```\n")
    return 0
