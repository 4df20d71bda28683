"""``mesh bench NAME``: the benchmarks of the checkout's benchmarks/ folder, listed from their docstrings
and run by their ``main`` (mesh.cli.bench)."""

from __future__ import annotations

import ast
import json
import subprocess
import sys

import pytest

import mesh.cli.bench as dispatch
from mesh.cli import main
from mesh.paths import repo_root

BENCHMARKS = ("engine", "evaluate", "study", "overcooked_ai_compat")


def _run(args: list[str], capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as stop:
        main(args)
    out, err = capsys.readouterr()
    return stop.value.code, out, err


def test_help_lists_each_benchmark_by_its_first_docstring_line(capsys):
    found = dispatch.available()
    assert set(BENCHMARKS) <= set(found)
    assert found["engine"].startswith("The engine:")
    code, out, _ = _run(["bench", "--help"], capsys)
    assert code == 0
    for name in BENCHMARKS:
        assert name in out


def test_listing_imports_no_benchmark():
    code = ("import sys\nfrom mesh.cli import main\ntry:\n    main(['bench', '--help'])\nexcept SystemExit:\n    pass\n"
            "print(' '.join(sys.modules), file=sys.stderr)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = done.stderr.split("\n")[-2].split()
    assert "mesh.cli.bench" in loaded and not [m for m in loaded if m.startswith("benchmarks")]
    assert "numpy" not in loaded


def test_only_modules_of_the_convention_are_benchmarks():
    scripts = {"script": 'def main():\n    pass\n\n\nif __name__ == "__main__":\n    main()\n',
               "no_main": '"""Helpers."""\ndef run():\n    pass\n',
               "good": '"""A bench."""\nimport typer\n\n\ndef main(n: int = typer.Option(3)):\n    pass\n'}
    assert [n for n, t in scripts.items() if dispatch._is_benchmark(ast.parse(t))] == ["good"]


def test_unknown_benchmark_names_the_available_ones_and_exits_2(capsys):
    code, out, err = _run(["bench", "no_such_bench"], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "'no_such_bench'" in err and all(name in err for name in BENCHMARKS)


def test_a_benchmarks_options_come_from_its_main(capsys):
    code, out, _ = _run(["bench", "engine", "--help"], capsys)
    assert code == 0 and "--install-jaxmarl" in out and "--seconds" in out
    code, _, err = _run(["bench", "engine", "--seconds", "abc"], capsys)
    assert code == 2 and "--seconds" in err and "mesh bench engine --help" in err


def test_a_small_engine_run(capsys):
    code, out, _ = _run(["bench", "engine", "--json", "--quick", "--no-overcooked-ai", "--no-jaxmarl",
                         "--layout", "cramped_room", "--seconds", "0.02"], capsys)
    assert code == 0
    rep = json.loads(out)
    assert list(rep["layouts"]) == ["cramped_room"] and rep["layouts"]["cramped_room"]["mesh"]["step_featurize_b256"] > 0


def test_without_a_checkout_one_sentence_and_exit_1(monkeypatch, capsys):
    assert repo_root() is not None  # the tests run from the checkout
    monkeypatch.setattr(dispatch, "repo_root", lambda: None)  # as an installed package sees it
    code, out, err = _run(["bench", "engine"], capsys)
    assert code == 1 and out == ""
    assert err.startswith("error: benchmarks run from a checkout of the repository") and err.count("\n") == 1
