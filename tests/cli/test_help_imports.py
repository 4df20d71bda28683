"""`mesh --help` and every `mesh <command> --help` import none of the heavy floors (each command's body
imports its work when it runs), and the commands are registered in one place, mesh.cli."""

from __future__ import annotations

import subprocess
import sys

import typer

from mesh.cli import app
from tests.cli.test_cli_errors import COMMANDS

HEAVY = ("torch", "numba", "sklearn", "numpy", "sqlalchemy", "pandas", "statsmodels", "starlette")


def _loaded_after(*command_lines: list[str]) -> set[str]:
    """The modules loaded after running each ``mesh ARGS`` (in one fresh interpreter, each must exit 0)."""
    code = ("import sys\nfrom mesh.cli import main\n"
            "for words in [a.split() for a in sys.argv[1:]]:\n"
            "    try:\n        main(words)\n    except SystemExit as done:\n"
            "        assert done.code in (0, None), (words, done.code)\n"
            "print(' '.join(sys.modules), file=sys.stderr)")
    done = subprocess.run([sys.executable, "-c", code, *(" ".join(c) for c in command_lines)],
                          capture_output=True, text=True, check=True)
    return set(done.stderr.split("\n")[-2].split())


def test_the_help_imports_no_heavy_package():
    loaded = _loaded_after(["--help"], ["train", "--help"])
    assert not {m.split(".")[0] for m in loaded} & set(HEAVY)
    assert "mesh.cli.train" in loaded and "mesh.learn.pipeline" not in loaded


def test_the_help_of_every_command_imports_none_of_its_work():
    # `mesh run NAME --help` imports that experiment's module to read its Config (tests/cli/test_run.py);
    # every other command's help, `mesh reproduce`'s included, imports none of its work
    paths = [path for path, _ in COMMANDS if path[0] != "run"]
    loaded = _loaded_after(*([*path, "--help"] for path in paths))
    assert len(paths) >= 20
    assert not {m.split(".")[0] for m in loaded} & set(HEAVY)
    # mesh.experiments (the table) and mesh.experiments.reproduce (the Config of `mesh reproduce`) are light
    assert {m for m in loaded if m.startswith("mesh.")} <= {m for m in loaded if m.startswith("mesh.cli")} | {
        "mesh.errors", "mesh.paths", "mesh.layout_names", "mesh.experiments", "mesh.experiments.reproduce"}


def test_a_command_that_runs_imports_its_work():
    loaded = _loaded_after(["ledger", "--json", "--file", "/dev/null"])
    assert "mesh.evaluate.test_ledger" in loaded and "torch" not in loaded


def test_every_group_lists_its_commands_by_their_docstrings():
    root = typer.main.get_command(app)
    assert list(root.list_commands(typer.core._click.Context(root)))[:4] == ["train", "evaluate", "reproduce", "ledger"]
    study = root.get_command(typer.core._click.Context(root), "study")
    for name in ("serve", "plan", "export", "analyze", "simulate"):
        command = study.get_command(typer.core._click.Context(study), name)
        assert command.help.split("\n\n")[0] == command.callback.__doc__.split("\n\n")[0], name


def test_a_bad_action_rule_is_refused_before_anything_heavy_loads():
    code = ("import sys\nfrom mesh.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit as done:\n"
            "    print(done.code, 'torch' in sys.modules, 'numba' in sys.modules, file=sys.stderr)")
    args = ["evaluate", "--agent", "bc_all", "--partner", "h_proxy", "--all", "--action-rule", "greedy"]
    done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, check=True)
    *message, last = done.stderr.splitlines()
    assert last == "2 False False" and len(message) == 1 and "'greedy' is not one of sample, argmax" in message[0]


def test_an_unknown_layout_is_refused_before_anything_heavy_loads():
    code = ("import sys\nfrom mesh.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit as done:\n"
            "    print(done.code, 'torch' in sys.modules, 'numba' in sys.modules, file=sys.stderr)")
    for args in (["evaluate", "--agent", "bc_all", "--partner", "h_proxy", "--layout", "nowhere"],
                 ["train", "--layout", "cramped_room", "--layout", "nowhere"],
                 ["train", "--layout", "simple"]):  # mesh train plans shipped and imported layouts only
        done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, check=True)
        *message, last = done.stderr.splitlines()
        assert last == "2 False False" and len(message) == 1, done.stderr
        assert message[0].startswith("error: Invalid value for '--layout': unknown layout '")


def test_the_layout_check_says_what_the_engine_says():
    import pytest

    from mesh.env.layout import load_layout
    from mesh.errors import LayoutError
    from mesh.layout_names import unknown_layout_message

    for name in ("cramped_room", "random0", "simple"):  # shipped and the 2019 aliases
        assert unknown_layout_message(name) is None and load_layout(name)
    with pytest.raises(LayoutError) as info:
        load_layout("nowhere")
    assert unknown_layout_message("nowhere") == str(info.value)
