"""The experiments wing: the paper's and the project's experiments, run by ``mesh run NAME [options]``.

The library (env, data, strategy, policies, agents, rollouts, learn, evaluate, study, analysis) is
what a user builds on; an experiment is a run of it that made a shipped result. Nothing in the
library imports this package; an experiment reaches into the library only through its public
hooks.

The convention, one experiment at a time:

* **One module per experiment** under ``mesh.experiments`` (a small subpackage when it is big, e.g.
  ``mesh.experiments.ground_truth``, whose non-experiment modules hold what its experiments
  share). The module's docstring starts with one line saying what the experiment does; that
  line is also its entry in :data:`EXPERIMENTS`.
* The module defines **``Config``**, a dataclass of the experiment's options, and
  **``main(config: Config) -> int``**, which runs it (0 on success). A caller in Python runs
  ``main(Config(layout=["cramped_room"], ...))``; the command line builds the same ``Config``.
* **Options are written once, in ``Config``.** ``mesh run NAME`` makes one option per field:
  ``field_name`` → ``--field-name``; its type from the annotation (``int``, ``float``, ``str``,
  ``Path``, ``Literal[...]`` as a choice, ``tuple[float, float]`` as an option taking two values,
  ``X | None`` optional); ``list[X]`` a repeatable option (``--layout a --layout b``); ``bool`` a
  flag (``--flag`` when the default is False, ``--no-flag`` when it is True); a field without a
  default is a required option; its help is ``field(metadata={"help": "..."})``.
* **Bad values** are one sentence: ``Config.__post_init__`` raises :class:`ConfigError`, which
  ``mesh run`` prints and exits with status 2, as any usage error; other errors a user can cause
  raise :class:`mesh.errors.MeshError` (status 1).
* **The recorded command.** Where an experiment writes what made a result (a manifest, the test
  ledger), it records :func:`command_line` of its name and config: ``mesh run NAME`` with every
  option whose value is not the default, in field order.
* **Registration.** The experiment's line in :data:`EXPERIMENTS` (name → module, one line).
  Modules are imported only when their experiment runs or shows its own help, so ``mesh run
  --help`` imports none. Agents, partners and rewards an experiment brings are registered
  through the library's public hooks only: entry points in ``pyproject.toml`` (group
  ``mesh.agents``, loaded by :mod:`mesh.agents.registry`; group ``mesh.rewards``, loaded by
  :mod:`mesh.learn.shaping`) naming modules of this package, and the hooks themselves
  (:func:`mesh.agents.registry.register`, :func:`mesh.learn.shaping.register_reward_kind`).
  ``tests/experiments/test_wing.py`` checks both rules.
"""

from __future__ import annotations

import dataclasses
import importlib
import shlex
from types import ModuleType
from typing import Any

from mesh.errors import MeshError

# name -> (module, the first line of its docstring), sorted by name; `mesh run --help` lists them.
EXPERIMENTS: dict[str, tuple[str, str]] = {
    "bc-models": ("mesh.experiments.bc_models",
                  "Train a layout's BC models (bc_all, h_proxy, bc_<k>) into a library, with other BC settings if asked."),
    "ground-truth": ("mesh.experiments.ground_truth.pool",
                     "Train the ground-truth partner pool of every layout and the responses that answer it."),
    "ground-truth-eval": ("mesh.experiments.ground_truth.evaluation",
                          "Validate MESH on partners whose style is known: recogniser, agents, verdicts."),
    "ground-truth-recipe": ("mesh.experiments.ground_truth.recipe",
                            "Compare the responses of two fine-tuning recipes on the validation partners."),
    "ground-truth-why": ("mesh.experiments.ground_truth.why",
                         "Why matching gains little on a ground-truth pool: separability, recognisers, cross-play."),
    "hidden-eval": ("mesh.experiments.hidden.evaluation",
                    "Evaluate the hidden-order testbed: cross-play, MESH from data against every control, reveal times."),
    "hidden-train": ("mesh.experiments.hidden.train",
                     "Train the testbed's cooks: a response per convention and the two generalists, for either family."),
    "irl-rewards": ("mesh.experiments.irl_rewards",
                    "Fit the MaxEnt IRL rewards θ_k of every strategy of a layout (irl_theta.json), outside the pipeline."),
    "library-report": ("mesh.experiments.library_report",
                       "Print the Markdown tables of the pretrained library, read from its manifests (for docs/policies.md)."),
    "matching-report": ("mesh.experiments.matching_report",
                        "Write the people section of the results from saved numbers: identification with κ, the per-layout verdict."),
    "paired": ("mesh.experiments.paired",
               "Print the paired population table of two saved ``mesh evaluate --partner h_population --json`` outputs."),
    "popgen": ("mesh.experiments.popgen",
               "Fine-tune the baseline with the train-split chefs (popgen) or bc_all (the control baseline+1M)."),
    "rekey-library": ("mesh.experiments.rekey_library",
                      "Carry the library's PPO manifests over to the current job-key scheme without retraining (a migration)."),
    "reproduce": ("mesh.experiments.reproduce",
                  "Reproduce the results end to end: data → strategies → library → evaluation, and the results report."),
    "select-adaptive": ("mesh.experiments.select_adaptive",
                        "Choose MESH-adapt's configuration on a validation split of the train teams (never the test split)."),
    "strategy-report": ("mesh.experiments.strategy_report",
                        "Print Markdown summaries of saved strategy results and of the synthetic recovery check (docs/strategies.md)."),
    "synthetic-analysis": ("mesh.experiments.synthetic_analysis",
                           "Analyse a paper-like synthetic study (no database needed): the report, its tables and figures."),
}


class ConfigError(MeshError):
    """An experiment's option has a value it cannot run with (``mesh run`` exits with status 2)."""


class UnknownExperimentError(MeshError):
    """No experiment has that name."""


def experiment(name: str) -> ModuleType:
    """The module of experiment ``name`` (imported now): its ``Config`` and ``main``."""
    if name not in EXPERIMENTS:
        raise UnknownExperimentError(f"unknown experiment '{name}'; known: {', '.join(EXPERIMENTS)}.")
    return importlib.import_module(EXPERIMENTS[name][0])


def _words(option: str, value: Any, default: Any) -> list[str]:
    if isinstance(value, bool):
        return [option] if value and not default else [f"--no-{option[2:]}"] if default and not value else []
    if isinstance(value, list):
        return [w for v in value for w in (option, str(v))]
    if isinstance(value, tuple):
        return [option, *(f"{v:g}" if isinstance(v, float) else str(v) for v in value)]
    return [option, f"{value:g}" if isinstance(value, float) else str(value)]


def command_line(name: str, config: Any) -> str:
    """``mesh run NAME --option value ...``: the command that runs ``config``, every field whose value
    differs from its default (fields without one always) in field order, shell-quoted."""
    words = ["mesh", "run", name]
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = dataclasses.MISSING
        if value == default or value is None:
            continue
        words += _words("--" + f.name.replace("_", "-"), value, None if default is dataclasses.MISSING else default)
    return shlex.join(words)


__all__ = ["EXPERIMENTS", "ConfigError", "UnknownExperimentError", "command_line", "experiment"]
