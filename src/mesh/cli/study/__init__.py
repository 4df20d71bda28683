"""``mesh study``: serve the browser user study, export and analyse its data, simulate participants.

Each command is its own module whose body imports its work when it runs (``serve`` must refuse a
wrong --host within moments, ``analyze`` loads statsmodels); ``mesh study --help`` lists each by the
first line of its docstring.
"""

from __future__ import annotations

import typer

from mesh.cli.study import analyze, export, plan, serve, simulate

app = typer.Typer(no_args_is_help=True)
app.command("serve")(serve.serve)
app.command("plan")(plan.plan)
app.command("export")(export.export)
app.command("analyze")(analyze.analyze)
app.command("simulate")(simulate.simulate)
