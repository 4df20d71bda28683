"""Pins the semantics of the 96-feature and lossless encodings (``mesh.env.features``).

A slow, independent pure-Python reference (its own BFS over (cell, facing) poses, reading state
dicts) is compared exactly with ``featurize``/``lossless`` on thousands of states from random play
and from random synthetic states, on all shipped layouts and a custom one, under both rule sets;
plus hand-checked values on hand-made states. See docs/observations.md for the definitions.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from mesh.env import Engine, GameState, feature_names, featurize, load_layout, lossless, state_to_dict
from mesh.env.features import LOSSLESS_CHANNELS
from mesh.env.layout import STUDY_LAYOUTS, parse_layout

DIRS = ((0, -1), (0, 1), (1, 0), (-1, 0))  # north, south, east, west
UNREACHABLE = 1000
HORIZON = 400
RULES = ("2019", "new")

# A custom kitchen with tomatoes, two pots and a serving window reachable only from a sealed pocket.
CUSTOM = parse_layout("""XXXPXXXXX
O  1  XSX
T 2   X X
XDXPXXXXX""", name="custom_test")
NO_POT = parse_layout("XXXXX\nO1 2S\nXXDXX", name="no_pot_test")


# ---- the reference --------------------------------------------------------------------------------

class RefKitchen:
    """Terrain and path costs of a layout, computed from its grid strings alone."""

    def __init__(self, layout):
        self.rows = list(layout.grid)
        self.h, self.w = len(self.rows), len(self.rows[0])
        self.cook_time = layout.cook_time
        self.floor = {(x, y) for y in range(self.h) for x in range(self.w) if self.rows[y][x] in " 12"}
        self.cells = {ch: [(x, y) for y in range(self.h) for x in range(self.w) if self.rows[y][x] == ch]
                      for ch in "XOTDPS"}
        self._costs: dict[tuple[int, int, int], dict[tuple[int, int], int]] = {}

    def char(self, x: int, y: int) -> str | None:
        return self.rows[y][x] if 0 <= x < self.w and 0 <= y < self.h else None

    def costs(self, x: int, y: int, d: int) -> dict[tuple[int, int], int]:
        """Fewest actions (moves/turns + the interact) from pose (x, y, d) to interact with each tile."""
        key = (x, y, d)
        if key not in self._costs:
            dist = {key: 0}
            queue = deque([key])
            while queue:
                px, py, pd = queue.popleft()
                for a, (dx, dy) in enumerate(DIRS):
                    nx, ny = px + dx, py + dy
                    nxt = (nx, ny, a) if (nx, ny) in self.floor else (px, py, a)
                    if nxt not in dist:
                        dist[nxt] = dist[(px, py, pd)] + 1
                        queue.append(nxt)
            out: dict[tuple[int, int], int] = {}
            for (px, py, pd), k in dist.items():
                tx, ty = px + DIRS[pd][0], py + DIRS[pd][1]
                if self.char(tx, ty) is not None and k + 1 < out.get((tx, ty), 1 << 30):
                    out[(tx, ty)] = k + 1
            self._costs[key] = out
        return self._costs[key]

    def cost(self, pose: tuple[int, int, int], target: tuple[int, int]) -> int:
        c = self.costs(*pose).get(target)
        if c is None:
            return UNREACHABLE + abs(target[0] - pose[0]) + abs(target[1] - pose[1])
        return c

    def ranked(self, pose, targets) -> list[tuple[int, int]]:
        """Targets by (cost, cell index)."""
        return sorted(targets, key=lambda t: (self.cost(pose, t), t[1] * self.w + t[0]))


def _soup_counts(obj: dict) -> tuple[int, int, int]:
    names = [i["name"] for i in obj["_ingredients"]]
    return names.count("onion"), names.count("tomato"), int(obj["cooking_tick"])


def ref_player(k: RefKitchen, d: dict, i: int, rules: str) -> list[float]:
    """One chef's 46 features from a state dict."""
    pl = d["players"][i]
    x, y = pl["position"]
    ori = DIRS.index(tuple(pl["orientation"]))
    pose = (x, y, ori)
    held = pl["held_object"]["name"] if pl["held_object"] else None
    on_counter = {tuple(o["position"]): o for o in d["objects"] if k.char(*o["position"]) == "X"}
    in_pot = {tuple(o["position"]): o for o in d["objects"] if k.char(*o["position"]) == "P"}
    f = [0.0] * 46
    f[ori] = 1.0
    for j, name in enumerate(("onion", "soup", "dish", "tomato")):
        f[4 + j] = float(held == name)

    def counter_with(name):
        return [p for p, o in on_counter.items() if o["name"] == name]

    groups = [("onion", k.cells["O"] + counter_with("onion")), ("tomato", k.cells["T"] + counter_with("tomato")),
              ("dish", k.cells["D"] + counter_with("dish")), ("soup", counter_with("soup")),
              ("serving", k.cells["S"]), ("empty_counter", [p for p in k.cells["X"] if p not in on_counter])]
    slot = 8
    for name, targets in groups:
        best = k.ranked(pose, targets)[0] if targets else None
        if best is not None and held != name:
            f[slot], f[slot + 1] = best[0] - x, best[1] - y
        slot += 2
        if name == "soup":
            if held == "soup":
                f[slot], f[slot + 1], _ = _soup_counts(pl["held_object"])
            elif best is not None:
                f[slot], f[slot + 1], _ = _soup_counts(on_counter[best])
            slot += 2
    for pot in (k.ranked(pose, k.cells["P"]) + [None, None])[:2]:
        if pot is not None:
            f[slot] = 1.0
            soup = in_pot.get(pot)
            if soup is None:
                f[slot + 1] = 1.0
            else:
                n_on, n_tom, tick = _soup_counts(soup)
                ct = int(k.cook_time[n_on, n_tom])
                ready = tick >= 0 and tick >= ct and (rules == "new" or n_on + n_tom == 3)
                f[slot + 2] = float(n_on + n_tom == 3)
                f[slot + 3] = float(tick >= 0 and not ready)
                f[slot + 4] = float(ready)
                f[slot + 5], f[slot + 6] = n_on, n_tom
                f[slot + 7] = ct - tick if tick >= 0 and not ready else 0
            f[slot + 8], f[slot + 9] = pot[0] - x, pot[1] - y
        slot += 10
    for j, (dx, dy) in enumerate(DIRS):
        f[42 + j] = float((x + dx, y + dy) not in k.floor)
    return f


def ref_features(k: RefKitchen, d: dict, rules: str) -> np.ndarray:
    """Both chefs' 96 features, (2, 96)."""
    own = [ref_player(k, d, i, rules) for i in range(2)]
    out = np.zeros((2, 96), np.float32)
    for i in range(2):
        (x, y), (ox, oy) = d["players"][i]["position"], d["players"][1 - i]["position"]
        out[i] = own[i] + own[1 - i] + [ox - x, oy - y, x, y]
    return out


def ref_lossless(k: RefKitchen, d: dict, rules: str, horizon: int = HORIZON) -> np.ndarray:
    """Both chefs' lossless grids, (2, H, W, 26)."""
    ch = {name: j for j, name in enumerate(LOSSLESS_CHANNELS)}
    out = np.zeros((2, k.h, k.w, len(LOSSLESS_CHANNELS)), np.float32)
    terrain = {"P": "pot", "X": "counter", "O": "onion_dispenser", "T": "tomato_dispenser",
               "D": "dish_dispenser", "S": "serving"}
    for y in range(k.h):
        for x in range(k.w):
            if k.rows[y][x] in terrain:
                out[:, y, x, ch[terrain[k.rows[y][x]]]] = 1
    objects = [(o, tuple(o["position"]), False) for o in d["objects"]]
    objects += [(p["held_object"], tuple(p["position"]), True) for p in d["players"] if p["held_object"]]
    for o, (x, y), held in objects:
        if o["name"] != "soup":
            out[:, y, x, ch[{"dish": "dishes", "onion": "onions", "tomato": "tomatoes"}[o["name"]]]] += 1
            continue
        n_on, n_tom, tick = _soup_counts(o)
        ct = int(k.cook_time[n_on, n_tom])
        if not held and k.rows[y][x] == "P" and tick < 0:
            out[:, y, x, ch["onions_in_pot"]], out[:, y, x, ch["tomatoes_in_pot"]] = n_on, n_tom
            continue
        out[:, y, x, ch["onions_in_soup"]], out[:, y, x, ch["tomatoes_in_soup"]] = n_on, n_tom
        if held or (tick >= ct and (rules == "new" or n_on + n_tom == 3)):
            out[:, y, x, ch["soup_done"]] = 1
        elif tick >= 0:
            out[:, y, x, ch["soup_cook_time_remaining"]] = ct - tick
    for i in range(2):
        for who, p in (("self", i), ("partner", 1 - i)):
            x, y = d["players"][p]["position"]
            out[i, y, x, ch[f"{who}_loc"]] = 1
            o = ("north", "south", "east", "west")[DIRS.index(tuple(d["players"][p]["orientation"]))]
            out[i, y, x, ch[f"{who}_ori_{o}"]] = 1
    if horizon - d["timestep"] < 40:
        out[..., ch["urgency"]] = 1
    return out


# ---- state generators -----------------------------------------------------------------------------

def play_states(layout, rules: str, n_games: int, n_steps: int, every: int, seed: int) -> GameState:
    """Snapshots of random play (interact-heavy, so that pots fill and objects move)."""
    eng = Engine(layout, rules=rules)
    rng = np.random.default_rng(seed)
    s = eng.reset(n_games)
    snaps = []
    for t in range(n_steps):
        acts = rng.integers(0, 6, (n_games, 2))
        acts[rng.random((n_games, 2)) < 0.3] = 5
        eng.step(s, acts)
        if t % every == every - 1:
            snaps.append(s.copy())
    return GameState.concat(snaps)


def _random_soup(rng, rules: str, in_pot: bool, ct: int) -> tuple[int, int, int]:
    n = int(rng.integers(1, 4))
    if rules == "2019":
        n_on, n_tom = (n, 0) if rng.random() < 0.7 else (0, n)
        if in_pot:
            return n_on, n_tom, -1 if n < 3 else int(rng.integers(0, ct + 6))
        return 3 if n_tom == 0 else 0, 0 if n_tom == 0 else 3, ct + int(rng.integers(0, 4))
    n_on = int(rng.integers(0, n + 1))
    tick = int(rng.integers(-1, ct + 1)) if in_pot else ct
    return n_on, n - n_on, tick


def synthetic_states(layout, rules: str, n: int, seed: int) -> GameState:
    """Random states: chefs on any two floor cells, random objects on counters, in pots and in hands."""
    rng = np.random.default_rng(seed)
    s = GameState.empty(n, layout.n_cells)
    floor = np.flatnonzero(layout.walkable)
    ct = int(layout.cook_time[3, 0])
    for g in range(n):
        s.pos[g] = rng.choice(floor, 2, replace=False)
        s.ori[g] = rng.integers(0, 4, 2)
        s.t[g] = rng.integers(0, HORIZON)
        for p in range(2):
            s.held[g, p] = rng.integers(0, 5)
            if s.held[g, p] == 4:
                s.held_soup[g, p] = _random_soup(rng, rules, False, ct)
        fill = rng.random()
        for c in layout.counter_cells:
            if rng.random() < fill:
                s.obj[g, c] = rng.integers(1, 5)
                if s.obj[g, c] == 4:
                    s.soup[g, c] = _random_soup(rng, rules, False, ct)
        for c in layout.pot_cells:
            if rng.random() < 0.75:
                s.obj[g, c] = 4
                s.soup[g, c] = _random_soup(rng, rules, True, ct)
    return s


# ---- the comparison -------------------------------------------------------------------------------

LAYOUTS = [*STUDY_LAYOUTS, "custom", "no_pot"]


def _layout(name: str):
    return {"custom": CUSTOM, "no_pot": NO_POT}.get(name) or load_layout(name)


def _mismatch(layout, state: GameState, g: int, got: np.ndarray, want: np.ndarray) -> str:
    names = feature_names()
    p, j = np.argwhere(got != want)[0]
    return (f"{layout.name} game {g} player {p} feature {names[j]}: featurize {got[p, j]} != reference "
            f"{want[p, j]}\nstate: {state_to_dict(state, layout, g)}")


@pytest.mark.parametrize("rules", RULES)
@pytest.mark.parametrize("name", LAYOUTS)
def test_featurize_matches_reference(name: str, rules: str):
    layout = _layout(name)
    kitchen = RefKitchen(layout)
    seed = LAYOUTS.index(name) * 10 + RULES.index(rules)
    states = GameState.concat([play_states(layout, rules, 16, 400, 5, seed),  # 1280 states
                               synthetic_states(layout, rules, 300, seed)])
    obs = featurize(layout, states, rules=rules)
    assert obs.shape == (states.n, 2, 96) and obs.dtype == np.float32
    for g in range(states.n):
        want = ref_features(kitchen, state_to_dict(states, layout, g), rules)
        if not np.array_equal(obs[g], want):
            pytest.fail(_mismatch(layout, states, g, obs[g], want))


@pytest.mark.parametrize("rules", RULES)
def test_lossless_matches_reference(rules: str):
    for name in LAYOUTS:
        layout = _layout(name)
        kitchen = RefKitchen(layout)
        states = GameState.concat([play_states(layout, rules, 4, 200, 20, 7),
                                   synthetic_states(layout, rules, 60, 8)])
        grids = lossless(layout, states, horizon=HORIZON, rules=rules)
        for g in range(states.n):
            want = ref_lossless(kitchen, state_to_dict(states, layout, g), rules)
            if not np.array_equal(grids[g], want):
                p, y, x, c = np.argwhere(grids[g] != want)[0]
                pytest.fail(f"{name} game {g} player {p} cell ({x},{y}) channel {LOSSLESS_CHANNELS[c]}: "
                            f"{grids[g][p, y, x, c]} != {want[p, y, x, c]}")


def test_states_exercise_every_feature():
    """The generated states make every feature take at least two values (so the comparison bites)."""
    seen = [set() for _ in range(96)]
    for name in LAYOUTS:
        layout = _layout(name)
        for rules in RULES:
            obs = featurize(layout, synthetic_states(layout, rules, 100, 1), rules=rules)
            for j in range(96):
                seen[j].update(np.unique(obs[:, :, j]).tolist())
    dull = [n for n, s in zip(feature_names(), seen, strict=True) if len(s) < 2]
    assert not dull


def test_reference_paths_are_independent_of_layout_tables():
    """The reference BFS agrees with Layout.interact_cost (both are checked against hand values below)."""
    for name in LAYOUTS:
        layout = _layout(name)
        k = RefKitchen(layout)
        for cell in np.flatnonzero(layout.walkable):
            x, y = layout.xy(int(cell))
            for d in range(4):
                for target in range(layout.n_cells):
                    tx, ty = layout.xy(target)
                    assert layout.interact_cost[cell * 4 + d, target] == k.cost((x, y, d), (tx, ty))


# ---- hand-checked states --------------------------------------------------------------------------

def _named(row: np.ndarray) -> dict[str, float]:
    return {n: float(v) for n, v in zip(feature_names(), row, strict=True) if v != 0}


def _state(layout, players, objects=(), t: int = 0) -> GameState:
    """players: [(x, y, ori, held, soup)]; objects: [(x, y, code, soup)]."""
    s = GameState.empty(1, layout.n_cells)
    for p, (x, y, ori, held, soup) in enumerate(players):
        s.pos[0, p], s.ori[0, p], s.held[0, p] = layout.cell(x, y), ori, held
        if soup:
            s.held_soup[0, p] = soup
    for x, y, code, soup in objects:
        s.obj[0, layout.cell(x, y)] = code
        if soup:
            s.soup[0, layout.cell(x, y)] = soup
    s.t[0] = t
    return s


N, S, E, W = range(4)
ONION, DISH, SOUP = 1, 3, 4


def test_hand_cramped_room_start():
    layout = load_layout("cramped_room")
    obs = featurize(layout, Engine(layout).reset(1))[0]
    p0 = {"self_ori_north": 1, "self_closest_onion_dx": -1, "self_closest_onion_dy": -1,
          "self_closest_dish_dy": 1, "self_closest_serving_dx": 2, "self_closest_serving_dy": 1,
          "self_closest_empty_counter_dy": -2,  # (1,0) and (0,2) both cost 2; the lower cell index wins
          "self_pot0_exists": 1, "self_pot0_is_empty": 1, "self_pot0_dx": 1, "self_pot0_dy": -2,
          "self_wall_south": 1, "self_wall_west": 1}
    p1 = {"ori_north": 1, "closest_onion_dx": 1, "closest_dish_dx": -2, "closest_dish_dy": 2,
          "closest_serving_dy": 2, "closest_empty_counter_dy": -1, "pot0_exists": 1, "pot0_is_empty": 1,
          "pot0_dx": -1, "pot0_dy": -1, "wall_north": 1, "wall_east": 1}
    want0 = dict(p0, **{f"partner_{k}": v for k, v in p1.items()}, partner_rel_x=2, partner_rel_y=-1,
                 self_x=1, self_y=2)
    assert _named(obs[0]) == want0
    want1 = dict({f"self_{k}": v for k, v in p1.items()},
                 **{k.replace("self_", "partner_"): v for k, v in p0.items()},
                 partner_rel_x=-2, partner_rel_y=1, self_x=3, self_y=1)
    assert _named(obs[1]) == want1


def _cramped_mid_game(t: int = 0) -> GameState:
    layout = load_layout("cramped_room")
    return _state(layout, [(2, 1, N, ONION, None), (1, 2, S, SOUP, (3, 0, 20))],
                  [(2, 0, SOUP, (2, 0, -1)), (0, 2, ONION, None), (2, 3, SOUP, (3, 0, 20)), (1, 0, DISH, None)],
                  t=t)


def test_hand_cramped_room_mid_game():
    layout = load_layout("cramped_room")
    obs = featurize(layout, _cramped_mid_game())[0]
    own0 = _named(obs[0])
    assert {k: v for k, v in own0.items() if k.startswith("self_")} == {
        "self_ori_north": 1, "self_held_onion": 1,
        # holding an onion: closest onion (0, 0); dish at (1,0) and dispenser (1,3) both cost 3 -> (1,0)
        "self_closest_dish_dx": -1, "self_closest_dish_dy": -1,
        "self_closest_soup_dy": 2, "self_closest_soup_n_onions": 3,
        "self_closest_serving_dx": 1, "self_closest_serving_dy": 2,
        "self_closest_empty_counter_dx": 1, "self_closest_empty_counter_dy": -1,
        "self_pot0_exists": 1, "self_pot0_n_onions": 2, "self_pot0_dy": -1,
        "self_wall_north": 1, "self_x": 2, "self_y": 1,
    }
    own1 = _named(obs[1])
    assert {k: v for k, v in own1.items() if k.startswith("self_")} == {
        "self_ori_south": 1, "self_held_soup": 1,
        "self_closest_onion_dx": -1,  # the onion on counter (0,2), 2 actions away
        "self_closest_dish_dy": 1,
        "self_closest_soup_n_onions": 3,  # the held soup's contents, at offset (0, 0)
        "self_closest_serving_dx": 2, "self_closest_serving_dy": 1,
        "self_closest_empty_counter_dx": 3,
        "self_pot0_exists": 1, "self_pot0_n_onions": 2, "self_pot0_dx": 1, "self_pot0_dy": -2,
        "self_wall_south": 1, "self_wall_west": 1, "self_x": 1, "self_y": 2,
    }
    assert own0["partner_rel_x"] == -1 and own0["partner_rel_y"] == 1
    assert own1["partner_held_onion"] == 1 and own1["partner_rel_x"] == 1


@pytest.mark.parametrize("rules", RULES)
def test_hand_two_pots(rules: str):
    layout = load_layout("coordination_ring")
    # chef 0 at (3,1) facing east at pot (4,1) (cost 1); pot (3,0) is north (turn + interact: cost 2).
    cooking = _state(layout, [(3, 1, E, 0, None), (1, 2, N, 0, None)],
                     [(4, 1, SOUP, (3, 0, 5)), (3, 0, SOUP, (3, 0, 20))])
    f = _named(featurize(layout, cooking, rules=rules)[0, 0])
    pots = {k: v for k, v in f.items() if k.startswith("self_pot")}
    assert pots == {"self_pot0_exists": 1, "self_pot0_is_full": 1, "self_pot0_is_cooking": 1,
                    "self_pot0_n_onions": 3, "self_pot0_cook_time_remaining": 15, "self_pot0_dx": 1,
                    "self_pot1_exists": 1, "self_pot1_is_full": 1, "self_pot1_is_ready": 1,
                    "self_pot1_n_onions": 3, "self_pot1_dy": -1}
    pot1 = (1, 1, 3) if rules == "new" else (0, 2, -1)  # only the newer rules cook a 2-item soup
    idle = _state(layout, [(3, 1, E, 0, None), (1, 2, N, 0, None)], [(4, 1, SOUP, (2, 0, -1)), (3, 0, SOUP, pot1)])
    f = _named(featurize(layout, idle, rules=rules)[0, 0])
    pots = {k: v for k, v in f.items() if k.startswith("self_pot")}
    want = {"self_pot0_exists": 1, "self_pot0_n_onions": 2, "self_pot0_dx": 1, "self_pot1_exists": 1,
            "self_pot1_n_onions": pot1[0], "self_pot1_n_tomatoes": pot1[1], "self_pot1_dy": -1}
    if rules == "new":
        want.update(self_pot1_is_cooking=1, self_pot1_cook_time_remaining=17)
    assert {k: v for k, v in want.items() if v} == pots


def test_hand_unreachable_is_ordered_by_manhattan():
    # The serving window (7,1) is reachable only from a sealed pocket: cost 1000 + Manhattan distance.
    k = RefKitchen(CUSTOM)
    assert CUSTOM.interact_cost[CUSTOM.cell(3, 1) * 4 + N, CUSTOM.cell(7, 1)] == UNREACHABLE + 4
    s = _state(CUSTOM, [(3, 1, N, 0, None), (2, 2, N, 0, None)])
    f = _named(featurize(CUSTOM, s)[0, 0])
    assert f["self_closest_serving_dx"] == 4 and "self_closest_serving_dy" not in f
    assert f["self_closest_tomato_dx"] == -3 and f["self_closest_tomato_dy"] == 1
    assert k.cost((3, 1, N), (3, 0)) == 1 and f["self_pot0_dy"] == -1  # facing pot (3,0)


# ---- lossless, by hand ----------------------------------------------------------------------------

def _channel(grid: np.ndarray, name: str) -> dict[tuple[int, int], float]:
    layer = grid[..., LOSSLESS_CHANNELS.index(name)]
    return {(int(x), int(y)): float(layer[y, x]) for y, x in zip(*np.nonzero(layer), strict=True)}


def test_hand_lossless_channels():
    layout = load_layout("cramped_room")
    grids = lossless(layout, _cramped_mid_game(t=10), horizon=HORIZON)[0]
    assert grids.shape == (2, 4, 5, 26)
    g0, g1 = grids
    assert _channel(g0, "self_loc") == {(2, 1): 1} and _channel(g0, "partner_loc") == {(1, 2): 1}
    assert _channel(g1, "self_loc") == {(1, 2): 1} and _channel(g1, "partner_loc") == {(2, 1): 1}
    assert _channel(g0, "self_ori_north") == {(2, 1): 1} and _channel(g0, "partner_ori_south") == {(1, 2): 1}
    assert _channel(g1, "self_ori_south") == {(1, 2): 1} and _channel(g1, "partner_ori_north") == {(2, 1): 1}
    for name in ("self_ori_south", "self_ori_east", "self_ori_west", "partner_ori_north"):
        assert _channel(g0, name) == {}
    assert _channel(g0, "pot") == {(2, 0): 1}
    assert _channel(g0, "onion_dispenser") == {(0, 1): 1, (4, 1): 1}
    assert _channel(g0, "dish_dispenser") == {(1, 3): 1} and _channel(g0, "serving") == {(3, 3): 1}
    assert _channel(g0, "tomato_dispenser") == {}
    assert len(_channel(g0, "counter")) == 9
    assert _channel(g0, "onions_in_pot") == {(2, 0): 2}  # an idle pot's contents
    assert _channel(g0, "onions_in_soup") == {(2, 3): 3, (1, 2): 3}  # counter soup and held soup
    assert _channel(g0, "soup_done") == {(2, 3): 1, (1, 2): 1}
    assert _channel(g0, "onions") == {(0, 2): 1, (2, 1): 1}  # counter onion and held onion
    assert _channel(g0, "dishes") == {(1, 0): 1}
    for name in ("tomatoes_in_pot", "tomatoes_in_soup", "soup_cook_time_remaining", "tomatoes", "urgency"):
        assert _channel(g0, name) == {}
    assert np.array_equal(np.delete(g0, range(10), axis=-1), np.delete(g1, range(10), axis=-1))


def test_hand_lossless_cooking_and_urgency():
    layout = load_layout("cramped_room")
    s = _state(layout, [(1, 2, N, 0, None), (3, 1, N, 0, None)], [(2, 0, SOUP, (3, 0, 6))], t=360)
    g = lossless(layout, s, horizon=HORIZON)[0, 0]
    assert _channel(g, "onions_in_soup") == {(2, 0): 3} and _channel(g, "onions_in_pot") == {}
    assert _channel(g, "soup_cook_time_remaining") == {(2, 0): 14} and _channel(g, "soup_done") == {}
    assert _channel(g, "urgency") == {}  # 40 steps left: not yet urgent
    s.t[0] = 361
    assert len(_channel(lossless(layout, s, horizon=HORIZON)[0, 0], "urgency")) == 20
    assert _channel(lossless(layout, s, horizon=0)[0, 0], "urgency") == {}  # horizon 0 disables it
