"""Refit what is committed and compare (``mesh strategies verify``); label teams of a split with a
fitted recogniser (``mesh strategies assign``).

A committed result records the settings it was fitted with (``result["settings"]``); a refit uses
exactly those on the same 2019 teams. The fit does not depend on the CPU's floating-point path (exact
K-means, BLAS-free silhouettes; see :mod:`mesh.strategy.exact_kmeans`), so the refit must reproduce
what decides exactly: the chosen (N, K), the sizes, the trim length, every team's strategy (in sample
and held out). Scores are compared to a stated tolerance, twice the precision they are saved at
(:data:`SCORE_TOLERANCE`): the silhouette, the grid's silhouettes, the stability ARIs, the HMM
log-likelihoods.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields

import pandas as pd

from mesh.strategy.artefacts import PROTOCOLS, committed_results_dir, load_result
from mesh.strategy.batch import STUDY_LAYOUTS, Source, trial_sources
from mesh.strategy.errors import StrategyError
from mesh.strategy.pipeline import Settings, _versions, recognise_layout
from mesh.strategy.recogniser import StrategyRecogniser
from mesh.strategy.sequences import sequences_from_table

DECIDING = ("n_hidden", "k", "sizes", "assignments", "holdout_assignments", "trim_length")
SCORED = ("silhouette", "grid", "stability")
# Absolute tolerances: silhouettes and ARIs are saved to 6 decimals, log-likelihoods to 4.
SCORE_TOLERANCE = {"silhouette": 2e-6, "log_likelihood": 2e-4}
SPLITS = ("train", "test", "all")


def settings_of(result: dict, stability: bool = True) -> Settings:
    """The :class:`Settings` a saved result was fitted with."""
    saved = result.get("settings") or {}
    names = {f.name for f in fields(Settings)} - {"extra"}
    kw = {k: v for k, v in saved.items() if k in names}
    for key in ("n_hidden_grid", "k_grid", "compare"):
        if kw.get(key) is not None:
            kw[key] = tuple(kw[key])
    if not stability:
        kw["n_stability_seeds"] = 0
    return Settings(**kw)


def _source(layout: str, protocol: str) -> Source:
    if layout not in STUDY_LAYOUTS:
        raise StrategyError(f"Unknown layout {layout!r}: choose one of {', '.join(STUDY_LAYOUTS)}.")
    return trial_sources(protocol, [layout])[0]


def refit(layout: str, protocol: str, stability: bool = True) -> dict:
    """Refit one committed (layout, protocol) result with its own settings."""
    committed = load_result(layout, protocol)
    src = _source(layout, protocol)
    return recognise_layout(src.table, layout, protocol, src.alphabet, settings_of(committed, stability),
                            holdout=src.holdout)


def close(a, b, tol: float) -> bool:
    """``a`` and ``b`` equal, numbers within ``tol`` (nested lists and dicts; ``None`` only to ``None``)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(close(a[k], b[k], tol) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(close(x, y, tol) for x, y in zip(a, b, strict=True))
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool) and not isinstance(b, bool):
        return abs(a - b) <= tol
    return a == b


def differences(committed: dict, fresh: dict, stability: bool = True) -> list[dict]:
    """Fields in which a refit differs from the committed result (empty: identical): the deciding
    fields exactly, the scores within :data:`SCORE_TOLERANCE`."""
    def differs(key: str) -> bool:  # integers (seeds, N, K) within 2e-6 are equal
        a, b = committed.get(key), fresh.get(key)
        return a != b if key in DECIDING else not close(a, b, SCORE_TOLERANCE["silhouette"])

    keys = [k for k in DECIDING + SCORED if stability or k != "stability"]
    out = [{"field": k, "committed": committed.get(k), "refit": fresh.get(k)} for k in keys if differs(k)]
    lls = {n: h.get("log_likelihood") for n, h in (committed.get("hmm") or {}).items()}
    new = {n: h.get("log_likelihood") for n, h in (fresh.get("hmm") or {}).items()}
    if not close(lls, new, SCORE_TOLERANCE["log_likelihood"]):
        out.append({"field": "hmm.log_likelihood", "committed": lls, "refit": new})
    return out


def verify(layouts: list[str] | None = None, protocols: list[str] | None = None, stability: bool = True,
           progress: Callable[[str], None] | None = None) -> dict:
    """Refit every (layout, protocol) pair and compare with the committed results.

    Returns ``{"pairs", "identical", "differences": [{"layout", "protocol", "field", "committed",
    "refit"}, ...], "software", "committed_software"}``.
    """
    note = progress or (lambda _msg: None)
    pairs = [(lay, p) for p in (protocols or PROTOCOLS) for lay in (layouts or STUDY_LAYOUTS)]
    diffs: list[dict] = []
    identical = 0
    committed_sw: dict[str, dict] = {}
    for lay, proto in pairs:
        committed = load_result(lay, proto)
        fresh = refit(lay, proto, stability)
        found = differences(committed, fresh, stability)
        identical += not found
        diffs.extend({"layout": lay, "protocol": proto, **d} for d in found)
        sw = committed.get("software") or {}
        if sw != fresh["software"]:
            committed_sw[f"{proto}/{lay}"] = sw
        note(f"{proto}/{lay}: {'identical' if not found else 'differs in ' + ', '.join(d['field'] for d in found)}")
    return {"pairs": len(pairs), "identical": identical, "differences": diffs, "software": _versions(),
            "committed_software": committed_sw or "same", "results": str(committed_results_dir())}


def fitted_recogniser(layout: str, protocol: str) -> tuple[StrategyRecogniser, Source]:
    """The committed result's recogniser, refitted with its settings (deterministic), and its data."""
    committed = load_result(layout, protocol)
    src = _source(layout, protocol)
    settings = settings_of(committed, stability=False)
    data = sequences_from_table(src.table, src.alphabet, min_length=settings.min_length,
                                on_bad_team=settings.on_bad_team)
    rec = settings.recogniser().fit(data)
    if rec.assignments_ != {str(t): int(s) for t, s in committed["assignments"].items()}:
        raise StrategyError(
            f"Refitting {protocol}/{layout} does not give the committed assignments; run `mesh strategies verify`."
        )
    return rec, src


def assign(layout: str, protocol: str = "train", split: str = "test") -> dict:
    """Each team of ``split`` labelled with the committed strategies of (``layout``, ``protocol``).

    Viterbi under the fitted HMM, the paper's representation, nearest K-means centroid
    (:meth:`StrategyRecogniser.predict`). Under protocol ``train`` the test split was not fitted on,
    so its labels are held out; ``in_sample`` says which teams the recogniser was fitted on.
    """
    if split not in SPLITS:
        raise StrategyError(f"Unknown split {split!r}: use train, test or all.")
    rec, src = fitted_recogniser(layout, protocol)

    table = pd.concat([t for t in (src.table, src.holdout) if t is not None])
    if split != "all":
        table = table[table["split"].astype(str) == split]
    if table.empty:
        raise StrategyError(f"Layout {layout!r} has no {split}-split teams.")
    seqs = sequences_from_table(table, src.alphabet, min_length=1, on_bad_team="skip")
    labels, skipped = {}, dict(seqs.skipped)
    fitted = set(rec.teams_)
    for team, sym in zip(seqs.teams, seqs.symbols, strict=True):
        try:
            labels[str(team)] = int(rec.predict({team: sym})[0])
        except StrategyError as exc:
            skipped[str(team)] = str(exc)
    return {"layout": layout, "protocol": protocol, "split": split, "k": rec.k_, "n_hidden": rec.n_hidden_,
            "teams": labels, "in_sample": sorted(t for t in labels if t in fitted), "skipped": skipped}
