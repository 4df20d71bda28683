"""One layout end to end: event table → recogniser → stability → descriptions → result dict."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import hmmlearn
import numpy as np
import pandas as pd
import sklearn
from sklearn.metrics import adjusted_rand_score

from mesh.strategy.alphabet import Alphabet
from mesh.strategy.clustering import KMEANS_N_INIT
from mesh.strategy.describe import describe_strategies
from mesh.strategy.errors import StrategyError
from mesh.strategy.exact_kmeans import FEATURE_BITS, MAX_TIE_PATHS
from mesh.strategy.hmm import (
    DEFAULT_MAX_ITER,
    DEFAULT_RESTARTS,
    DEFAULT_SCREEN_ITER,
    DEFAULT_TOL_PER_SYMBOL,
    top_emissions,
)
from mesh.strategy.recogniser import PAPER_N_GRID, StrategyRecogniser, stability_seeds
from mesh.strategy.representations import DEFAULT_REPRESENTATION
from mesh.strategy.sequences import DEFAULT_MIN_LENGTH, OnBadTeam, sequences_from_table


@dataclass
class Settings:
    """Everything that fixes a fit; saved with each result."""

    n_hidden_grid: tuple[int, ...] = PAPER_N_GRID
    k_grid: tuple[int, ...] | None = None
    representation: str = DEFAULT_REPRESENTATION
    compare: tuple[str, ...] = ("state_index", "onehot", "occupancy")
    n_restarts: int = DEFAULT_RESTARTS
    max_iter: int = DEFAULT_MAX_ITER
    tol_per_symbol: float = DEFAULT_TOL_PER_SYMBOL
    screen_iter: int | None = DEFAULT_SCREEN_ITER
    random_state: int = 0
    n_stability_seeds: int = 10
    min_length: int = DEFAULT_MIN_LENGTH
    on_bad_team: OnBadTeam = "raise"
    extra: dict = field(default_factory=dict)

    def recogniser(self) -> StrategyRecogniser:
        """The configured estimator."""
        return StrategyRecogniser(
            n_hidden_grid=self.n_hidden_grid, k_grid=self.k_grid, representation=self.representation,
            compare=self.compare, n_restarts=self.n_restarts, max_iter=self.max_iter,
            tol_per_symbol=self.tol_per_symbol, screen_iter=self.screen_iter, random_state=self.random_state,
        )


def _versions() -> dict[str, str]:
    return {"hmmlearn": hmmlearn.__version__, "scikit-learn": sklearn.__version__, "numpy": np.__version__}


def recognise_layout(
    table: pd.DataFrame,
    layout: str,
    protocol: str,
    alphabet: Alphabet | None = None,
    settings: Settings | None = None,
    progress: Callable[[str], None] | None = None,
    holdout: pd.DataFrame | None = None,
) -> dict:
    """Fit, check stability and describe the strategies of one layout's teams.

    ``holdout`` (e.g. the test split under protocol ``train``) is not fitted on; each of its teams
    gets the strategy :meth:`StrategyRecogniser.predict` gives it, saved as ``holdout_assignments``
    (a team it cannot place is listed with the reason under ``holdout_skipped``).
    """
    settings = settings or Settings()
    note = progress or (lambda _msg: None)
    data = sequences_from_table(table, alphabet, min_length=settings.min_length, on_bad_team=settings.on_bad_team)
    note(f"{layout}: HMM grid on {len(data)} teams")
    rec = settings.recogniser().fit(data)
    stability = None
    if settings.n_stability_seeds > 0:
        note(f"{layout}: stability over {settings.n_stability_seeds} seeds")
        stability = rec.stability(data, stability_seeds(settings.random_state, settings.n_stability_seeds))
    best = rec.selections_[settings.representation]
    reps = {}
    for name, sel in rec.selections_.items():
        reps[name] = {
            "n_hidden": sel.n_hidden, "k": sel.k, "silhouette": round(sel.silhouette, 6), "sizes": sel.sizes,
            "ari_vs_chosen": round(float(adjusted_rand_score(best.labels, sel.labels)), 6),
            "grid": sel.grid,
            "assignments": {t: int(s) for t, s in zip(rec.teams_, sel.labels, strict=True)},
        }
    fit = rec.fits_[rec.n_hidden_]
    held, held_skipped = _predict_holdout(rec, holdout, data.alphabet)
    return {
        "layout": layout,
        "protocol": protocol,
        "representation": settings.representation,
        "n_hidden": rec.n_hidden_,
        "k": rec.k_,
        "silhouette": round(rec.silhouette_, 6),
        "sizes": best.sizes,
        "stability_ari": None if stability is None else stability["mean"],
        "stability": stability,
        "grid": rec.grid_,
        "assignments": rec.assignments_,
        "n_teams": len(rec.teams_),
        "holdout_assignments": held,
        "holdout_skipped": held_skipped,
        "skipped": data.skipped,
        "trim_length": rec.trim_length_,
        "alphabet": data.alphabet.to_json(),
        "hidden_states": top_emissions(fit.model, data.alphabet.symbols),
        "hmm": {str(n): f.to_json() for n, f in rec.fits_.items()},
        "representations": reps,
        "strategies": describe_strategies(
            rec.teams_, data.symbols, rec.labels_, data.alphabet, data.soups,
            rec.paths_[rec.n_hidden_], rec.n_hidden_,
        ),
        "seeds": {
            "random_state": settings.random_state,
            "hmm_restart_seeds": {str(n): f.restart_seeds for n, f in rec.fits_.items()},
            "kmeans_seed": settings.random_state,
            "stability_seeds": None if stability is None else stability["seeds"],
        },
        "settings": {**{k: v for k, v in asdict(settings).items() if k != "extra"},
                     "kmeans_n_init": KMEANS_N_INIT, "kmeans": "exact", "kmeans_max_tie_paths": MAX_TIE_PATHS,
                     "kmeans_feature_bits": FEATURE_BITS, **settings.extra},
        "software": _versions(),
    }


def _predict_holdout(rec: StrategyRecogniser, holdout: pd.DataFrame | None, alphabet: Alphabet):
    if holdout is None or holdout.empty:
        return None, None

    seqs = sequences_from_table(holdout, alphabet, min_length=1, on_bad_team="skip")
    assigned, skipped = {}, dict(seqs.skipped)
    for team, sym in zip(seqs.teams, seqs.symbols, strict=True):
        try:
            assigned[team] = int(rec.predict({team: sym})[0])
        except StrategyError as exc:
            skipped[team] = str(exc)
    return assigned, skipped


def summary(result: dict) -> dict:
    """The CLI's per-layout JSON: the contract keys plus where the files went."""
    keys = ("n_hidden", "k", "silhouette", "sizes", "stability_ari", "grid")
    out = {k: result[k] for k in keys}
    out["representation"] = result["representation"]
    out["n_teams"] = result["n_teams"]
    out["skipped"] = result["skipped"]
    out["representations"] = {
        name: {k: rep[k] for k in ("n_hidden", "k", "silhouette", "sizes", "ari_vs_chosen")}
        for name, rep in result["representations"].items()
    }
    return out
