"""Counterbalancing and the per-participant plan of stages.

A participant's *slot* (0, 1, ...) fixes their condition. Slots come in blocks; one block crosses

* the layout order: a row of a balanced Latin square (Williams design) over the configured layouts
  (n rows, 2n for an odd number n of layouts), so every layout is equally often at every serial
  position and first-order carry-over is balanced;
* the agent order: a cyclic rotation ``v`` of the agents; in the layout at serial position ``p`` the
  agents play in the order ``agents[(v + p + k) % K]``, k = 0..K-1, so within a block every agent is
  equally often first in every layout and equally often at every round index, and one participant's
  orders alternate between layouts;
* the labels: a cyclic rotation ``w``; agent ``j`` is shown as ``labels[(j + w) % K]``;
* optionally the AI chef's position (``counterbalance_agent_index``): chef 0 or chef 1. On a
  hidden-order kitchen the orders fix the seats instead (:meth:`StudyConfig.agent_seat`: the
  participant sees the orders, the agent cooks), and on a handover kitchen the agent is always chef 0
  (:data:`mesh.layout_names.FIXED_AGENT_SEATS`), whatever the position.

Over every complete block each cell of each of those factors is equally frequent
(:func:`balance_counts`, :func:`is_balanced`). The server hands out the lowest free slot and takes
a slot back when its participant abandons (see :meth:`mesh.study.db.Store.create_participant`), so
the completed participants fill whole blocks despite drop-outs.
"""

from __future__ import annotations

from collections import Counter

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


def agent_positions(cfg: StudyConfig) -> list[int]:
    """The AI chef positions crossed in a block: both when counterbalanced, else the configured one."""
    return [0, 1] if cfg.counterbalance_agent_index else [cfg.agent_index]


def seat_positions(cfg: StudyConfig) -> list[int]:
    """The chefs agents play over the study's layouts and positions (the cells of ``agent_index``)."""
    return sorted({cfg.agent_seat(lay, p) for lay in cfg.layouts for p in agent_positions(cfg)})


def block_size(cfg: StudyConfig) -> int:
    """Participants per complete block: Latin-square rows x agent orders x label orders x chef positions."""
    k = len(cfg.agents)
    return len(balanced_latin_square(len(cfg.layouts))) * k * k * len(agent_positions(cfg))


def condition_for(cfg: StudyConfig, slot: int) -> dict:
    """The factors of counterbalancing slot ``slot``: block, Latin-square row, rotations, chef position.

    The agent rotation varies fastest, so any two consecutive slots already balance agent order.
    """
    if slot < 0:
        raise ValueError("a slot is a non-negative integer")
    k = len(cfg.agents)
    rows = len(balanced_latin_square(len(cfg.layouts)))
    positions = agent_positions(cfg)
    c = slot % block_size(cfg)
    agent_rotation, c = c % k, c // k
    latin_row, c = c % rows, c // rows
    label_rotation, c = c % k, c // k
    return {"slot": slot, "block": slot // block_size(cfg), "latin_row": latin_row,
            "agent_rotation": agent_rotation, "label_rotation": label_rotation,
            "agent_index": positions[c % len(positions)]}


def labels_for(cfg: StudyConfig, condition: dict) -> dict[str, str]:
    """Agent name -> the label participants of this condition see."""
    k = len(cfg.agents)
    return {a: cfg.labels[(j + condition["label_rotation"]) % k] for j, a in enumerate(cfg.agents)}


def plan_for(cfg: StudyConfig, slot: int) -> list[dict]:
    """The stages of the participant in counterbalancing slot ``slot``, in order."""
    cond = condition_for(cfg, slot)
    row = balanced_latin_square(len(cfg.layouts))[cond["latin_row"]]
    order = [cfg.layouts[i] for i in row]
    label = labels_for(cfg, cond)
    k = len(cfg.agents)
    ai = cond["agent_index"]
    stages: list[dict] = [{"kind": "consent"}]
    if cfg.demographics:
        stages.append({"kind": "demographics"})
    stages.append({"kind": "instructions"})
    if cfg.device_check:
        stages.append({"kind": "check"})
    if cfg.tutorial:
        stages.append({"kind": "tutorial", "layout": cfg.tutorial_layout, "agent": cfg.tutorial_agent,
                       "agent_index": cfg.agent_seat(cfg.tutorial_layout, ai)})
    pairs = pair_stages(cfg, slot) if cfg.has_pair_rounds else []
    if cfg.pair_block == "first":
        stages += pairs
    round_index = 0
    for pos, layout in enumerate(order if cfg.has_agent_rounds else []):
        agents = [cfg.agents[(cond["agent_rotation"] + pos + j) % k] for j in range(k)]
        for agent in agents:
            common = {"layout": layout, "agent": agent, "label": label[agent], "round_index": round_index,
                      "layout_position": pos}
            stages.append({"kind": "round", **common, "agent_index": cfg.agent_seat(layout, ai)})
            stages.append({"kind": "likert", **common})
            round_index += 1
        if len(agents) > 1:
            stages.append({"kind": "preference", "layout": layout, "layout_position": pos,
                           "options": [{"agent": a, "label": label[a]} for a in agents]})
    if cfg.pair_block == "last":
        stages += pairs
    stages.append({"kind": "done"})
    return stages


def pair_stages(cfg: StudyConfig, slot: int) -> list[dict]:
    """The human-human rounds of slot ``slot``: one ``pair`` stage per pair layout, in the order of a
    Williams-square row. The layout a pair actually plays is chosen at pairing, in the order of the
    partner who waited first (:func:`mesh.study.lobby.pair_layout`)."""
    rows = balanced_latin_square(len(cfg.pair_layout_list))
    row = rows[slot % len(rows)]
    return [{"kind": "pair", "layout": cfg.pair_layout_list[i], "pair_index": k, "layout_position": k}
            for k, i in enumerate(row)]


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


def rounds_of(plan: list[dict]) -> list[dict]:
    """The main rounds of a plan: layout, agent, label, round_index, layout_position, agent_index."""
    return [{k: s[k] for k in ("layout", "agent", "label", "round_index", "layout_position", "agent_index")}
            for s in plan if s["kind"] == "round"]


CELL_FAMILIES = ("first_in_layout", "round_agent", "layout_position", "label_agent", "agent_index")


def balance_counts(cfg: StudyConfig, plans: list[list[dict]]) -> dict[str, dict[str, int]]:
    """How often each cell of each counterbalanced factor occurs over ``plans`` (every cell listed).

    ``first_in_layout`` (layout, agent first there), ``round_agent`` (round index, agent),
    ``layout_position`` (layout, serial position), ``label_agent`` (label, agent), ``agent_index``
    (AI chef position, agent); keys are ``"a|b"``.
    """
    return cell_counts(cfg.layouts, cfg.agents, cfg.labels, seat_positions(cfg),
                       [rounds_of(plan) for plan in plans])


def cell_counts(layouts, agents, labels, positions, rounds_by_participant) -> dict[str, dict[str, int]]:
    """:func:`balance_counts` from each participant's rounds (dicts with ``layout``, ``agent``,
    ``label``, ``round_index``, ``layout_position``, ``agent_index``, in the order played), over
    the cells these layouts, agents, labels and AI chef positions span."""
    n_rounds = len(layouts) * len(agents)
    cells: dict[str, Counter] = {
        "first_in_layout": Counter({f"{lay}|{a}": 0 for lay in layouts for a in agents}),
        "round_agent": Counter({f"{r}|{a}": 0 for r in range(n_rounds) for a in agents}),
        "layout_position": Counter({f"{lay}|{p}": 0 for lay in layouts for p in range(len(layouts))}),
        "label_agent": Counter({f"{lab}|{a}": 0 for lab in labels for a in agents}),
        "agent_index": Counter({f"{i}|{a}": 0 for i in positions for a in agents}),
    }
    for played in rounds_by_participant:
        seen: set[str] = set()
        for r in played:
            if r["layout"] not in seen:
                seen.add(r["layout"])
                cells["first_in_layout"][f"{r['layout']}|{r['agent']}"] += 1
                cells["layout_position"][f"{r['layout']}|{r['layout_position']}"] += 1
            cells["round_agent"][f"{r['round_index']}|{r['agent']}"] += 1
            cells["label_agent"][f"{r['label']}|{r['agent']}"] += 1
            cells["agent_index"][f"{r['agent_index']}|{r['agent']}"] += 1
    return {k: dict(v) for k, v in cells.items()}


def is_balanced(counts: dict[str, dict[str, int]]) -> dict[str, bool]:
    """For each family of cells: are all its cells equally frequent?"""
    return {k: len(set(v.values())) <= 1 for k, v in counts.items()}


def balanced_sizes(cfg: StudyConfig) -> list[int]:
    """The participant counts in 1..block size whose slots 0..N-1 balance every cell family.

    Adding a complete block keeps every family balanced, so N is balanced exactly when N modulo the
    block size is 0 or in this list."""
    crossing = (cfg.layouts, cfg.agents, cfg.labels, seat_positions(cfg))
    total = cell_counts(*crossing, [])
    out = []
    for n in range(block_size(cfg)):
        for fam, cells in cell_counts(*crossing, [rounds_of(plan_for(cfg, n))]).items():
            for key, k in cells.items():
                total[fam][key] += k
        if all(is_balanced(total).values()):
            out.append(n + 1)
    return out


def nearest_balanced(cfg: StudyConfig, participants: int) -> tuple[int | None, int]:
    """The largest balanced participant count below ``participants`` (None if none) and the smallest
    above it; ``participants`` itself when it is balanced (then both are it)."""
    size = block_size(cfg)
    good = set(balanced_sizes(cfg)) | {size}
    rem, base = participants % size, participants - participants % size
    if rem == 0 or rem in good:
        return participants, participants
    below = max((base + g for g in good if g < rem), default=base if base > 0 else None)
    above = min(base + g for g in good if g > rem)
    return below, above


def plan_report(cfg: StudyConfig, participants: int) -> dict:
    """``mesh study plan``: every participant's rounds for slots 0..N-1 and the balance of every cell."""
    plans = [plan_for(cfg, n) for n in range(participants)]
    counts = balance_counts(cfg, plans)
    below, above = nearest_balanced(cfg, participants)
    return {"participants": participants, "block_size": block_size(cfg),
            "complete_blocks": participants // block_size(cfg), "balanced": is_balanced(counts),
            "nearest_balanced": {"below": below, "above": above}, "counts": counts,
            "plans": [{"number": n, "condition": condition_for(cfg, n), "condition_order": condition_order(p),
                       "rounds": rounds_of(p)} for n, p in enumerate(plans)]}
