"""``mesh study``: serve the browser user study, export and analyse its data, simulate participants."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer

from mesh.cli.options import choice
from mesh.cli.progress import progress, quiet_for

app = typer.Typer(no_args_is_help=True)

DB_HELP = "Database URL (default: the config's, else $MESH_CACHE/study/study.db)."


@app.command()
def serve(
    config: Path | None = typer.Option(None, "--config", help="study.toml (default: the shipped one)."),
    db: str | None = typer.Option(None, "--db", help=DB_HELP),
    host: str = typer.Option("127.0.0.1", help="Interface to bind (127.0.0.1 unless told otherwise)."),
    port: int = typer.Option(8000, min=0, max=65535, help="TCP port (0: any free port)."),
) -> None:
    """Run the study server (participants at /?pid=..., researchers at /admin, logging in with the admin token).

    The address is bound first, so a wrong --host or a busy --port fails at once; the URL (with the
    port that --port 0 chose) is printed on stdout once the server answers, after its agents are built.
    """
    from mesh.study.runner import bind_socket, socket_url

    sock = bind_socket(host, port)  # a wrong host or a busy port: one sentence, before anything slow
    with sock:
        with progress("reading the study's configuration and opening its database"):
            from mesh.cli.outputs import check_database
            from mesh.study.config import load_config
            from mesh.study.locations import default_study_db
            from mesh.study.schema import open_engine

            cfg = load_config(config)
            from mesh.study.admin_auth import check_admin_token

            check_admin_token(cfg.resolved_admin_token())  # a weak token: one sentence, before anything slow
            url = db or cfg.db or default_study_db()
            check_database(url)
            open_engine(url).dispose()  # a bad URL fails here, in one sentence

        def listening() -> None:
            typer.echo(f"mesh study: serving on {socket_url(sock)} (database {url}, {len(cfg.layouts)} layouts, "
                       f"agents {', '.join(cfg.agents)}, {cfg.step_ms:g} ms steps)")
            sys.stdout.flush()

        with progress("starting the study server"):
            from mesh.study.serving import serve_on
        serve_on(sock, cfg, url, on_listening=listening, status=progress)


@app.command()
def plan(
    participants: int = typer.Option(..., "--participants", min=1, max=100_000, help="Participants (slots 0..N-1)."),
    config: Path | None = typer.Option(None, "--config", help="study.toml (default: the shipped one)."),
    as_json: bool = typer.Option(False, "--json", help="Print every participant's rounds and the cell counts as JSON."),
) -> None:
    """The counterbalancing plan: every participant's rounds and how balanced each cell is."""
    with progress("planning the rounds", quiet=quiet_for(as_json)):
        from mesh.study.config import load_config
        from mesh.study.design import plan_report

        rep = plan_report(load_config(config), participants)
    if as_json:
        typer.echo(json.dumps(rep))
        return
    typer.echo(f"{participants} participants, blocks of {rep['block_size']} ({rep['complete_blocks']} complete):")
    for fam, ok in rep["balanced"].items():
        vals = rep["counts"][fam].values()
        typer.echo(f"  {fam}: {'balanced' if ok else 'unbalanced'} ({len(rep['counts'][fam])} cells, "
                   f"counts {min(vals)}..{max(vals)})")
    near = rep["nearest_balanced"]
    if not all(rep["balanced"].values()):
        sizes = [str(n) for n in (near["below"], near["above"]) if n is not None]
        typer.echo(f"{participants} participants cannot be balanced with these crossings; the nearest balanced "
                   f"{'sizes are' if len(sizes) > 1 else 'size is'} {' and '.join(sizes)} "
                   f"(blocks of {rep['block_size']}).")


@app.command()
def export(
    db: str | None = typer.Option(None, "--db", help="Database URL (default: $MESH_CACHE/study/study.db, "
                                  "where mesh study serve stores)."),
    out: Path = typer.Option(..., "--out", help="Folder for the CSV/Parquet tables and trials.npz."),
    priority: str = typer.Option("background", "--priority", callback=choice("background", "normal"),
                                 help="background (nice 19, SCHED_IDLE: a running study's games come first) "
                                      "or normal."),
) -> None:
    """Write every table as CSV and Parquet, and the played rounds as a trial store (trials.npz)."""
    from mesh.cli.outputs import check_output
    from mesh.study.locations import default_study_db

    check_output(out, "--out", kind="dir")
    db = db or default_study_db()
    with progress(f"exporting {db}"):
        from mesh.study.export import export as run
        from mesh.study.priority import background_priority

        if priority == "background":
            background_priority()
        counts = run(db, out)
    typer.echo(json.dumps(counts))


@app.command()
def analyze(
    db: str | None = typer.Option(None, "--db", help="Database URL (default: $MESH_CACHE/study/study.db, "
                                  "where mesh study serve stores)."),
    out: Path = typer.Option(Path("study-analysis"), "--out", help="Folder for the report."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    alpha: float = typer.Option(0.05, "--alpha", help="Significance level."),
    gg: str = typer.Option("mauchly", "--gg", help="Greenhouse-Geisser correction: mauchly (where Mauchly's "
                           "test rejects sphericity, the paper's), always or never."),
    mauchly: str = typer.Option("second-order", "--mauchly", help="Mauchly's chi-square approximation: "
                                "second-order (R's mauchly.test) or first-order (SPSS)."),
    key_press_stat: str = typer.Option("mean", "--key-press-stat", help="The 3-SD key-press outlier rule on each "
                                       "participant's mean key presses per round, or their total."),
    eta_squared: str = typer.Option("partial", "--eta-squared", help="The eta squared report.md prints: partial "
                                    "(the paper's), generalized or classical (all three are in the JSON/CSV)."),
    config: Path | None = typer.Option(None, "--config", help="The study.toml the data were collected with: "
                                       "its digest goes into the report's provenance."),
    include_out_of_design: bool = typer.Option(False, "--include-out-of-design", help="Also analyse finishers "
                                               "who do not own a counterbalancing slot (listed either way)."),
) -> None:
    """The paper's analysis of the study data (exclusions, ANOVAs, preferences, fluency)."""
    from mesh.cli.outputs import check_output

    check_output(out, "--out", kind="dir")
    try:
        with progress("loading the analysis", quiet=quiet_for(as_json)):
            from mesh.analysis.options import AnalysisOptions
            from mesh.analysis.report import analyze_db
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("mesh.analysis"):
            typer.echo("error: the analysis module (mesh.analysis.report) is not installed yet.", err=True)
            raise typer.Exit(1) from None
        raise
    from mesh.errors import MeshError

    try:
        options = AnalysisOptions(alpha=alpha, gg=gg, mauchly=mauchly, key_press_stat=key_press_stat,
                                  eta_squared=eta_squared, include_out_of_design=include_out_of_design)
    except MeshError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    digests = {}
    if config is not None:
        if not config.is_file():
            typer.echo(f"error: the study config '{config}' does not exist.", err=True)
            raise typer.Exit(2)
        from mesh.provenance import file_digest

        digests["study_config"] = file_digest(config)
    from mesh.study.locations import default_study_db

    db = db or default_study_db()
    with progress(f"analysing {db}", quiet=quiet_for(as_json)):
        result = analyze_db(db, out, options=options, digests=digests)
    if as_json:
        typer.echo(json.dumps(result, default=str))
    else:
        bal = result.get("balance")
        if bal is not None:
            off = [f for f, ok in bal["balanced"].items() if not ok]
            typer.echo(f"{bal['participants']} participants analysed: "
                       + ("balanced in every cell family" if not off else "unbalanced in " + ", ".join(off)))
        if result.get("out_of_design"):
            typer.echo(f"{len(result['out_of_design'])} finisher(s) without a slot of their own not analysed "
                       f"(--include-out-of-design adds them): {', '.join(result['out_of_design'])}")
        typer.echo(f"analysis written to {out}")


@app.command()
def simulate(
    participants: int = typer.Option(30, "--participants", min=1, max=2000, help="Simulated participants."),
    db: str | None = typer.Option(None, "--db", help="Database URL to fill: a new one, or one holding only "
                                  "simulated participants (default: a new database in "
                                  "$MESH_CACHE/study/simulated/, never a study's)."),
    effect: float = typer.Option(0.5, "--effect", help="Likert points (and preference bias) for the favoured agent."),
    favoured: str | None = typer.Option(None, help="The favoured agent (default: the config's first)."),
    seed: int = typer.Option(0, "--seed"),
    config: Path | None = typer.Option(None, "--config", help="study.toml (layouts, agents)."),
    step_ms: float | None = typer.Option(None, "--step-ms", min=5.0, max=5000.0,
                                         help="Step length stored for the simulated rounds (default: the "
                                              "config's; rounds keep their step count). The simulation runs in "
                                              "lockstep, so it never changes what the bots play."),
    concurrency: int = typer.Option(10, min=1, max=100, help="Participants playing at once."),
    mode: str | None = typer.Option(None, "--mode", help="Override the config's mode: human-agent, human-human "
                                    "(bots paired in the lobby play together) or mixed."),
    layout: list[str] | None = typer.Option(None, "--layout", help="Layout (name or .layout file) of the mode's "
                                            "rounds (repeatable; default: the config's)."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Simulated participants through the real server protocol (bots over HTTP and WebSocket)."""
    from mesh.cli.outputs import check_database
    from mesh.paths import portable_path
    from mesh.study.locations import new_simulation_db

    shown = db
    if db is None:
        db = new_simulation_db(seed)
        shown = "sqlite:///" + portable_path(db.removeprefix("sqlite:///"))  # $MESH_CACHE/study/simulated/...
    check_database(db)
    with progress(f"simulating {participants} participants", quiet=quiet_for(as_json)):
        from mesh.study.simulate import simulate as run

        res = run(participants, db, config=str(config) if config else None, effect=effect, favoured=favoured,
                  seed=seed, step_ms=step_ms, concurrency=concurrency, mode=mode,
                  layouts=[str(Path(x).resolve()) if x.endswith(".layout") else x for x in layout or []])
    zero = res["zero_soup_rounds"]
    typer.echo(json.dumps(res) if as_json else
               f"{res['completed']}/{res['participants']} simulated participants completed "
               f"({res['rounds']} rounds, {zero} without a soup) in {res['seconds']} s into {shown}")
    if zero:
        first = res["zero_soup_examples"][0]
        typer.echo(f"warning: {zero} of {res['rounds']} simulated rounds served no soup (the first: "
                   f"{first['participant']} on {first['layout']}); such games give strategy fits few subtask "
                   f"events (mesh strategies fit --skip-bad-teams leaves those teams out).", err=True)
    if res["completed"] < res["participants"]:
        raise typer.Exit(1)
