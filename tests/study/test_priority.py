"""Exports run at background priority: ``python -m mesh.study.priority MODULE`` lowers the process
(nice 19, SCHED_IDLE on Linux) before the module runs, and passes its arguments and exit status on."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


@pytest.mark.skipif(not hasattr(os, "SCHED_IDLE"), reason="SCHED_IDLE is Linux's")
def test_the_module_runs_at_background_priority(tmp_path):
    (tmp_path / "probe.py").write_text(
        "import os, sys\nprint(os.nice(0), os.sched_getscheduler(0) == os.SCHED_IDLE, sys.argv[1:])\n"
        "raise SystemExit(3)\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, "-m", "mesh.study.priority", "probe", "a", "b"], capture_output=True,
                       text=True, env=env, timeout=60)
    assert r.returncode == 3, r.stderr
    assert r.stdout.strip() == "19 True ['a', 'b']"
    plain = subprocess.run([sys.executable, "-c", "import os; print(os.nice(0))"], capture_output=True, text=True)
    assert plain.stdout.strip() != "19"  # the lowering is the module's, not the test's
