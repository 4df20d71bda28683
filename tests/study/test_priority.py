"""Exports run at background priority: :func:`mesh.study.priority.background_command` starts a child that
lowers itself (nice + BACKGROUND_NICE, not SCHED_IDLE, which starves on a busy host) before the module
is imported, then runs the module's ``main(args)`` and exits with its status."""

from __future__ import annotations

import os
import subprocess
import sys

from mesh.study.priority import BACKGROUND_NICE, background_command


def test_the_module_runs_at_background_priority(tmp_path):
    (tmp_path / "probe.py").write_text(
        "import os, sys\n"
        "NICE = os.nice(0)  # at import: the priority is already lowered before the module loads\n"
        "def main(args):\n"
        "    print(NICE, getattr(os, 'sched_getscheduler', lambda _: 0)(0) == 0, args)\n"
        "    return 3\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run(background_command("probe", "a", "b"), capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 3, r.stderr
    # lowered by BACKGROUND_NICE from the caller's value, and still SCHED_OTHER (0), never SCHED_IDLE
    assert r.stdout.strip() == f"{min(os.nice(0) + BACKGROUND_NICE, 19)} True ['a', 'b']"
    plain = subprocess.run([sys.executable, "-c", "import os; print(os.nice(0))"], capture_output=True, text=True)
    assert plain.stdout.strip() == str(os.nice(0))  # the lowering is the child's, not the test's
