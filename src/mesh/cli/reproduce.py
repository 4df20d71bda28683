"""``mesh reproduce``: data → strategies → library → evaluation, and the results report.

The reproduce experiment (:mod:`mesh.experiments.reproduce`) under a name of its own: the same
command as ``mesh run reproduce``, its options made once from the experiment's ``Config``.
"""

from __future__ import annotations

from mesh.cli.run import experiment_command

command = experiment_command("reproduce")

__all__ = ["command"]
