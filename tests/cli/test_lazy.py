"""The command line's lazy edge (mesh.cli.lazy): listing loads no command, running one loads only it."""

from __future__ import annotations

import subprocess
import sys

import typer

from mesh.cli import COMMANDS, app
from mesh.cli.study import COMMANDS as STUDY_COMMANDS


def _loaded_after(args: list[str]) -> set[str]:
    """The mesh.cli modules loaded by ``mesh ARGS`` (run in a fresh interpreter)."""
    code = ("import sys\nfrom mesh.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            "print(' '.join(m for m in sys.modules if m.startswith('mesh.cli.')), file=sys.stderr)")
    done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, check=True)
    return set(done.stderr.split("\n")[-2].split())


def test_the_help_lists_every_command_without_loading_one():
    loaded = _loaded_after(["--help"])
    assert not loaded & {target.partition(":")[0] for target, _ in COMMANDS.values()}


def test_a_study_command_loads_only_its_own_module():
    loaded = _loaded_after(["study", "plan", "--help"])
    assert "mesh.cli.study.plan" in loaded
    assert not loaded & {"mesh.cli.study.serve", "mesh.cli.study.analyze", "mesh.cli.study.simulate", "mesh.cli.data"}


def test_the_study_table_lists_each_command_by_its_own_docstring():
    root = typer.main.get_command(app)
    group = root.get_command(typer.core._click.Context(root), "study")
    for name, (_, line) in STUDY_COMMANDS.items():
        command = group.get_command(typer.core._click.Context(group), name)
        assert command.help.split("\n\n")[0] == line, name


def test_help_of_every_command_imports_none_of_its_work():
    """`mesh <command> --help` loads only the command's signature (mesh.cli.lazy.call defers the rest)."""
    code = ("import sys\nfrom mesh.cli import main\n"
            "for words in [a.split() for a in sys.argv[1:]]:\n"
            "    try:\n        main([*words, '--help'])\n    except SystemExit as done:\n"
            "        assert done.code in (0, None), words\n"
            "print(' '.join(sys.modules), file=sys.stderr)")
    paths = [*COMMANDS, *(f"study {name}" for name in STUDY_COMMANDS),
             "data import", "data show", "strategies fit", "strategies assign", "bench engine", "bench evaluate"]
    done = subprocess.run([sys.executable, "-c", code, *paths], capture_output=True, text=True, check=True)
    loaded = set(done.stderr.split("\n")[-2].split())
    assert "torch" not in loaded and "numpy" not in loaded and "sqlalchemy" not in loaded
    assert "mesh.cli.evaluate" in loaded and "mesh.cli.study.serve" in loaded  # the signatures were read
    # mesh.experiments: the table of experiments `mesh run --help` lists (it imports none of them);
    # mesh.paths (standard library only) tells `mesh bench` where the checkout's benchmarks/ are
    work = {m for m in loaded if m.startswith("mesh.") and not m.startswith("mesh.cli")
            and m not in ("mesh.errors", "mesh.experiments", "mesh.paths")}
    assert not work and not {m for m in loaded if m.startswith("mesh.cli.actions.")}


def test_evaluate_help_does_not_import_torch():
    done = subprocess.run([sys.executable, "-c", "import sys\nfrom mesh.cli import main\ntry:\n"
                           "    main(['evaluate', '--help'])\nexcept SystemExit:\n    pass\n"
                           "print('torch' in sys.modules, file=sys.stderr)"], capture_output=True, text=True, check=True)
    assert "Usage: mesh evaluate" in done.stdout and done.stderr.split("\n")[-2] == "False"
