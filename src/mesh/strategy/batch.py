"""Many layouts at once: where the event tables come from, fitting them (optionally in parallel),
and writing each layout's JSON and heat map."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from mesh.data.subtasks import load_subtask_table
from mesh.strategy.alphabet import Alphabet
from mesh.strategy.artefacts import check_protocol, result_path, write_result
from mesh.strategy.errors import StrategyError
from mesh.strategy.heatmap import plot_silhouette
from mesh.strategy.pipeline import Settings, recognise_layout
from mesh.strategy.userdata import alphabet_for, read_events, select_protocol

STUDY_LAYOUTS = ("cramped_room", "asymmetric_advantages", "coordination_ring", "forced_coordination", "counter_circuit")


@dataclass
class Source:
    """One layout's event table and the alphabet to encode it with."""

    layout: str
    table: pd.DataFrame
    alphabet: Alphabet
    holdout: pd.DataFrame | None = None


def trial_sources(protocol: str, layouts: list[str] | None) -> list[Source]:
    """The 2019 trials' subtask tables (``mesh.data.subtasks``), one per layout, paper alphabet.

    Under protocol ``train`` the test split comes along as each source's ``holdout``.
    """
    check_protocol(protocol)
    for name in layouts or []:
        if name not in STUDY_LAYOUTS:
            raise StrategyError(f"Unknown layout {name!r}: choose one of {', '.join(STUDY_LAYOUTS)}.")
    wanted = list(layouts or STUDY_LAYOUTS)
    table = load_subtask_table(protocol="all", layouts=wanted)
    out = []
    for name in wanted:
        part = table[table["layout"] == name]
        fit_part = part if protocol == "all" else part[part["split"] == "train"]
        if fit_part.empty:
            raise StrategyError(f"The 2019 subtask table has no {protocol} teams for layout {name!r}.")
        holdout = None if protocol == "all" else part[part["split"] != "train"]
        out.append(Source(name, fit_part, Alphabet(), holdout))
    return out


def file_sources(path: Path, protocol: str, layouts: list[str] | None, players=None, subtasks=None) -> list[Source]:
    """Your own event file: one source per ``layout`` value, or the whole file as one dataset.

    Without a ``layout`` column the dataset is named by the single ``--layout`` given, else by the
    file's stem.
    """
    check_protocol(protocol)
    events = read_events(path)
    df = select_protocol(events, protocol, source=str(path))
    rest = None if protocol == "all" else events[events["split"].astype(str) != "train"]
    alphabet = alphabet_for(df, players, subtasks)
    if "layout" not in df.columns:
        if layouts and len(layouts) > 1:
            raise StrategyError(f"{path} has no 'layout' column, so it is one dataset; give at most one --layout.")
        name = layouts[0] if layouts else Path(path).stem
        return [Source(name, df, alphabet, rest)]
    present = list(pd.unique(df["layout"].astype(str)))
    wanted = layouts or present
    missing = [w for w in wanted if w not in present]
    if missing:
        raise StrategyError(f"{path} has no rows for layout {missing[0]!r}; its layouts are {', '.join(present)}.")
    return [
        Source(w, df[df["layout"].astype(str) == w], alphabet,
               None if rest is None else rest[rest["layout"].astype(str) == w])
        for w in wanted
    ]


def _fit_one(source: Source, protocol: str, settings: Settings) -> dict:
    return recognise_layout(source.table, source.layout, protocol, source.alphabet, settings, holdout=source.holdout)


def fit_sources(
    sources: list[Source],
    protocol: str,
    settings: Settings,
    jobs: int = 1,
    done: Callable[[str], None] | None = None,
) -> dict[str, dict]:
    """Fit every source; ``jobs`` > 1 runs layouts in that many processes. Keeps input order."""
    note = done or (lambda _name: None)
    results: dict[str, dict] = {}
    if jobs <= 1 or len(sources) <= 1:
        for src in sources:
            results[src.layout] = _fit_one(src, protocol, settings)
            note(src.layout)
    else:
        biggest_first = sorted(sources, key=lambda src: -len(src.table))  # shortest makespan
        with ProcessPoolExecutor(max_workers=min(jobs, len(sources))) as pool:
            futures = {pool.submit(_fit_one, src, protocol, settings): src.layout for src in biggest_first}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                note(futures[fut])
    return {src.layout: results[src.layout] for src in sources}


def write_outputs(result: dict, out: Path) -> dict[str, str]:
    """Write ``<out>/<protocol>/<layout>.json`` and ``..._silhouette.png``; returns their paths."""
    json_path = write_result(out, result)
    png = result_path(out, result["layout"], result["protocol"]).with_name(f"{result['layout']}_silhouette.png")
    plot_silhouette(result, png)
    return {"json": str(json_path), "heatmap": str(png)}
