"""A sweep's results in one SQLite file: written as each trial finishes, resumable, shared.

Schema (``SCHEMA``)::

    trials(id INTEGER PRIMARY KEY,
           configuration TEXT, settings TEXT,            -- the label and repr(prototype)
           params TEXT,                                  -- JSON: {name: repr(value)} of get_params()
           domain TEXT, state_dependent INTEGER, domain_repr TEXT,
           seed TEXT, duration REAL,
           sensor_floor REAL, action_floor REAL,
           fit_seconds REAL, trial_seconds REAL, n_observations INTEGER,
           success INTEGER, reason TEXT, finished_at TEXT,
           family TEXT,                                  -- a random machine's sensor family ('' otherwise)
           sensor_oracle_error REAL, action_oracle_error REAL,
           sensor_oracle_ratio REAL, action_oracle_ratio REAL,   -- the final models' (inf kept)
           oracle_reason TEXT,                           -- why a trial has no oracle ('' when it has)
           UNIQUE(configuration, settings, domain, state_dependent, domain_repr, seed, duration))
    snapshots(trial_id INTEGER REFERENCES trials(id), snapshot INTEGER, final INTEGER,
              t REAL, sensor_error REAL, action_error REAL, scale_consistency REAL, success INTEGER,
              PRIMARY KEY(trial_id, snapshot))
    meta(key TEXT PRIMARY KEY, value TEXT)

A trial is its ``trials`` row and its ``snapshots`` rows (the final models
last, ``final = 1``), written in one transaction, so a killed sweep loses no
finished trial and leaves no half-written one. The UNIQUE key makes a
second write of a finished trial a no-op (``INSERT OR IGNORE``), so two
sweeps may share a file: it is opened in WAL mode with a busy timeout, and
each write is a short ``BEGIN IMMEDIATE`` transaction. Non-finite errors are
stored as NULL (NaN when read back), except the oracle ratios, where inf (a
learned model that is not finite) is kept: a quantile over trials counts it.

The columns after ``finished_at`` (``ADDED_TRIAL_COLUMNS``) came with the
oracle ratios; a store written before them is given them when opened (NULL
for its trials), and a trial written without them stores NULL.
"""

from __future__ import annotations

import datetime
import math
import sqlite3
import time
from pathlib import Path

__all__ = ["ResultStore", "StoreError", "SCHEMA", "KEY_COLUMNS", "ADDED_TRIAL_COLUMNS"]


class StoreError(sqlite3.DatabaseError, ValueError):
    """A results store that cannot be opened or used: not an SQLite file, another schema, a read-only place.

    A ``sqlite3.DatabaseError`` (as before) and a ``ValueError`` (a bad input), its message naming the file.

    Examples
    --------
    >>> issubclass(StoreError, sqlite3.DatabaseError), issubclass(StoreError, ValueError)
    (True, True)
    """

#: The columns that identify a trial.
KEY_COLUMNS = ("configuration", "settings", "domain", "state_dependent", "domain_repr", "seed", "duration")

TRIAL_COLUMNS = KEY_COLUMNS + (
    "params",
    "sensor_floor",
    "action_floor",
    "fit_seconds",
    "trial_seconds",
    "n_observations",
    "success",
    "reason",
)
#: Trial columns added after the first schema (``ALTER TABLE ... ADD COLUMN`` on an older store): name -> type.
ADDED_TRIAL_COLUMNS = {
    "family": "TEXT",
    "sensor_oracle_error": "REAL",
    "action_oracle_error": "REAL",
    "sensor_oracle_ratio": "REAL",
    "action_oracle_ratio": "REAL",
    "oracle_reason": "TEXT",
}
#: Columns whose infinities are stored as such (a ratio of a learned model that is not finite).
KEEP_INFINITY = ("sensor_oracle_ratio", "action_oracle_ratio")
SNAPSHOT_COLUMNS = ("snapshot", "final", "t", "sensor_error", "action_error", "scale_consistency", "success")

SCHEMA = """
CREATE TABLE IF NOT EXISTS trials (
    id INTEGER PRIMARY KEY,
    configuration TEXT NOT NULL,
    settings TEXT NOT NULL,
    params TEXT,
    domain TEXT NOT NULL,
    state_dependent INTEGER NOT NULL,
    domain_repr TEXT NOT NULL,
    seed TEXT NOT NULL,
    duration REAL NOT NULL,
    sensor_floor REAL,
    action_floor REAL,
    fit_seconds REAL,
    trial_seconds REAL,
    n_observations INTEGER,
    success INTEGER,
    reason TEXT,
    finished_at TEXT,
    family TEXT,
    sensor_oracle_error REAL,
    action_oracle_error REAL,
    sensor_oracle_ratio REAL,
    action_oracle_ratio REAL,
    oracle_reason TEXT,
    UNIQUE (configuration, settings, domain, state_dependent, domain_repr, seed, duration)
);
CREATE TABLE IF NOT EXISTS snapshots (
    trial_id INTEGER NOT NULL REFERENCES trials(id) ON DELETE CASCADE,
    snapshot INTEGER NOT NULL,
    final INTEGER NOT NULL,
    t REAL,
    sensor_error REAL,
    action_error REAL,
    scale_consistency REAL,
    success INTEGER,
    PRIMARY KEY (trial_id, snapshot)
);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT);
"""

SCHEMA_VERSION = "1"


def _sql(value, keep_infinity: bool = False):
    """A value for SQLite: non-finite floats as NULL (inf kept with ``keep_infinity``), numpy scalars as Python ones."""
    if value is None:
        return None
    if hasattr(value, "item"):  # numpy scalar
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return value if keep_infinity and math.isinf(value) else None
    return value


def _retry_locked(statement, timeout: float):
    """Run ``statement()`` again while SQLite says the database is locked, for up to ``timeout`` s."""
    deadline = time.monotonic() + timeout
    delay = 0.01
    while True:
        try:
            return statement()
        except sqlite3.OperationalError as exc:
            if "locked" not in str(exc) or time.monotonic() + delay > deadline:
                raise
            time.sleep(delay)
            delay = min(2 * delay, 0.5)


class ResultStore:
    """One SQLite file of trial results.

    Parameters
    ----------
    path : str or Path
        The file (created with its parent folders if missing).
    timeout : float
        Seconds to wait for another writer's lock before failing.

    Examples
    --------
    >>> import tempfile, os
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     store = ResultStore(os.path.join(folder, "r.sqlite"))
    ...     key = dict(configuration="c", settings="C()", domain="aibo", state_dependent=False,
    ...                domain_repr="Aibo()", seed="0/0", duration=30.0)
    ...     trial = dict(key, params="{}", sensor_floor=1.0, action_floor=1.0, fit_seconds=0.1,
    ...                  trial_seconds=0.2, n_observations=10, success=True, reason="")
    ...     snaps = [dict(snapshot=0, final=True, t=30.0, sensor_error=2.0, action_error=1.0,
    ...                   scale_consistency=0.0, success=True)]
    ...     first, again = store.write_trial(trial, snaps), store.write_trial(trial, snaps)
    ...     n = store.count()
    ...     store.close()
    >>> first, again, n
    (True, False, 1)
    """

    def __init__(self, path, timeout: float = 60.0):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StoreError(f"{self.path}: cannot make its folder: {exc.strerror or exc}") from None
        if self.path.exists() and not self.path.is_file():
            raise StoreError(f"{self.path}: not a file")
        self._db = None
        try:
            self._open(timeout)
        except sqlite3.Error as exc:
            if self._db is not None:
                self._db.close()
            raise StoreError(f"{self.path}: {_explain(exc)}") from None

    def _open(self, timeout: float) -> None:
        # isolation_level=None: autocommit; transactions are explicit (BEGIN IMMEDIATE ... COMMIT)
        self._db = sqlite3.connect(str(self.path), timeout=timeout, isolation_level=None)
        self._db.execute(f"PRAGMA busy_timeout = {int(timeout * 1000)}")
        # switching a new file to WAL needs it to itself, and SQLite reports "database is locked" at
        # once, without waiting, while another process is creating it (seen: two sweeps started
        # together on one new store): try again until the timeout
        _retry_locked(lambda: self._db.execute("PRAGMA journal_mode = WAL"), timeout)
        self._db.execute("PRAGMA synchronous = NORMAL")
        self._db.execute("PRAGMA foreign_keys = ON")
        with self._transaction():
            for statement in SCHEMA.split(";"):
                if statement.strip():
                    self._db.execute(statement)
            self._db.execute("INSERT OR IGNORE INTO meta (key, value) VALUES ('schema_version', ?)", (SCHEMA_VERSION,))
        version = self._db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        if version is None or version[0] != SCHEMA_VERSION:
            raise sqlite3.DatabaseError(f"a results store of schema version {version and version[0]!r}; "
                                        f"this library reads version {SCHEMA_VERSION!r}")
        have = {row[1] for row in self._db.execute("PRAGMA table_info(trials)")}
        added = [c for c in ADDED_TRIAL_COLUMNS if c not in have]
        if added and {"configuration", "seed"} <= have:  # a store written before these columns: give it them
            with self._transaction():
                have = {row[1] for row in self._db.execute("PRAGMA table_info(trials)")}  # under the lock
                for c in ADDED_TRIAL_COLUMNS:
                    if c not in have:
                        self._db.execute(f"ALTER TABLE trials ADD COLUMN {c} {ADDED_TRIAL_COLUMNS[c]}")
        for table, needed in (("trials", TRIAL_COLUMNS + tuple(ADDED_TRIAL_COLUMNS)), ("snapshots", SNAPSHOT_COLUMNS)):
            have = {row[1] for row in self._db.execute(f"PRAGMA table_info({table})")}
            missing = [c for c in needed if c not in have]
            if missing:
                raise sqlite3.DatabaseError(f"not a results store: its {table} table has no {', '.join(missing)}")

    # ---- transactions ----------------------------------------------------
    class _Tx:
        def __init__(self, db):
            self.db = db

        def __enter__(self):
            self.db.execute("BEGIN IMMEDIATE")
            return self.db

        def __exit__(self, kind, value, traceback):
            self.db.execute("COMMIT" if kind is None else "ROLLBACK")
            return False

    def _transaction(self):
        return self._Tx(self._db)

    # ---- writing ---------------------------------------------------------
    def write_trial(self, trial: dict, snapshots: list[dict]) -> bool:
        """Write one finished trial and its snapshots in one transaction.

        Returns False (and writes nothing) when the trial is already stored. ``trial`` needs every
        ``TRIAL_COLUMNS`` key; an ``ADDED_TRIAL_COLUMNS`` key it lacks is stored as NULL.
        """
        added = tuple(ADDED_TRIAL_COLUMNS)
        columns = TRIAL_COLUMNS + ("finished_at",) + added
        now = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        values = ([_sql(trial[c]) for c in TRIAL_COLUMNS] + [now]
                  + [_sql(trial.get(c), keep_infinity=c in KEEP_INFINITY) for c in added])
        with self._transaction() as db:
            cursor = db.execute(
                f"INSERT OR IGNORE INTO trials ({', '.join(columns)}) VALUES ({', '.join('?' * len(columns))})",
                values,
            )
            if cursor.rowcount == 0:
                return False
            trial_id = cursor.lastrowid
            db.executemany(
                f"INSERT INTO snapshots (trial_id, {', '.join(SNAPSHOT_COLUMNS)}) "
                f"VALUES (?, {', '.join('?' * len(SNAPSHOT_COLUMNS))})",
                [[trial_id] + [_sql(s[c]) for c in SNAPSHOT_COLUMNS] for s in snapshots],
            )
        return True

    # ---- reading ---------------------------------------------------------
    def finished_keys(self) -> set[tuple]:
        """The keys (``KEY_COLUMNS`` order) of every stored trial."""
        rows = self._db.execute(f"SELECT {', '.join(KEY_COLUMNS)} FROM trials").fetchall()
        return {_key(row) for row in rows}

    def count(self) -> int:
        """The number of stored trials."""
        return int(self._db.execute("SELECT COUNT(*) FROM trials").fetchone()[0])

    def rows(self) -> list[dict]:
        """Every snapshot of every trial joined with its trial's columns, in trial then snapshot order."""
        trial_cols = ", ".join(f"tr.{c}" for c in TRIAL_COLUMNS + tuple(ADDED_TRIAL_COLUMNS))
        snap_cols = ", ".join(f"s.{c} AS snap_{c}" for c in SNAPSHOT_COLUMNS)
        cursor = self._db.execute(
            f"SELECT tr.id, {trial_cols}, {snap_cols} FROM trials tr JOIN snapshots s ON s.trial_id = tr.id "
            "ORDER BY tr.id, s.snapshot"
        )
        names = [d[0] for d in cursor.description]
        return [dict(zip(names, row)) for row in cursor.fetchall()]

    def integrity(self) -> str:
        """SQLite's ``PRAGMA integrity_check`` ('ok' for a sound file)."""
        return self._db.execute("PRAGMA integrity_check").fetchone()[0]

    def close(self) -> None:
        self._db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _explain(exc: sqlite3.Error) -> str:
    """SQLite's message, with what it means for a results store."""
    text = str(exc)
    if "file is not a database" in text or "malformed" in text:
        return f"not a results store, or a damaged one (SQLite: {text})"
    if "readonly" in text or "unable to open" in text:
        return f"cannot write there (SQLite: {text}); give a --store in a writable folder"
    if "locked" in text:
        return f"another process holds the store's lock (SQLite: {text}); try again when it is done"
    return text


def _key(row) -> tuple:
    """A trial key, normalised (state_dependent as bool, duration as float)."""
    configuration, settings, domain, state_dependent, domain_repr, seed, duration = row
    return (configuration, settings, domain, bool(state_dependent), domain_repr, str(seed), float(duration))
