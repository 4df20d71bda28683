"""What each recognised strategy is: its teams, who does which subtask, typical orders, soups.

``specialisation`` of a strategy is the event-weighted mean, over subtasks, of the largest share any
one player has of that subtask: 1.0 means every subtask is always done by the same player (role
specialisation); 1/players means an even split (complete-as-needed). The label uses fixed cut-offs,
≥ 0.85 "role specialisation", ≤ 0.65 "complete-as-needed", else "mixed" — a hint, not a verdict.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence

import numpy as np

from mesh.strategy.alphabet import Alphabet

ROLE_CUTOFF = 0.85
SHARED_CUTOFF = 0.65
OWNER_SHARE = 0.8
N_GRAM = 3
TOP_ORDERS = 5


def _ngrams(seq: np.ndarray, n: int) -> Counter:
    return Counter(tuple(int(v) for v in seq[i : i + n]) for i in range(len(seq) - n + 1))


def _label(spec: float) -> str:
    if spec >= ROLE_CUTOFF:
        return "role specialisation"
    if spec <= SHARED_CUTOFF:
        return "complete-as-needed"
    return "mixed"


def describe_strategies(
    teams: Sequence[str],
    symbols: Sequence[np.ndarray],
    labels: Sequence[int],
    alphabet: Alphabet,
    soups: Mapping[str, float] | None = None,
    paths: Sequence[np.ndarray] | None = None,
    n_hidden: int | None = None,
) -> list[dict]:
    """One JSON-ready description per strategy (index = strategy)."""
    labels = np.asarray(labels)
    n_sub, n_play = len(alphabet.subtasks), len(alphabet.players)
    names = alphabet.symbols
    rates_all = [_ngrams(s, N_GRAM) for s in symbols]
    out = []
    for k in range(int(labels.max()) + 1):
        idx = np.flatnonzero(labels == k)
        counts = np.zeros((n_play, n_sub))
        for i in idx:
            sym_counts = np.bincount(symbols[i], minlength=alphabet.size).reshape(n_play, n_sub)
            counts += sym_counts
        per_sub = counts.sum(axis=0)
        shares = np.divide(counts, per_sub, out=np.zeros_like(counts), where=per_sub > 0)
        spec = float(np.sum(shares.max(axis=0) * per_sub) / max(per_sub.sum(), 1))
        share_json = {
            sub: {str(p): round(float(shares[j, s]), 3) for j, p in enumerate(alphabet.players)}
            for s, sub in enumerate(alphabet.subtasks) if per_sub[s] > 0
        }
        owners = {
            str(p): [sub for s, sub in enumerate(alphabet.subtasks) if per_sub[s] > 0 and shares[j, s] >= OWNER_SHARE]
            for j, p in enumerate(alphabet.players)
        }
        inside, outside = Counter(), Counter()
        n_in = sum(max(len(symbols[i]) - N_GRAM + 1, 0) for i in idx)
        n_out = sum(max(len(symbols[i]) - N_GRAM + 1, 0) for i in range(len(teams)) if labels[i] != k)
        for i in range(len(teams)):
            (inside if labels[i] == k else outside).update(rates_all[i])
        typical = [
            {"order": " → ".join(names[v] for v in gram), "per_100": round(100 * c / max(n_in, 1), 2)}
            for gram, c in inside.most_common(TOP_ORDERS)
        ]
        lift = {g: c / max(n_in, 1) - outside.get(g, 0) / max(n_out, 1) for g, c in inside.items()}
        distinctive = [
            {"order": " → ".join(names[v] for v in g), "per_100_more_than_others": round(100 * d, 2)}
            for g, d in sorted(lift.items(), key=lambda kv: -kv[1])[:3] if d > 0 and n_out > 0
        ]
        team_soups = [soups[teams[i]] for i in idx if soups and teams[i] in soups]
        desc = {
            "strategy": k,
            "teams": [teams[i] for i in idx],
            "n_teams": int(len(idx)),
            "events_per_team": round(float(np.mean([len(symbols[i]) for i in idx])), 1),
            "soups": _summary(team_soups),
            "specialisation": round(spec, 3),
            "style": _label(spec),
            "player_share": share_json,
            "mostly_by": owners,
            "typical_orders": typical,
            "distinctive_orders": distinctive,
        }
        if paths is not None and n_hidden:
            occ = np.mean([np.bincount(paths[i], minlength=n_hidden) / len(paths[i]) for i in idx], axis=0)
            desc["state_occupancy"] = [round(float(v), 3) for v in occ]
        out.append(desc)
    return out


def _summary(values: Sequence[float]) -> dict | None:
    if not values:
        return None
    arr = np.asarray(values, dtype=float)
    return {"mean": round(float(arr.mean()), 2), "min": float(arr.min()), "max": float(arr.max())}


def format_descriptions(result: Mapping) -> str:
    """Readable text of a saved result's strategies, for ``mesh strategies show``."""
    lines = [
        f"{result['layout']} ({result['protocol']} teams, {result['representation']}): "
        f"N={result['n_hidden']} hidden states, K={result['k']} strategies, "
        f"silhouette {result['silhouette']:.3f}, stability ARI {_fmt(result.get('stability_ari'))}",
    ]
    held = result.get("holdout_assignments")
    if held is not None:
        counts = Counter(held.values())
        lines.append(
            f"  held-out teams placed without refitting: {len(held)} ("
            + ", ".join(f"strategy {k}: {counts[k]}" for k in sorted(counts)) + ")"
            + (f", {len(result['holdout_skipped'])} not placed (too short)" if result.get("holdout_skipped") else "")
        )
    for i, state in enumerate(result.get("hidden_states", [])):
        lines.append(f"  hidden state {i}: " + ", ".join(f"{n} {p:.2f}" for n, p in state))
    for d in result["strategies"]:
        lines.append("")
        soups = d["soups"]
        soup_txt = f"soups mean {soups['mean']} (min {soups['min']:g}, max {soups['max']:g})" if soups else "soups n/a"
        lines.append(
            f"Strategy {d['strategy']}: {d['n_teams']} team{'' if d['n_teams'] == 1 else 's'}, {soup_txt}, "
            f"{d['events_per_team']} events/team, specialisation {d['specialisation']:.2f} ({d['style']})"
        )
        lines.append("  teams: " + ", ".join(d["teams"]))
        for player, subs in d["mostly_by"].items():
            lines.append(f"  chef {player} does ≥{int(OWNER_SHARE * 100)}% of: " + (", ".join(subs) or "nothing"))
        lines.append("  share by chef (chef 0/chef 1): " + "; ".join(
            f"{sub} " + "/".join(f"{v:.2f}" for v in shares.values()) for sub, shares in d["player_share"].items()
        ))
        lines.append("  typical orders: " + "; ".join(f"{o['order']} ({o['per_100']}/100)" for o in d["typical_orders"]))
        if d["distinctive_orders"]:
            lines.append("  sets it apart: " + "; ".join(
                f"{o['order']} (+{o['per_100_more_than_others']}/100)" for o in d["distinctive_orders"]
            ))
        if "state_occupancy" in d:
            lines.append("  time in hidden states: " + ", ".join(f"{v:.2f}" for v in d["state_occupancy"]))
    return "\n".join(lines)


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f}"
