"""The compact trial format and the trial store (imported once, cached with atomic writes).

A :class:`Trial` is one team's game: its layout, id, split, the recorded states (as a batch of
T + 1 game states), the T joint actions, timestamps, the recorded per-step rewards and score.
The store is one compressed ``.npz`` in the cache folder; a corrupted store is rebuilt from the
source pickles, and a failed write never replaces a good store.
"""

from __future__ import annotations

import ast
import json
import sys
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd

from mesh.data.source import PICKLES, source_dir
from mesh.env.layout import (
    LAYOUT_ALIASES,
    STUDY_LAYOUTS,
    Layout,
    imported_layout_names,
    layout_from_grid,
    load_layout,
)
from mesh.env.state import GameState
from mesh.env.statedict import state_from_dict
from mesh.errors import DataError, LayoutError, MeshError
from mesh.paths import atomic_write, cache_dir, datasets_dir

STORE_VERSION = 1
_MOVES = {(0, -1): 0, (0, 1): 1, (1, 0): 2, (-1, 0): 3, (0, 0): 4}
_STATE_FIELDS = ("pos", "ori", "held", "held_soup", "obj", "soup", "t")


@dataclass(eq=False)
class Trial:
    """One recorded team game."""

    layout: str  # study layout name, e.g. "forced_coordination"
    trial_id: str  # "<layout>-<split>-<worker>"
    split: str  # "train" | "test" (or "study" for rounds exported by the study platform)
    worker: int
    grid: tuple[str, ...]
    actions: np.ndarray  # (T, 2) int8, 0..5
    time_elapsed: np.ndarray  # (T,) float32 seconds since the round started
    timestamps: np.ndarray  # (T,) float64 wall-clock milliseconds
    recorded_reward: np.ndarray  # (T,) float32, 5 per delivered soup
    score: int  # recorded final score, 5 per soup (with hidden orders: per soup that was the ordered one)
    states: GameState = field(repr=False)  # T + 1 recorded states
    # Hidden orders (mesh.env.orders; games imported from a study that had them), else orders None:
    # the order in force at each step (index into order_kinds), the chef who saw it, what the ordered
    # soup paid and the seed the game's orders were drawn from (None: not recorded).
    orders: np.ndarray | None = field(default=None, repr=False)  # (T,) int8
    order_seer: int = -1
    order_kinds: tuple[str, ...] = ()
    order_value: float = 20.0
    order_seed: int | None = None

    @property
    def n_steps(self) -> int:
        return int(self.actions.shape[0])

    @property
    def soups(self) -> int:
        return self.score // 5

    @property
    def has_orders(self) -> bool:
        """Whether the game had hidden orders (recorded per step)."""
        return self.orders is not None

    def order_settings(self) -> dict | None:
        """``{"seer", "kinds", "value", "seed"}`` of a game with hidden orders, else None."""
        if self.orders is None:
            return None
        return {"seer": self.order_seer, "kinds": list(self.order_kinds), "value": self.order_value,
                "seed": self.order_seed}

    @cached_property
    def layout_obj(self) -> Layout:
        """The kitchen: from the recorded grid; for imported study trials the layout of that name
        (its recipe settings too, as played), when its grid is the recorded one."""
        if self.layout not in STUDY_LAYOUTS:
            try:
                lay = load_layout(self.layout)
            except LayoutError:
                lay = None
            if lay is not None and tuple(lay.grid) == tuple(self.grid):
                return lay
        return layout_from_grid(list(self.grid), self.layout)

    def start_state(self) -> GameState:
        return self.states.select(0)


def _parse_action(a) -> int:
    if a == "INTERACT":
        return 5
    try:
        return _MOVES[tuple(a)]
    except (KeyError, TypeError):
        raise DataError(f"unknown recorded action {a!r}.") from None


def import_pickles(folder: Path, progress=None) -> list[Trial]:
    """Parse both pickles into trials (slow: every state string is a Python literal)."""
    trials: list[Trial] = []
    for split, fname in PICKLES.items():
        path = folder / fname
        try:
            df = pd.read_pickle(path)
        except Exception as exc:  # noqa: BLE001 - any unpickling failure means a bad file
            raise DataError(f"the trial file '{path}' is missing or corrupted ({exc.__class__.__name__}).") from None
        needed = {"state", "next_state", "joint_action", "layout_name", "layout", "workerid_num", "reward",
                  "score", "time_elapsed", "cur_gameloop", "datetime"}
        missing = needed - set(df.columns)
        if missing:
            raise DataError(f"the trial file '{path}' lacks columns {sorted(missing)}.")
        groups = list(df.groupby(["layout_name", "workerid_num"], sort=True))
        for (layout_name, worker), g in groups:
            g = g.sort_values("cur_gameloop", kind="stable")
            name = LAYOUT_ALIASES.get(layout_name, layout_name)
            try:
                grid = tuple(ast.literal_eval(g["layout"].iloc[0]))
                lay = layout_from_grid(list(grid), name)
                dicts = [ast.literal_eval(s) for s in g["state"]]
                dicts.append(ast.literal_eval(g["next_state"].iloc[-1]))
                actions = np.array([[_parse_action(a) for a in ast.literal_eval(j)] for j in g["joint_action"]],
                                   dtype=np.int8)
            except (ValueError, SyntaxError) as exc:
                raise DataError(f"trial {layout_name}/{worker} in '{path}' has an unparsable row ({exc}).") from None
            # The recording chains states: each row's next_state is the next row's state.
            nxt = g["next_state"].tolist()
            cur = g["state"].tolist()
            breaks = sum(nxt[i] != cur[i + 1] for i in range(len(cur) - 1))
            if breaks:
                raise DataError(f"trial {layout_name}/{worker} in '{path}' has {breaks} broken state chains.")
            states = GameState.concat([state_from_dict(d, lay) for d in dicts])
            states.t[:] = np.arange(len(dicts), dtype=np.int32)
            rewards = g["reward"].to_numpy(np.float32)
            trials.append(Trial(
                layout=name, trial_id=f"{name}-{split}-{int(worker)}", split=split, worker=int(worker),
                grid=grid, actions=actions, time_elapsed=g["time_elapsed"].to_numpy(np.float32),
                timestamps=g["datetime"].to_numpy(np.float64), recorded_reward=rewards,
                score=int(round(float(g["score"].iloc[-1]))), states=states,  # cumulative, incl. the row
            ))
            if progress is not None:
                progress()
    return trials


def _store_path() -> Path:
    return cache_dir() / f"trials-v{STORE_VERSION}.npz"


def store_path() -> Path:
    """Where the imported trials are stored (``$MESH_CACHE/trials-v<version>.npz``)."""
    return _store_path()


def save_store(trials: list[Trial], path: Path | None = None) -> Path:
    """Write trials into one compressed npz, atomically."""
    path = path or _store_path()
    arrays: dict[str, np.ndarray] = {}
    meta = []
    for i, tr in enumerate(trials):
        meta.append({"layout": tr.layout, "trial_id": tr.trial_id, "split": tr.split, "worker": tr.worker,
                     "grid": list(tr.grid), "score": tr.score})
        if tr.orders is not None:  # only games with hidden orders (the 2019 store is as before)
            meta[-1]["orders"] = tr.order_settings()
            arrays[f"{i}/orders"] = np.asarray(tr.orders, np.int8)
        arrays[f"{i}/actions"] = tr.actions
        arrays[f"{i}/time_elapsed"] = tr.time_elapsed
        arrays[f"{i}/timestamps"] = tr.timestamps
        arrays[f"{i}/recorded_reward"] = tr.recorded_reward
        for f in _STATE_FIELDS:
            arrays[f"{i}/s_{f}"] = getattr(tr.states, f)
    arrays["meta"] = np.array(json.dumps({"version": STORE_VERSION, "trials": meta}))

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    return atomic_write(path, write)


def read_store(path: Path) -> list[Trial]:
    """Read a store written by :func:`save_store`; raises DataError if it is corrupted."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("version") != STORE_VERSION:
                raise DataError(f"the trial store '{path}' has version {meta.get('version')}, not {STORE_VERSION}.")
            trials = []
            for i, m in enumerate(meta["trials"]):
                states = GameState(**{f: z[f"{i}/s_{f}"] for f in _STATE_FIELDS})
                o = m.get("orders")
                extra = {} if o is None else {
                    "orders": z[f"{i}/orders"], "order_seer": int(o["seer"]), "order_kinds": tuple(o["kinds"]),
                    "order_value": float(o["value"]), "order_seed": None if o["seed"] is None else int(o["seed"])}
                trials.append(Trial(
                    layout=m["layout"], trial_id=m["trial_id"], split=m["split"], worker=m["worker"],
                    grid=tuple(m["grid"]), actions=z[f"{i}/actions"], time_elapsed=z[f"{i}/time_elapsed"],
                    timestamps=z[f"{i}/timestamps"], recorded_reward=z[f"{i}/recorded_reward"],
                    score=int(m["score"]), states=states, **extra,
                ))
            return trials
    except DataError:
        raise
    except Exception as exc:  # noqa: BLE001 - zip/zlib/json/key errors all mean corruption
        raise DataError(f"the trial store '{path}' is corrupted ({exc.__class__.__name__}).") from None


def load_trials(split: str | None = None, layouts: list[str] | None = None, rebuild: bool = False,
                progress=None) -> list[Trial]:
    """The 76 human trials (imported on first use, then read from the cache).

    ``split``: "train", "test" or None (both); ``layouts``: study names (or 2019 aliases), or the
    names of layouts imported from a study database (``mesh data import --study``; their trials
    have split "study" and come only when their layout is named).
    A corrupted cache is rebuilt from the source pickles, with a note on stderr.
    """
    if split not in (None, "train", "test", "all"):
        raise DataError(f"unknown split '{split}'; use train, test or all.")
    wanted = None
    extra: list[Trial] = []
    if layouts:
        wanted = {LAYOUT_ALIASES.get(x, x) for x in layouts}
        others = wanted - set(STUDY_LAYOUTS)
        if others:
            unknown = others - imported_layouts()
            if unknown:
                more = sorted(imported_layouts())
                raise MeshError(f"unknown layout(s) {sorted(unknown)}; the trials cover {', '.join(STUDY_LAYOUTS)}"
                                + (f" and the imported layouts {', '.join(more)}" if more else "") + ".")
            extra = imported_trials(others)
            if split in ("train", "test"):
                extra = [t for t in extra if t.split == split]
            wanted -= others
            if not wanted:
                return extra
    path = _store_path()
    trials = None
    if path.exists() and not rebuild:
        try:
            trials = read_store(path)
        except DataError as exc:
            print(f"note: {exc} Rebuilding it from the source pickles.", file=sys.stderr)
    if trials is None:
        trials = import_pickles(source_dir(), progress=progress)
        save_store(trials, path)
    if split in ("train", "test"):
        trials = [t for t in trials if t.split == split]
    if wanted is not None:
        trials = [t for t in trials if t.layout in wanted]
    return trials + extra


def find_trial(trial_id: str) -> Trial:
    """A trial by id (``<layout>-<split>-<worker>``); the error lists a few valid ids."""
    trials = load_trials()
    for tr in [*trials, *imported_trials()]:
        if tr.trial_id == trial_id:
            return tr
    examples = ", ".join(t.trial_id for t in trials[:3])
    raise DataError(f"no trial '{trial_id}'; ids look like {examples} (see `mesh data list`).")


# ---- imported datasets (``mesh data import --study`` writes them; see mesh.study.trials_import) ----

_STORES: dict[Path, tuple[float, list[Trial]]] = {}


def imported_trials(layouts: set[str] | None = None) -> list[Trial]:
    """The trials of every imported dataset in the cache (of ``layouts`` only, when given)."""
    out = []
    for path in sorted(datasets_dir().glob("*/trials.npz")):
        mtime = path.stat().st_mtime
        if path not in _STORES or _STORES[path][0] != mtime:
            _STORES[path] = (mtime, read_store(path))
        out.extend(t for t in _STORES[path][1] if layouts is None or t.layout in layouts)
    return out


def imported_layouts() -> set[str]:
    """The names of the layouts of every imported dataset."""
    return set(imported_layout_names())


def forget_imported() -> None:
    """Drop the imported datasets read so far (after a dataset is replaced)."""
    _STORES.clear()
