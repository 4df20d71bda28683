"""What ``mesh train`` does once it runs (its options: :mod:`mesh.cli.train`), and its progress bars."""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from mesh.cli.actions.ledger import invocation
from mesh.cli.outputs import check_output
from mesh.env.layout import STUDY_LAYOUTS
from mesh.evaluate import test_ledger
from mesh.learn.executors import make_executor
from mesh.learn.pipeline import PipelineConfig, PipelineError, learning_curve_figure, run_pipeline, validate
from mesh.paths import portable_path
from mesh.policies.artifacts import output_root, pretrained_root, writing_to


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


def command(ctx: typer.Context, layout: list[str] | None, all_layouts: bool, protocol: str, executor: str,
            address: str | None, workers: int, together: int, stage: list[str] | None, strategies: bool, baseline: bool,
            steps: int | None, strategy_steps: int | None, n_envs: int | None, shaping_horizon: float | None,
            ppo_set: list[str] | None, seed: int, ppo_seed: list[int] | None, eval_games: int,
            eval_every: int, as_json: bool, progress: bool, figure: Path | None, out: Path | None,
            into_package: bool) -> None:
    """The work of ``mesh train`` (its options: :mod:`mesh.cli.train`)."""
    if all_layouts and layout:
        raise PipelineError("give either --layout or --all, not both.")
    if out is not None and into_package:
        raise PipelineError("give either --out DIR or --into-package, not both.")
    library_out = pretrained_root() if into_package else (Path(out).resolve() if out is not None else None)
    with writing_to(library_out):  # new artefacts go there, and are read from there first
        check_output(output_root(), "--out", kind="dir")
        check_output(figure, "--figure")
        ppo: dict = {}
        if n_envs is not None:
            ppo["n_envs"] = n_envs
        if shaping_horizon is not None:
            ppo["reward"] = {"shaping_horizon": shaping_horizon}
        for item in ppo_set or []:
            key, sep, value = item.partition("=")
            if not sep or not key:
                raise PipelineError(f"--ppo takes KEY=VALUE, got '{item}'.")
            try:
                ppo[key] = json.loads(value)
            except ValueError:
                ppo[key] = value
        cfg = PipelineConfig(layouts=list(STUDY_LAYOUTS) if all_layouts else list(layout or []), protocol=protocol,
                             stages=tuple(stage) if stage else ("bc", "irl", "ppo"), strategies=strategies, baseline=baseline,
                             steps=steps, strategy_steps=strategy_steps, seed=seed, ppo_seeds=list(ppo_seed) if ppo_seed else None, eval_games=eval_games, eval_every=eval_every, ppo=ppo, together=together,
                             command="mesh train " + " ".join(shlex.quote(a) for a in sys.argv[2:]), out=library_out)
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
            test_ledger.record(invocation(ctx), checked, ["h_proxy"], cfg.layouts,
                               {"seed": seed, "ppo_seeds": list(ppo_seed or [seed])}, protocol=protocol,
                               eval_games=eval_games, eval_every=eval_every)
        doc = report.to_dict()
        if figure is not None:
            doc["figure"] = str(learning_curve_figure(protocol, cfg.layouts, figure))
        if as_json:
            typer.echo(json.dumps(doc, indent=2))
            return
        for res in report.results:
            m = res["metrics"]
            took = "cached" if res["skipped"] else f"{res['seconds']:.0f} s"
            line = f"{res['job']}: {took}"
            hp = m.get("h_proxy") if isinstance(m, dict) else None
            if hp and "reward_mean_p0" in hp:  # a PPO job's h_proxy games (a BC job's "h_proxy" is its model's fit)
                line += f"; h_proxy reward_mean {hp['reward_mean_p0']:.1f} / {hp['reward_mean_p1']:.1f}"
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
        where = f"new artefacts in {portable_path(output_root() / protocol)}" if made else "nothing new to train"
        typer.echo(f"took {report.seconds:.0f} s; {len(report.results) - made} of {len(report.results)} jobs taken "
                   f"from the library ({portable_path(pretrained_root())}); {where}")
