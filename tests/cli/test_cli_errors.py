"""Every error a user can type ends in one line: usage errors exit 2, unwritable outputs exit 1 at once."""

from __future__ import annotations

import ast
import importlib
import re
import subprocess
import sys
import typing
from pathlib import Path

import pytest
import typer

import mesh.cli
from mesh.cli import app, main


def _leaf_commands() -> list[tuple[list[str], object]]:
    """(words after ``mesh``, click command) of every command of the CLI, found from the app itself."""
    out = []

    def walk(command, path):
        if not isinstance(command, typer.core.TyperGroup):
            out.append((path, command))
            return
        ctx = typer.core._click.Context(command)
        for name in sorted(command.list_commands(ctx)):
            walk(command.get_command(ctx, name), [*path, name])

    walk(typer.main.get_command(app), [])
    return out


COMMANDS = _leaf_commands()


def _is_number(param) -> bool:
    annotation = param.type_descriptor.annotation  # typer 0.29's options keep their Python type here
    return bool({int, float} & {annotation, *typing.get_args(annotation)})


def _bad_value(command) -> tuple[list[str], str]:
    """Arguments with a bad value for one option of ``command``, and that option's name."""
    options = [p for p in command.params if getattr(p, "opts", None) and p.opts[0].startswith("--")
               and p.opts[0] not in ("--help",)]
    for p in options:  # a number option given a word
        if not p.is_flag and _is_number(p):
            return [p.opts[0], "abc"], p.opts[0]
    for p in options:  # a flag given a value
        if p.is_flag:
            return [f"{p.opts[0]}=abc"], p.opts[0]
    p = next(p for p in options if not p.is_flag)  # an option left without its value
    return [p.opts[0]], p.opts[0]


def _run(args: list[str], capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as stop:
        main(args)
    out, err = capsys.readouterr()
    return stop.value.code, out, err


def test_every_command_is_covered():
    names = {" ".join(p) for p, _ in COMMANDS}
    assert {"data list", "data show", "strategies fit", "train", "evaluate", "study serve", "bench engine",
            "reproduce"} <= names


@pytest.mark.parametrize("path", [p for p, _ in COMMANDS], ids=[" ".join(p) for p, _ in COMMANDS])
def test_unknown_option_and_bad_value_are_one_line_usage_errors(path, capsys):
    command = dict((tuple(p), c) for p, c in COMMANDS)[tuple(path)]
    code, out, err = _run([*path, "--no-such-option"], capsys)
    assert code == 2 and out == "" and "Traceback" not in err
    assert err == f"error: No such option: --no-such-option. Try 'mesh {' '.join(path)} --help' for help.\n"
    args, option = _bad_value(command)
    code, out, err = _run([*path, *args], capsys)
    assert code == 2 and out == "" and "Traceback" not in err, err
    assert err.count("\n") == 1 and err.startswith("error: ") and option in err
    assert err.rstrip().endswith(f"Try 'mesh {' '.join(path)} --help' for help.")


@pytest.mark.parametrize("args, message", [
    (["data", "shwo"], "error: No such command 'shwo'. Did you mean 'show'? Try 'mesh data --help' for help."),
    (["evaluate", "--agent", "bc_all", "--partner", "h_proxy", "--all", "--games", "-5"],
     "error: Invalid value for '--games'"),
    (["evaluate", "--partner", "h_proxy", "--all"], "error: Missing option '--agent'. Try 'mesh evaluate --help'"),
    (["data", "show"], "error: Missing argument 'trial_id'. Try 'mesh data show --help' for help."),
    (["train", "--workers"], "error: Option '--workers' requires an argument. Try 'mesh train --help' for help."),
    (["evaluate", "--agent", "bc_all", "--partner", "h_proxy", "--all", "--action-rule", "greedy"],
     "error: Invalid value for '--action-rule': 'greedy' is not one of sample, argmax. Try 'mesh evaluate --help'"),
])
def test_named_usage_errors(args, message, capsys):
    code, out, err = _run(args, capsys)
    assert code == 2 and err.startswith(message) and err.count("\n") == 1 and out == ""


def test_version_and_help(capsys):
    from mesh import __version__

    code, out, err = _run(["--version"], capsys)
    assert code == 0 and out == f"mesh {__version__}\n" and err == ""
    code, out, _ = _run(["--help"], capsys)
    assert code == 0 and "--version" in out and "strategies" in out
    code, out, err = _run([], capsys)  # no command: the help, as click does (status 2)
    assert code == 2 and "Usage: mesh" in out and "Traceback" not in err


def test_console_script_prints_one_line_and_exits_2():
    r = subprocess.run([sys.executable, "-m", "mesh", "data", "list", "--no-such-option"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    *before, last = r.stderr.splitlines()
    assert last == "error: No such option: --no-such-option. Try 'mesh data list --help' for help."
    # on a busy machine the command group's loading may report progress first (a line every 10 s)
    assert all(re.fullmatch(r"loading mesh .+: after \d+ s", line) for line in before), before


def _work_modules() -> list[str]:
    """Every mesh module that a module of mesh.cli imports (its bodies' imports included)."""
    found = set()
    for path in Path(mesh.cli.__file__).parent.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mesh."):
                found.add(node.module)
            elif isinstance(node, ast.Import):
                found.update(a.name for a in node.names if a.name.startswith("mesh."))
    return sorted(found)


def _forbid(monkeypatch, target: str) -> None:
    def fail(*a, **k):
        raise AssertionError(f"{target} ran although the output path cannot be written")

    # A command's body imports its work when it runs, and the modules it imports bind such functions by
    # name. Import them all first, with the real function, then patch every binding: a module first
    # imported while the patch is on would keep `fail` after the test (and break later tests).
    for module in _work_modules():
        importlib.import_module(module)
    module, attr = target.rsplit(".", 1)
    original = getattr(importlib.import_module(module), attr)
    for mod in [m for name, m in sys.modules.items() if name.startswith("mesh") and m is not None]:
        for name, value in list(vars(mod).items()):
            if value is original:
                monkeypatch.setattr(mod, name, fail)


@pytest.mark.parametrize("args, forbidden", [
    (["data", "subtasks", "--out", "{bad}/subtasks.csv"], "mesh.data.subtasks.subtask_table"),
    (["data", "show", "cramped_room-train-0", "--png", "{bad}/s.png"], "mesh.data.trials.find_trial"),
    (["data", "show", "cramped_room-train-0", "--gif", "{bad}/s.gif"], "mesh.data.trials.find_trial"),
    (["strategies", "fit", "--layout", "cramped_room", "--out", "{bad}/strategies"],
     "mesh.strategy.batch.trial_sources"),
    (["train", "--layout", "cramped_room", "--figure", "{bad}/curves.png"], "mesh.learn.executors.make_executor"),
    (["reproduce", "--layout", "cramped_room", "--out", "{bad}/r.md"], "mesh.experiments.reproduce.report.run"),
    (["reproduce", "--layout", "cramped_room", "--figures", "{bad}/figs"], "mesh.experiments.reproduce.report.run"),
    (["study", "export", "--db", "sqlite:///{db}", "--out", "{bad}/export"], "mesh.study.export.export"),
    (["study", "analyze", "--db", "sqlite:///{db}", "--out", "{bad}/analysis"], "mesh.analysis.report.analyze_db"),
    (["study", "simulate", "--participants", "1", "--db", "sqlite:///{bad}/s.db"], "mesh.study.simulate.simulate"),
    (["study", "serve", "--port", "0", "--db", "sqlite:///{bad}/s.db"], "mesh.study.server.warm_up"),
])
def test_unwritable_outputs_fail_before_any_work(args, forbidden, tmp_path, tmp_path_factory, monkeypatch, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    db = tmp_path_factory.mktemp("db") / "study.db"  # a database that exists, whatever the user's cache holds
    db.touch()
    _forbid(monkeypatch, forbidden)
    code, out, err = _run([a.replace("{bad}", str(blocker)).replace("{db}", str(db)) for a in args], capsys)
    assert code == 1 and "Traceback" not in err and err.count("\n") == 1, err
    assert err.startswith("error: ") and f"{blocker} is a file, not a folder." in err
    assert blocker.read_text() == "not a folder" and sorted(tmp_path.iterdir()) == [blocker]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc is Linux's")
def test_strategies_fit_into_proc_fails_at_once(monkeypatch, capsys):
    _forbid(monkeypatch, "mesh.strategy.batch.trial_sources")
    code, _, err = _run(["strategies", "fit", "--layout", "cramped_room", "--out", "/proc/x"], capsys)
    assert code == 1 and err.startswith("error: --out /proc/x cannot be written: /proc does not accept new files")


def test_output_checks_accept_new_and_existing_paths(tmp_path):
    from mesh.cli.outputs import check_output
    from mesh.errors import MeshError

    assert check_output(tmp_path / "new" / "deeper" / "x.csv", "--out") == tmp_path / "new" / "deeper" / "x.csv"
    assert not (tmp_path / "new").exists()  # checking creates nothing
    assert check_output(tmp_path, "--out", kind="dir") == tmp_path
    assert check_output(None, "--out") is None
    with pytest.raises(MeshError, match="is a folder; give a file name"):
        check_output(tmp_path, "--png")
