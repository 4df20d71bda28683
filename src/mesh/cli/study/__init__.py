"""``mesh study``: serve the browser user study, export and analyse its data, simulate participants.

Each command lives in its own module, imported only when it runs (:mod:`mesh.cli.lazy`): their
weights differ (``serve`` must refuse a wrong --host within moments, ``analyze`` loads statsmodels).
"""

from __future__ import annotations

import typer

from mesh.cli.lazy import lazy_group

# name -> (module:command, the first line of its docstring, which `mesh study --help` lists)
COMMANDS = {
    "serve": ("mesh.cli.study.serve:serve", "Run the study server (participants at /?pid=..., researchers at "
              "/admin, logging in with the admin token)."),
    "plan": ("mesh.cli.study.plan:plan", "The counterbalancing plan: every participant's rounds and how "
             "balanced each cell is."),
    "export": ("mesh.cli.study.export:export", "Write every table as CSV and Parquet, and the played rounds "
               "as a trial store (trials.npz)."),
    "analyze": ("mesh.cli.study.analyze:analyze", "The paper's analysis of the study data (exclusions, "
                "ANOVAs, preferences, fluency)."),
    "simulate": ("mesh.cli.study.simulate:simulate", "Simulated participants through the real server protocol "
                 "(bots over HTTP and WebSocket)."),
}

app = typer.Typer(no_args_is_help=True, cls=lazy_group(COMMANDS, help_from_table=False))
