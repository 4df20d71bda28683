"""Exports run at background priority: ``python -m mesh.study.priority MODULE`` lowers the process
(nice + BACKGROUND_NICE, not SCHED_IDLE, which starves on a busy host) before the module runs, and passes its arguments and exit status on."""

from __future__ import annotations

import os
import subprocess
import sys

from mesh.study.priority import BACKGROUND_NICE


def test_the_module_runs_at_background_priority(tmp_path):
    (tmp_path / "probe.py").write_text(
        "import os, sys\nprint(os.nice(0), getattr(os, 'sched_getscheduler', lambda _: 0)(0) == 0, sys.argv[1:])\n"
        "raise SystemExit(3)\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, "-m", "mesh.study.priority", "probe", "a", "b"], capture_output=True,
                       text=True, env=env, timeout=60)
    assert r.returncode == 3, r.stderr
    # lowered by BACKGROUND_NICE from the caller's value, and still SCHED_OTHER (0), never SCHED_IDLE
    assert r.stdout.strip() == f"{min(os.nice(0) + BACKGROUND_NICE, 19)} True ['a', 'b']"
    plain = subprocess.run([sys.executable, "-c", "import os; print(os.nice(0))"], capture_output=True, text=True)
    assert plain.stdout.strip() == str(os.nice(0))  # the lowering is the module's, not the test's
