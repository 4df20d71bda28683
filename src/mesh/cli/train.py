"""``mesh train``: the policy library of one or every layout (BC -> IRL -> PPO), cached and resumable.

The options build one :class:`mesh.learn.pipeline.PipelineConfig` (its ``ppo`` a typed
:class:`mesh.learn.ppo.PPOConfig`, ``--ppo KEY=VALUE`` parsed against its fields by :func:`ppo_settings`)
and the output library (``--out`` / ``--into-package``) its ``out``; the pipeline hands both to every job.
"""

from __future__ import annotations

import json
import shlex
import sys
import typing
from dataclasses import fields, replace
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from mesh.cli.ledger import invocation, say_recorded
from mesh.cli.options import choice
from mesh.cli.options import layout as layout_option
from mesh.cli.outputs import check_output
from mesh.cli.progress import loading, quiet_for
from mesh.paths import portable_path

_click = typer.core._click  # the click that typer >= 0.29 ships


class RichProgress:
    """Progress bars for the jobs of each wave, fed from the jobs' progress files (stderr); between
    waves, while the next jobs are planned (their keys read the data), a ``planning`` row pulses.

    ``open()`` before the pipeline, ``close()`` after it: one live display for the whole run.
    """

    def __init__(self, enabled: bool = True):
        self.console = Console(stderr=True)
        self.enabled = enabled
        self._bars = None
        self._tasks: list = []
        self._planning = None

    def open(self) -> None:
        if not self.enabled or self._bars is not None:
            return
        self._bars = Progress(TextColumn("{task.description:<44}"), BarColumn(), MofNCompleteColumn(),
                              TextColumn("{task.fields[note]}"), TimeElapsedColumn(), console=self.console,
                              redirect_stdout=False)
        self._bars.start()
        self._planning = self._bars.add_task("planning the jobs", total=None, note="")

    def close(self) -> None:
        if self._bars is None:
            return
        if self._planning is not None:
            self._bars.remove_task(self._planning)
            self._planning = None
        self._bars.stop()
        self._bars = None

    def start(self, jobs, is_done) -> None:
        if not self.enabled:
            return
        self.open()
        if self._planning is not None:
            self._bars.remove_task(self._planning)
            self._planning = None
        self._tasks = []
        for job in jobs:
            total = int(job.config["ppo"]["total_steps"]) if job.kind == "ppo" else 1
            done = is_done(job)
            note, start = ("cached", total) if done else ("", 0)
            resume = _resume_step(job) if not done else None
            if resume:
                note, start = f"resumes at step {resume:,}", resume
                self.console.print(f"{job.label}: resuming from the checkpoint at env step {resume:,}")
            tid = self._bars.add_task(f"{job.kind} {job.label}", total=total, completed=start, note=note)
            self._tasks.append((job, tid))

    def poll(self) -> None:
        if self._bars is None:
            return
        for job, tid in self._tasks:
            path = job.workdir / "progress.json"
            if job.kind != "ppo" or not path.is_file():
                continue
            try:
                doc = json.loads(path.read_text())
            except (OSError, ValueError):
                continue
            self._bars.update(tid, completed=doc["env_steps"], note=f"soups {doc['soups_mean']:.2f}")

    def finish(self, results) -> None:
        if self._bars is None:
            return
        for (_, tid), res in zip(self._tasks, results, strict=True):
            task = next(t for t in self._bars.tasks if t.id == tid)
            note = "cached" if res["skipped"] else f"{res['seconds']:.0f} s"
            self._bars.update(tid, completed=task.total, note=note)
        self._planning = self._bars.add_task("planning the next jobs", total=None, note="")


def _resume_step(job) -> int | None:
    """The env step a PPO job's checkpoint would resume from (None: no usable checkpoint)."""
    meta = job.workdir / "checkpoint.json"
    if job.kind != "ppo" or not meta.is_file():
        return None
    if not any((job.workdir / name).is_file() for name in ("checkpoint.zip", "checkpoint.pt")):  # sb3, the others
        return None
    try:
        doc = json.loads(meta.read_text())
    except (OSError, ValueError):
        return None
    if doc.get("config") != job.config["ppo"]:
        return None
    return int(doc.get("env_steps", 0)) or None


def _typed(name: str, kind: typing.Any, value: typing.Any, valid: str) -> typing.Any:
    """``value`` (parsed from JSON, else the raw word) as a setting of type ``kind``, or a usage error."""
    def bad(what: str) -> typer.BadParameter:
        return typer.BadParameter(f"{name}={json.dumps(value)} is not {what}; the settings are {valid}.",
                                  param_hint="'--ppo'")
    if kind is int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("a whole number")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad("a number")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise bad("a word")
        return value
    if typing.get_origin(kind) is tuple:
        if not isinstance(value, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            raise bad("a list of whole numbers, e.g. [64,64]")
        return tuple(value)
    raise bad(f"a {getattr(kind, '__name__', kind)}")


def ppo_settings(base, items: list[str], n_envs: int | None = None, shaping_horizon: float | None = None):
    """``base`` (a :class:`mesh.learn.ppo.PPOConfig`) with ``--n-envs``, ``--shaping-horizon`` and every
    ``--ppo KEY=VALUE`` applied in that order, each value checked against its field's type; ``total_steps``
    is returned apart (the pipeline's steps). A bad key or value is a usage error naming the settings."""
    from mesh.learn.shaping import RewardConfig  # noqa: PLC0415  heavy: torch (beside PPOConfig)

    hints = typing.get_type_hints(type(base))
    names = [f.name for f in fields(base)]
    valid = ", ".join(names)
    ppo, total_steps = base, None
    if n_envs is not None:
        ppo = replace(ppo, n_envs=n_envs)
    if shaping_horizon is not None:
        ppo = replace(ppo, reward=RewardConfig(shaping_horizon=shaping_horizon))
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise typer.BadParameter(f"--ppo takes KEY=VALUE, got '{item}'.", param_hint="'--ppo'")
        if key not in names:
            raise typer.BadParameter(f"'{key}' is no PPO setting; the settings are {valid}.", param_hint="'--ppo'")
        try:
            value = json.loads(raw)
        except ValueError:
            value = raw
        if key == "reward":
            reward_names = [f.name for f in fields(RewardConfig)]
            if not isinstance(value, dict) or set(value) - set(reward_names):
                raise typer.BadParameter(f"reward takes a JSON object of {', '.join(reward_names)}.",
                                         param_hint="'--ppo'")
            ppo = replace(ppo, reward=RewardConfig(**value))
        elif key == "total_steps":
            total_steps = _typed(key, int, value, valid)
        else:
            ppo = replace(ppo, **{key: _typed(key, hints[key], value, valid)})
    return ppo, total_steps


def command(
    ctx: typer.Context,
    layout: list[str] | None = typer.Option(None, "--layout", callback=layout_option(trainable=True),
                                            help="Layout to train (repeatable)."),
    all_layouts: bool = typer.Option(False, "--all", help="All five study layouts."),
    protocol: str = typer.Option("train", callback=choice("train", "all"), help="Data protocol: train (train split) or all."),
    executor: str = typer.Option("local", callback=choice("local", "ray"), help="Where jobs run: local (process pool) or ray."),
    address: str | None = typer.Option(None, help="Ray cluster address (default: start a local one)."),
    workers: int = typer.Option(1, min=1, help="Local parallel jobs (1 runs them in this process)."),
    together: int = typer.Option(1, min=1, help="PPO policies trained together in one job (the multi loop; "
                                 "1: one per job, with the default loop). Needs --eval-every 0."),
    stage: list[str] | None = typer.Option(None, "--stage", callback=choice("bc", "irl", "ppo"), help="Only these stages: bc, irl, ppo (repeatable)."),
    strategies: bool = typer.Option(True, help="Also train the strategy policies (needs strategy assignments)."),
    baseline: bool = typer.Option(True, help="Train the PPO_BC baseline."),
    steps: int | None = typer.Option(None, min=1, help="PPO environment steps (default: per layout)."),
    strategy_steps: int | None = typer.Option(None, min=1, help="PPO steps of the strategy policies (default: --steps)."),
    n_envs: int | None = typer.Option(None, min=1, help="PPO parallel games."),
    shaping_horizon: float | None = typer.Option(None, help="Env steps over which the shaping anneals to 0."),
    ppo_set: list[str] | None = typer.Option(None, "--ppo", help="A PPOConfig field, KEY=VALUE (repeatable)."),
    seed: int = typer.Option(0, help="Random seed of every stage."),
    ppo_seed: list[int] | None = typer.Option(None, "--ppo-seed", help="PPO training seed (repeatable; default "
                                              "--seed). Seed s > 0 saves baseline-s<s>, strategy_<k>-s<s>."),
    eval_games: int = typer.Option(100, min=0, help="h_proxy games per position after PPO (0: none)."),
    eval_every: int = typer.Option(500_000, min=0, help="Env steps between h_proxy checks during PPO (0: none)."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
    progress: bool = typer.Option(True, help="Show progress bars (stderr)."),
    figure: Path | None = typer.Option(None, help="Also draw the learning curves (soups vs env steps) here."),
    out: Path | None = typer.Option(None, "--out", help="Write new artefacts under DIR/<protocol>/<layout>/ "
                                    "(default: the cache, $MESH_CACHE/library; the shipped library is reused "
                                    "either way)."),
    into_package: bool = typer.Option(False, "--into-package", help="Write new artefacts into the installed "
                                      "package's library (src/mesh/pretrained), replacing shipped files."),
) -> None:
    """Train BC, IRL and PPO (baseline and strategies) for the layouts; finished steps are skipped."""
    if all_layouts == bool(layout):
        raise _click.exceptions.UsageError("give either --layout NAME or --all (not both, not neither).")
    if out is not None and into_package:
        raise _click.exceptions.UsageError("give either --out DIR or --into-package, not both.")
    seeds = list(ppo_seed or [])
    if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise typer.BadParameter(f"PPO seeds are distinct and at least 0, got {seeds}.", param_hint="'--ppo-seed'")
    if together > 1 and eval_every > 0:
        raise _click.exceptions.UsageError("--together trains without h_proxy checks during training; add "
                                           "--eval-every 0.")
    with loading("mesh train", quiet=quiet_for(as_json) or not progress):
        from mesh.env.layout import STUDY_LAYOUTS  # noqa: PLC0415  heavy: numba
        from mesh.evaluate import test_ledger  # noqa: PLC0415  heavy: the evaluate floor
        from mesh.learn.executors import make_executor  # noqa: PLC0415  heavy: torch
        from mesh.learn.pipeline import (  # noqa: PLC0415  heavy: torch
            PipelineConfig,
            learning_curve_figure,
            library_ppo,
            run_pipeline,
            validate,
        )
        from mesh.policies.artifacts import output_root, pretrained_root  # noqa: PLC0415  heavy: torch
    library = pretrained_root() if into_package else (Path(out).resolve() if out is not None else None)
    check_output(output_root(library), "--out", kind="dir")  # new artefacts go there, and are read from there first
    check_output(figure, "--figure")
    ppo, ppo_steps = ppo_settings(library_ppo(), ppo_set or [], n_envs, shaping_horizon)
    cfg = PipelineConfig(layouts=list(STUDY_LAYOUTS) if all_layouts else list(layout or []), protocol=protocol,
                         stages=tuple(stage) if stage else ("bc", "irl", "ppo"), strategies=strategies,
                         baseline=baseline, steps=steps if steps is not None else ppo_steps,
                         strategy_steps=strategy_steps, seed=seed, ppo_seeds=list(ppo_seed) if ppo_seed else None,
                         eval_games=eval_games, eval_every=eval_every, ppo=ppo, together=together,
                         command="mesh train " + " ".join(shlex.quote(a) for a in sys.argv[2:]), out=library)
    validate(cfg)  # every configuration error before an executor starts
    ex = make_executor(executor, address, workers)
    bars = RichProgress(enabled=progress)
    bars.open()
    try:
        report = run_pipeline(cfg, ex, bars)
    finally:
        bars.close()
        ex.close()
    checked = [r["job"] for r in report.results if not r["skipped"] and isinstance(r["metrics"], dict)
               and "time_to_carroll_s" in r["metrics"]]  # PPO jobs that ran: their checks played h_proxy
    if checked and (eval_games > 0 or eval_every > 0):
        say_recorded(test_ledger.record(invocation(ctx), checked, ["h_proxy"], cfg.layouts,
                                        {"seed": seed, "ppo_seeds": list(ppo_seed or [seed])}, protocol=protocol,
                                        eval_games=eval_games, eval_every=eval_every))
    doc = report.to_dict()
    if figure is not None:
        doc["figure"] = str(learning_curve_figure(protocol, cfg.layouts, figure, library))
    if as_json:
        typer.echo(json.dumps(doc, indent=2))
        return
    for res in report.results:
        m = res["metrics"]
        took = "cached" if res["skipped"] else f"{res['seconds']:.0f} s"
        line = f"{res['job']}: {took}"
        hp = m.get("h_proxy") if isinstance(m, dict) else None
        if hp and "reward_mean_p0" in hp:  # a PPO job's h_proxy games (a BC job's "h_proxy" is its model's fit)
            line += f"; h_proxy reward_mean {hp['reward_mean_p0']:.1f} / {hp['reward_mean_p1']:.1f} (chef 0 / chef 1)"
            if "carroll_p0" in hp:
                line += f" (Carroll PPO_BC {hp['carroll_p0']} / {hp['carroll_p1']})"
        if isinstance(m, dict) and m.get("time_to_carroll_s") is not None:
            line += f"; reached Carroll's level after {m['time_to_carroll_s']:.0f} s"
        if isinstance(m, dict) and m.get("train_wall_s") is not None:
            line += f"; {m['env_steps']:,} steps in {m['train_wall_s']:.0f} s ({m['env_steps_per_s']:,.0f}/s"
            k = m.get("together", 1)
            line += f", one of {k} policies trained together)" if k > 1 else ")"
        typer.echo(line)
    for note in report.notes:
        typer.echo(f"note: {note}")
    made = sum(not r["skipped"] for r in report.results)
    where = f"new artefacts in {portable_path(output_root(library) / protocol)}" if made else "nothing new to train"
    typer.echo(f"took {report.seconds:.0f} s; {len(report.results) - made} of {len(report.results)} jobs taken "
               f"from the library ({portable_path(pretrained_root())}); {where}")
