"""Counterbalancing and the per-participant plan of stages.

Layout order: a balanced Latin square (Williams design) over the configured layouts, one row per
participant number (cycling; for an odd number of layouts the reversed rows follow, so first-order
carry-over is balanced over 2n participants). Agent order within a layout: the permutations of the
agents, rotating with ``participant number + layout's position in the config``, so that each layout
sees each agent order equally often and one participant's orders alternate between layouts.
"""

from __future__ import annotations

from itertools import permutations

from mesh.study.config import StudyConfig


def balanced_latin_square(n: int) -> list[list[int]]:
    """Rows of a Williams design on ``n`` treatments (2n rows when n is odd, else n)."""
    first = [0]
    lo, hi = 1, n - 1
    for k in range(1, n):
        if k % 2:
            first.append(lo)
            lo += 1
        else:
            first.append(hi)
            hi -= 1
    rows = [[(x + r) % n for x in first] for r in range(n)]
    if n % 2:
        rows += [row[::-1] for row in rows]
    return rows


def plan_for(cfg: StudyConfig, number: int) -> list[dict]:
    """The stages participant ``number`` (0, 1, ...) goes through, in order."""
    rows = balanced_latin_square(len(cfg.layouts))
    order = [cfg.layouts[i] for i in rows[number % len(rows)]]
    perms = list(permutations(cfg.agents))
    stages: list[dict] = [{"kind": "consent"}, {"kind": "instructions"}]
    if cfg.tutorial:
        stages.append({"kind": "tutorial", "layout": cfg.tutorial_layout, "agent": cfg.tutorial_agent})
    round_index = 0
    for pos, layout in enumerate(order):
        agents = perms[(number + cfg.layouts.index(layout)) % len(perms)]
        for agent in agents:
            stages.append({"kind": "round", "layout": layout, "agent": agent, "label": cfg.label_of(agent),
                           "round_index": round_index, "layout_position": pos})
            stages.append({"kind": "likert", "layout": layout, "agent": agent, "label": cfg.label_of(agent),
                           "round_index": round_index})
            round_index += 1
        if len(agents) > 1:
            stages.append({"kind": "preference", "layout": layout,
                           "options": [{"agent": a, "label": cfg.label_of(a)} for a in agents]})
    stages.append({"kind": "done"})
    return stages


def condition_order(plan: list[dict]) -> str:
    """A readable summary: ``layout:agentA>agentB|layout2:...`` in the order played."""
    parts: list[str] = []
    current: str | None = None
    for st in plan:
        if st["kind"] != "round":
            continue
        if st["layout"] != current:
            parts.append(f"{st['layout']}:{st['agent']}")
            current = st["layout"]
        else:
            parts[-1] += f">{st['agent']}"
    return "|".join(parts)
