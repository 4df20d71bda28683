"""A study database's games as trials the whole pipeline reads by name (``mesh data import --study``).

A study database (``mesh study serve``) becomes a *dataset* in ``$MESH_CACHE/datasets/<name>/``:
``trials.npz`` (the trial store format), ``layouts/<layout>.layout`` (the kitchens that were
played, custom ``.layout`` files included, with their recipe settings) and ``source.json``. Every
layout is named ``<name>_<layout>`` (say ``lab_kitchen`` for ``kitchen.layout`` played in the
study ``lab``), so imported data never mixes with the 2019 trials or with another dataset's, and
``mesh data verify|subtasks|list --layout``, ``mesh train --layout`` and ``mesh evaluate --layout``
find its trials and kitchen by that name (:func:`mesh.data.trials.load_trials`,
:func:`mesh.env.layout.load_layout`). As in the 2019 data, teams are split into ``train`` and
``test`` (``test_share`` of them, spread evenly over the games in the order they were played): the
test teams make the held-out human proxy ``h_proxy``; ``--protocol all`` trains on every team.
"""

from __future__ import annotations

import json
import re
import shutil
import time
from dataclasses import replace
from pathlib import Path

import sqlalchemy as sa

from mesh.data.trials import Trial, forget_imported, save_store
from mesh.env import layout as layout_module
from mesh.env.layout import layout_names, layout_source
from mesh.errors import DataError
from mesh.paths import atomic_write_text, datasets_dir
from mesh.study.export import round_trials, stored_layout_texts, study_layouts
from mesh.study.schema import open_engine, require_existing

NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,39}$")
KINDS = {"pair": ("pair",), "agent": ("round",), "all": ("pair", "round")}


def default_name(db_url: str) -> str:
    """The database's file stem (SQLite) or database name, made a valid dataset name."""
    u = sa.engine.make_url(db_url)
    raw = Path(u.database or "study").stem
    name = re.sub(r"[^A-Za-z0-9_]", "_", raw).strip("_") or "study"
    return name if name[0].isalpha() else "s_" + name


def test_teams(n: int, share: float) -> list[bool]:
    """Which of ``n`` teams (in the order played) are test teams: ``round(n * share)`` of them (at
    least one when ``share`` > 0 and n > 1), spread evenly."""
    k = min(n - 1, max(1 if share > 0 and n > 1 else 0, round(n * share)))
    picks = {int((j + 0.5) * n / k) for j in range(k)} if k else set()
    return [i in picks for i in range(n)]


def import_study(db_url: str, name: str | None = None, rounds: str = "pair", force: bool = False,
                 test_share: float = 0.25) -> dict:
    """Import the completed games of ``db_url`` as dataset ``name``; returns a summary.

    ``rounds``: ``pair`` (the human-human games, the team data MESH learns from), ``agent`` (the
    human-agent rounds) or ``all``. An existing dataset of that name is replaced only with ``force``.
    """

    name = name or default_name(db_url)
    if not NAME_RE.match(name):
        raise DataError(f"the dataset name '{name}' must start with a letter and have at most 40 letters, "
                        f"digits or '_'.")
    if not 0.0 <= test_share < 1.0:
        raise DataError(f"--test-share must lie in [0, 1), got {test_share}.")
    if rounds not in KINDS:
        raise DataError(f"--rounds must be one of {', '.join(KINDS)}, got '{rounds}'.")
    folder = datasets_dir() / name
    if folder.exists() and not force:
        raise DataError(f"the dataset '{name}' exists already ({folder}); pass --force to replace it.")
    require_existing(db_url)
    eng = open_engine(db_url)
    try:
        layouts = study_layouts(eng)
        texts = stored_layout_texts(eng)
        trials: list[Trial] = round_trials(eng, KINDS[rounds])
    finally:
        eng.dispose()
    if not trials:
        raise DataError(f"the study database has no completed {rounds} rounds to import.")
    shipped = set(layout_names())
    renamed: dict[str, str] = {}
    files: dict[str, str] = {}
    for key, lay in layouts.items():
        new = f"{name}_{lay.name}"
        if new in shipped:
            raise DataError(f"the imported layout name '{new}' is a shipped layout; choose another --name.")
        if any(t.layout == lay.name for t in trials):
            renamed[lay.name] = new
            files[new] = texts.get(key) or layout_source(key)
    out = []
    for lay_name in sorted(renamed):
        mine = [t for t in trials if t.layout == lay_name]
        for t, test in zip(mine, test_teams(len(mine), test_share), strict=True):
            new = renamed[lay_name]
            out.append(replace(t, layout=new, trial_id=new + t.trial_id[len(t.layout):],
                               split="test" if test else "train"))
    staging = datasets_dir() / f".{name}.importing"
    shutil.rmtree(staging, ignore_errors=True)
    (staging / "layouts").mkdir(parents=True)
    for lay_name, text in files.items():
        atomic_write_text(staging / "layouts" / f"{lay_name}.layout", text)
    save_store(out, staging / "trials.npz")
    summary = {"dataset": name, "source": db_url.split("@")[-1], "rounds": rounds, "trials": len(out),
               "transitions": int(sum(t.n_steps for t in out)), "test_share": test_share,
               "test_trials": [t.trial_id for t in out if t.split == "test"],
               "layouts": {n: sum(t.layout == n for t in out) for n in sorted(files)},
               "imported_at": time.time()}
    atomic_write_text(staging / "source.json", json.dumps(summary, indent=1) + "\n")
    if folder.exists():  # replace the old dataset only once the new one is complete
        old = datasets_dir() / f".{name}.old"
        shutil.rmtree(old, ignore_errors=True)
        folder.rename(old)
        staging.rename(folder)
        shutil.rmtree(old, ignore_errors=True)
    else:
        staging.rename(folder)
    forget_imported()
    for n in files:
        layout_module._CACHE.pop(n, None)
    return {**summary, "path": str(folder)}
