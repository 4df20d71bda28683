"""The study database's layout: SQLAlchemy Core tables, its schema version, and opening a database.

SQLite (WAL) by default, PostgreSQL (or any SQLAlchemy URL) when given. A database written with
another schema version is refused with one sentence instead of being read wrongly.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import sqlalchemy as sa
from sqlalchemy import event
from sqlalchemy.exc import ArgumentError, NoSuchModuleError, OperationalError

from mesh.study.errors import StudyDBError

meta = sa.MetaData()

# The database layout's version; bump it whenever a table or column changes. Databases written by
# another version are refused with one sentence instead of being read wrongly.
SCHEMA_VERSION = 2

schema_info = sa.Table(
    "schema_info", meta,
    sa.Column("key", sa.String(64), primary_key=True),
    sa.Column("value", sa.String(256), nullable=False),
)

server_runs = sa.Table(
    "server_runs", meta,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("started_at", sa.Float, nullable=False),
    sa.Column("mesh_version", sa.String(64), nullable=False),
    sa.Column("config", sa.Text, nullable=False),
    sa.Column("agent_hashes", sa.Text, nullable=False),
    # {layout as configured: the text of its .layout file}, so a study database is self-contained
    sa.Column("layouts", sa.Text, nullable=False, default="{}", server_default="{}"),
)

participants = sa.Table(
    "participants", meta,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("pid", sa.String(80), nullable=False, unique=True),
    sa.Column("token_hash", sa.String(64), nullable=False, index=True),
    sa.Column("number", sa.Integer, nullable=False),  # the counterbalancing slot
    sa.Column("condition", sa.Text, nullable=False),
    sa.Column("plan", sa.Text, nullable=False),
    sa.Column("condition_order", sa.Text, nullable=False),
    sa.Column("stage", sa.Integer, nullable=False, default=0),
    sa.Column("completed", sa.Boolean, nullable=False, default=False),
    sa.Column("flagged", sa.Boolean, nullable=False, default=False),
    sa.Column("slot_released", sa.Boolean, nullable=False, default=False),
    sa.Column("withdrawn", sa.Boolean, nullable=False, default=False),
    sa.Column("completion_code", sa.Text, nullable=False),
    sa.Column("study_id", sa.String(64), nullable=False, default=""),
    sa.Column("session_id", sa.String(64), nullable=False, default=""),
    sa.Column("created_at", sa.Float, nullable=False),
    sa.Column("updated_at", sa.Float, nullable=False),
    sa.Column("last_seen", sa.Float, nullable=False),
    sa.Column("completed_at", sa.Float),
    # set by `mesh study simulate` for its bots; reports on such data say so
    sa.Column("simulated", sa.Boolean, nullable=False, default=False, server_default=sa.false()),
    # why the session ended before its last stage ("lobby_timeout", "partner_left"); "" otherwise
    sa.Column("ended", sa.String(32), nullable=False, default="", server_default=""),
)

rounds = sa.Table(
    "rounds", meta,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("participant_id", sa.Integer, sa.ForeignKey("participants.id"), nullable=False, index=True),
    sa.Column("stage_index", sa.Integer, nullable=False),
    sa.Column("attempt", sa.Integer, nullable=False),
    sa.Column("kind", sa.String(16), nullable=False),
    # what the study config names (a layout may be a long file path): text of any length, as
    # SQLite stores it, so that PostgreSQL takes every config SQLite takes
    sa.Column("layout", sa.Text, nullable=False),
    sa.Column("agent", sa.Text, nullable=False),
    sa.Column("label", sa.Text, nullable=False),
    sa.Column("agent_index", sa.Integer, nullable=False),
    sa.Column("round_index", sa.Integer),
    sa.Column("layout_position", sa.Integer),
    sa.Column("run_id", sa.Integer),
    sa.Column("agent_hash", sa.String(64), nullable=False, default=""),
    sa.Column("status", sa.String(16), nullable=False),
    sa.Column("step_ms", sa.Float, nullable=False),
    sa.Column("started_at", sa.Float, nullable=False),
    sa.Column("finished_at", sa.Float),
    sa.Column("n_steps", sa.Integer),
    sa.Column("soups", sa.Integer),
    sa.Column("key_presses", sa.Integer),
    sa.Column("flagged", sa.Boolean),
    sa.Column("human_idle_s", sa.Float),
    sa.Column("robot_idle_s", sa.Float),
    sa.Column("concurrent_s", sa.Float),
    sa.Column("functional_delay_s", sa.Float),
    sa.Column("focus_losses", sa.Integer),
    sa.Column("focus_events", sa.Text),
    sa.Column("final_state", sa.Text),
    # human-human rounds (kind "pair"): the partner, and the round whose steps record the game (the
    # round of the participant playing chef 0; its own id there)
    sa.Column("partner_id", sa.Integer),
    sa.Column("pair_round_id", sa.Integer),
    # rounds on a layout with orders (mesh.env.orders): {"seer", "kinds", "value", "seed"} as JSON
    sa.Column("orders", sa.Text),
    sa.UniqueConstraint("participant_id", "stage_index", "attempt"),
)

steps = sa.Table(
    "steps", meta,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("round_id", sa.Integer, sa.ForeignKey("rounds.id"), nullable=False, index=True),
    sa.Column("t", sa.Integer, nullable=False),
    sa.Column("state", sa.Text, nullable=False),
    sa.Column("a0", sa.Integer, nullable=False),
    sa.Column("a1", sa.Integer, nullable=False),
    sa.Column("e0", sa.Integer, nullable=False),
    sa.Column("e1", sa.Integer, nullable=False),
    sa.Column("reward", sa.Float, nullable=False),
    sa.Column("keys", sa.Text, nullable=False),
    sa.Column("beliefs", sa.Text),
    sa.Column("server_ts", sa.Float, nullable=False),
    sa.Column("lateness_ms", sa.Float, nullable=False),
    # the order in force when the step began (rounds with orders; NULL otherwise)
    sa.Column("order_kind", sa.String(16)),
)

STEP_COLUMNS = tuple(c.name for c in steps.columns if c.name != "id")

# Columns added to the schema after its tables were first written (``simulated``; those of
# human-human studies; the orders), each nullable or with a server default: a database of this schema version
# without one gets it when opened (ALTER TABLE ... ADD COLUMN), so older study databases stay readable.
ADDED_COLUMNS: dict[str, tuple[str, ...]] = {"participants": ("simulated", "ended"),
                                             "rounds": ("partner_id", "pair_round_id", "orders"),
                                             "server_runs": ("layouts",), "steps": ("order_kind",)}

# Columns that once had a length limit (String(n)) and now hold text of any length: an existing
# database whose column still has the limit gets ALTER COLUMN ... TYPE TEXT when opened.
WIDENED_COLUMNS: dict[str, tuple[str, ...]] = {"rounds": ("layout", "agent", "label"),
                                               "participants": ("completion_code",)}

answers = sa.Table(
    "answers", meta,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("participant_id", sa.Integer, sa.ForeignKey("participants.id"), nullable=False, index=True),
    sa.Column("stage_index", sa.Integer, nullable=False),
    sa.Column("kind", sa.String(16), nullable=False),
    sa.Column("payload", sa.Text, nullable=False),
    sa.Column("created_at", sa.Float, nullable=False),
    sa.UniqueConstraint("participant_id", "stage_index"),
)


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8", "replace")).hexdigest()


def open_engine(url: str) -> sa.Engine:
    """A SQLAlchemy engine for ``url`` with the tables created; SQLite gets WAL mode."""
    try:
        eng = sa.create_engine(url, future=True)
    except NoSuchModuleError:
        raise StudyDBError(f"no SQLAlchemy driver for the database URL '{url}'.") from None
    except (ArgumentError, ValueError):
        raise StudyDBError(f"'{url}' is not a database URL (expected e.g. sqlite:///study.db or "
                           f"postgresql://user@host/db).") from None
    except ModuleNotFoundError as exc:
        raise StudyDBError(f"the database driver '{exc.name}' for '{url}' is not installed.") from None
    if eng.dialect.name == "sqlite":
        @event.listens_for(eng, "connect")
        def _pragmas(dbapi_conn, _record):  # noqa: ANN001
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.execute("PRAGMA busy_timeout=10000")
            cur.close()
    try:
        _check_schema(eng, url)
        meta.create_all(eng)
        with eng.begin() as c:
            if c.execute(sa.select(schema_info.c.value).where(schema_info.c.key == "schema_version")).first() is None:
                c.execute(schema_info.insert().values(key="schema_version", value=str(SCHEMA_VERSION)))
    except OperationalError as exc:
        raise StudyDBError(f"the database '{url}' cannot be opened ({str(exc.orig).strip()}).") from None
    return eng


def _check_schema(eng: sa.Engine, url: str) -> None:
    """Refuse a study database written with another schema version (or before versions existed)."""
    existing = set(sa.inspect(eng).get_table_names())
    study_tables = {t.name for t in meta.sorted_tables} - {"schema_info"}
    if not existing & study_tables:
        return  # a new database
    version = None
    if "schema_info" in existing:
        with eng.connect() as c:
            row = c.execute(sa.select(schema_info.c.value).where(schema_info.c.key == "schema_version")).first()
        version = row[0] if row else None
    if version != str(SCHEMA_VERSION):
        found = "no schema version (an older layout)" if version is None else f"schema version {version}"
        raise StudyDBError(f"the study database '{url}' has {found}; this mesh reads schema version "
                           f"{SCHEMA_VERSION}, so use the mesh version that wrote it or a new database.")
    _add_missing_columns(eng, existing)
    _widen_columns(eng, existing)
    insp = sa.inspect(eng)
    for table in meta.sorted_tables:
        if table.name in existing:
            have = {col["name"] for col in insp.get_columns(table.name)}
            missing = sorted({col.name for col in table.columns} - have)
            if missing:
                raise StudyDBError(f"the study database '{url}' lacks columns {missing} of table '{table.name}'; "
                                   f"it was not written by this mesh version.")


def _add_missing_columns(eng: sa.Engine, existing: set[str]) -> None:
    """Add the :data:`ADDED_COLUMNS` an existing database lacks (with their server defaults)."""
    insp = sa.inspect(eng)
    for name, cols in ADDED_COLUMNS.items():
        if name not in existing:
            continue
        have = {col["name"] for col in insp.get_columns(name)}
        for col in cols:
            if col not in have:
                ddl = sa.schema.CreateColumn(meta.tables[name].c[col]).compile(dialect=eng.dialect)
                with eng.begin() as c:
                    c.exec_driver_sql(f"ALTER TABLE {name} ADD COLUMN {ddl}")


def _widen_columns(eng: sa.Engine, existing: set[str]) -> None:
    """Lift the length limit of the :data:`WIDENED_COLUMNS` of an existing database (SQLite never
    enforced one)."""
    if eng.dialect.name == "sqlite":
        return
    insp = sa.inspect(eng)
    for name, cols in WIDENED_COLUMNS.items():
        if name not in existing:
            continue
        limited = {c["name"] for c in insp.get_columns(name) if getattr(c["type"], "length", None)}
        for col in cols:
            if col in limited:
                with eng.begin() as c:
                    c.exec_driver_sql(f"ALTER TABLE {name} ALTER COLUMN {col} TYPE TEXT")


def require_existing(url: str) -> None:
    """Raise StudyDBError when ``url`` names a SQLite file that does not exist (for export/analysis)."""
    try:
        u = sa.engine.make_url(url)
    except ArgumentError:
        raise StudyDBError(f"'{url}' is not a database URL (expected e.g. sqlite:///study.db).") from None
    if u.get_backend_name() == "sqlite" and u.database and u.database != ":memory:":
        if not Path(u.database).is_file():
            raise StudyDBError(f"the study database '{u.database}' does not exist.")
