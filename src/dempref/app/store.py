"""SQLite storage of the app: sessions, their event logs, pending queries, media, studies.

A session's belief is never stored: it is rebuilt by replaying the session's
event log (demonstrations and answers, in order) with the stored seed, which
gives the identical belief. Every write is one transaction committed before
the caller returns, so a request that got its response survives a SIGKILL.

Several processes may serve one database. Every change of a session (an
event, its end) increments its ``version`` in the same transaction, so a
process compares the version with the one it has in memory and replays what
it missed before it decides anything; an event is only appended to an open
session at the position the writer expects, and the first pending query
chosen for a position is the one every process serves.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SCHEMA = """
CREATE TABLE IF NOT EXISTS sessions (
    id TEXT PRIMARY KEY,
    token_hash TEXT NOT NULL,
    config TEXT NOT NULL,
    created REAL NOT NULL,
    done_reason TEXT,
    study_id TEXT,
    participant_id TEXT,
    version INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE IF NOT EXISTS events (
    session_id TEXT NOT NULL REFERENCES sessions(id),
    seq INTEGER NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('demonstration', 'answer', 'more')),
    query_id TEXT,
    payload TEXT NOT NULL,
    created REAL NOT NULL,
    PRIMARY KEY (session_id, seq)
);
CREATE UNIQUE INDEX IF NOT EXISTS events_query ON events(session_id, query_id)
    WHERE query_id IS NOT NULL;
CREATE TABLE IF NOT EXISTS teleop (
    id TEXT PRIMARY KEY,
    session_id TEXT NOT NULL,
    domain TEXT NOT NULL,
    steps TEXT NOT NULL,
    t INTEGER NOT NULL,
    reason TEXT,
    touched REAL NOT NULL,
    client TEXT NOT NULL DEFAULT ''
);
CREATE TABLE IF NOT EXISTS pending (
    session_id TEXT PRIMARY KEY REFERENCES sessions(id),
    query_id TEXT NOT NULL,
    payload TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS media (
    session_id TEXT NOT NULL,
    key TEXT NOT NULL,
    kind TEXT NOT NULL,
    data BLOB NOT NULL,
    meta TEXT NOT NULL,
    PRIMARY KEY (session_id, key, kind)
);
CREATE TABLE IF NOT EXISTS trajectory_sets (
    id TEXT PRIMARY KEY,
    features BLOB NOT NULL,
    names TEXT,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS trajectory_media (
    set_id TEXT NOT NULL REFERENCES trajectory_sets(id),
    idx INTEGER NOT NULL,
    kind TEXT NOT NULL,
    data BLOB NOT NULL,
    meta TEXT NOT NULL,
    PRIMARY KEY (set_id, idx, kind)
);
CREATE TABLE IF NOT EXISTS studies (
    id TEXT PRIMARY KEY,
    password_hash TEXT NOT NULL,
    config TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS participants (
    id TEXT PRIMARY KEY,
    study_id TEXT NOT NULL REFERENCES studies(id),
    token_hash TEXT NOT NULL,
    config TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS rate_events (
    bucket TEXT NOT NULL,
    client TEXT NOT NULL,
    at REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS rate_events_key ON rate_events(bucket, client, at);
CREATE TABLE IF NOT EXISTS participant_media (
    participant_id TEXT NOT NULL REFERENCES participants(id),
    media_id TEXT NOT NULL,
    session_id TEXT NOT NULL,
    key TEXT NOT NULL,
    PRIMARY KEY (participant_id, media_id)
);
CREATE TABLE IF NOT EXISTS survey (
    participant_id TEXT NOT NULL REFERENCES participants(id),
    item TEXT NOT NULL,
    payload TEXT NOT NULL,
    created REAL NOT NULL,
    PRIMARY KEY (participant_id, item)
);
"""


@dataclass(frozen=True)
class SessionRow:
    """One stored session."""

    id: str
    token_hash: str
    config: dict[str, Any]
    created: float
    done_reason: str | None
    study_id: str | None
    participant_id: str | None


@dataclass(frozen=True)
class Event:
    """One demonstration, answer or request for more questions (``more``) of a session, in
    order (``seq`` from 1)."""

    seq: int
    kind: str
    query_id: str | None
    payload: dict[str, Any]
    created: float


class Store:
    """The app's SQLite database (WAL mode, one connection guarded by a lock).

    Args:
        path: database file; ``":memory:"`` for a throw-away store.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute("PRAGMA foreign_keys=ON")
        self._db.execute("PRAGMA busy_timeout=10000")
        self._db.executescript(SCHEMA)
        self._migrate()

    def _migrate(self) -> None:
        """Bring a database written by an older dempref up to the schema."""
        for table, column, definition in (
            ("sessions", "version", "INTEGER NOT NULL DEFAULT 0"),
            ("teleop", "client", "TEXT NOT NULL DEFAULT ''"),
        ):
            columns = {row[1] for row in self._db.execute(f"PRAGMA table_info({table})")}
            if column not in columns:
                try:
                    self._db.execute(f"ALTER TABLE {table} ADD COLUMN {column} {definition}")
                except sqlite3.OperationalError:  # another process added it meanwhile
                    pass
        self._migrate_event_kinds()

    def _migrate_event_kinds(self) -> None:
        """Let the events table of an older database hold ``more`` events (a CHECK
        constraint is changed by copying the table, in one transaction)."""
        with self.transaction() as db:
            (sql,) = db.execute(
                "SELECT sql FROM sqlite_master WHERE type = 'table' AND name = 'events'"
            ).fetchone()
            if "'more'" in sql:  # up to date, or migrated by another process meanwhile
                return
            db.execute("ALTER TABLE events RENAME TO events_old")
            db.execute("DROP INDEX IF EXISTS events_query")
            start = SCHEMA.index("CREATE TABLE IF NOT EXISTS events")
            end = SCHEMA.index("CREATE TABLE IF NOT EXISTS teleop")
            for statement in SCHEMA[start:end].split(";"):
                if statement.strip():
                    db.execute(statement)
            db.execute(
                "INSERT INTO events (session_id, seq, kind, query_id, payload, created)"
                " SELECT session_id, seq, kind, query_id, payload, created FROM events_old"
            )
            db.execute("DROP TABLE events_old")

    def close(self) -> None:
        """Close the connection."""
        with self._lock:
            self._db.close()

    @contextmanager
    def transaction(self, *, durable: bool = True) -> Iterator[sqlite3.Connection]:
        """One committed transaction (``BEGIN IMMEDIATE`` ... ``COMMIT``), rolled back on error.

        ``durable=False`` commits without waiting for the disk (``synchronous=NORMAL``):
        for what can be computed again (the pending question, media). Such a commit
        survives a crash of the process, and the next durable commit makes it durable
        too (the write-ahead log is one file, written in order); only an operating
        system crash or a power cut may drop it. What a person gave is always durable.
        """
        with self._lock:
            if not durable:
                self._db.execute("PRAGMA synchronous=NORMAL")
            try:
                self._db.execute("BEGIN IMMEDIATE")
                try:
                    yield self._db
                except BaseException:
                    self._db.execute("ROLLBACK")
                    raise
                self._db.execute("COMMIT")
            finally:
                if not durable:
                    self._db.execute("PRAGMA synchronous=FULL")

    def _query(self, sql: str, args: tuple = ()) -> list[tuple]:
        with self._lock:
            return self._db.execute(sql, args).fetchall()

    # ----- live teleoperation episodes -----------------------------------------------------
    def put_teleop(self, teleop_id: str, session_id: str, domain: str, client: str = "") -> None:
        """Record a new live episode (no steps yet) of ``client``."""
        with self.transaction() as db:
            db.execute(
                "INSERT INTO teleop (id, session_id, domain, steps, t, reason, touched, client)"
                " VALUES (?, ?, ?, '[]', 0, NULL, ?, ?)",
                (teleop_id, session_id, domain, time.time(), client),
            )

    def teleop(self, teleop_id: str) -> dict[str, Any] | None:
        """A live episode: ``session_id``, ``domain``, ``steps`` (``[action, count]`` pairs),
        ``t`` (control steps taken), ``reason`` (why it ended, or ``None``), ``touched``."""
        rows = self._query(
            "SELECT session_id, domain, steps, t, reason, touched FROM teleop WHERE id = ?",
            (teleop_id,),
        )
        if not rows:
            return None
        session_id, domain, steps, t, reason, touched = rows[0]
        return {
            "session_id": session_id,
            "domain": domain,
            "steps": json.loads(steps),
            "t": t,
            "reason": reason,
            "touched": touched,
        }

    def advance_teleop(
        self, teleop_id: str, before: int, steps: list, t: int, reason: str | None
    ) -> bool:
        """Store an episode's steps if it is still at step ``before`` (compare and set);
        ``False`` if another process moved it meanwhile or it was closed."""
        with self.transaction() as db:
            changed = db.execute(
                "UPDATE teleop SET steps = ?, t = ?, reason = ?, touched = ?"
                " WHERE id = ? AND t = ? AND reason IS NULL",
                (json.dumps(steps), t, reason, time.time(), teleop_id, before),
            ).rowcount
        return changed == 1

    def teleop_ids(self, session_id: str) -> list[str]:
        """The session's open episodes, least recently used first."""
        rows = self._query(
            "SELECT id FROM teleop WHERE session_id = ? ORDER BY touched", (session_id,)
        )
        return [row[0] for row in rows]

    def count_teleop(self) -> int:
        """Episodes stored, in every process."""
        return self._query("SELECT COUNT(*) FROM teleop")[0][0]

    def teleop_load(self, client: str | None = None) -> tuple[int, float | None]:
        """Episodes stored (of ``client``, or of everyone) and the oldest time one of them
        was last touched (``None`` if there are none)."""
        if client is None:
            rows = self._query("SELECT COUNT(*), MIN(touched) FROM teleop")
        else:
            rows = self._query(
                "SELECT COUNT(*), MIN(touched) FROM teleop WHERE client = ?", (client,)
            )
        return rows[0][0], rows[0][1]

    def delete_teleop(self, teleop_ids: list[str], *, idle_before: float | None = None) -> None:
        """Forget episodes by id, and every episode untouched since ``idle_before``."""
        with self.transaction() as db:
            db.executemany("DELETE FROM teleop WHERE id = ?", [(i,) for i in teleop_ids])
            if idle_before is not None:
                db.execute("DELETE FROM teleop WHERE touched < ?", (idle_before,))

    # ----- sessions ---------------------------------------------------------------------
    def create_session(
        self,
        session_id: str,
        token_hash: str,
        config: dict[str, Any],
        *,
        study_id: str | None = None,
        participant_id: str | None = None,
    ) -> None:
        """Insert a new session."""
        with self.transaction() as db:
            db.execute(
                "INSERT INTO sessions (id, token_hash, config, created, study_id, participant_id)"
                " VALUES (?, ?, ?, ?, ?, ?)",
                (session_id, token_hash, json.dumps(config), time.time(), study_id, participant_id),
            )

    def session(self, session_id: str) -> SessionRow | None:
        """The session ``session_id``, or ``None``."""
        rows = self._query(
            "SELECT id, token_hash, config, created, done_reason, study_id, participant_id"
            " FROM sessions WHERE id = ?",
            (session_id,),
        )
        if not rows:
            return None
        r = rows[0]
        return SessionRow(r[0], r[1], json.loads(r[2]), r[3], r[4], r[5], r[6])

    def session_ids(self, *, participant_id: str | None = None) -> list[str]:
        """Ids of all sessions (of one participant), oldest first."""
        if participant_id is None:
            return [r[0] for r in self._query("SELECT id FROM sessions ORDER BY created, id")]
        rows = self._query(
            "SELECT id FROM sessions WHERE participant_id = ? ORDER BY created, id",
            (participant_id,),
        )
        return [r[0] for r in rows]

    def set_done(self, session_id: str, reason: str) -> None:
        """Mark a session finished (and drop its pending query); the first reason stays."""
        with self.transaction() as db:
            db.execute(
                "UPDATE sessions SET done_reason = ?, version = version + 1"
                " WHERE id = ? AND done_reason IS NULL",
                (reason, session_id),
            )
            db.execute("DELETE FROM pending WHERE session_id = ?", (session_id,))

    def version(self, session_id: str) -> tuple[int, str | None]:
        """``(version, done_reason)`` of a session: the version grows with every change."""
        rows = self._query("SELECT version, done_reason FROM sessions WHERE id = ?", (session_id,))
        return (rows[0][0], rows[0][1]) if rows else (0, None)

    # ----- events -----------------------------------------------------------------------
    def events(self, session_id: str, *, after: int = 0) -> list[Event]:
        """The session's demonstrations and answers in order (those with ``seq > after``)."""
        rows = self._query(
            "SELECT seq, kind, query_id, payload, created FROM events"
            " WHERE session_id = ? AND seq > ? ORDER BY seq",
            (session_id, after),
        )
        return [Event(r[0], r[1], r[2], json.loads(r[3]), r[4]) for r in rows]

    def append_event(
        self,
        session_id: str,
        kind: str,
        payload: dict[str, Any],
        *,
        query_id: str | None = None,
        expect_seq: int | None = None,
        extra: list[tuple[str, tuple]] | None = None,
    ) -> int:
        """Append one event and commit; returns its ``seq``.

        The pending query is removed in the same transaction, and ``extra``
        statements run in it.

        Raises:
            sqlite3.IntegrityError: the query was already answered, another
                writer appended first (``expect_seq``), or the session is finished.
        """
        with self.transaction() as db:
            (last,) = db.execute(
                "SELECT COALESCE(MAX(seq), 0) FROM events WHERE session_id = ?", (session_id,)
            ).fetchone()
            seq = last + 1
            if expect_seq is not None and seq != expect_seq:
                raise sqlite3.IntegrityError(f"expected event {expect_seq}, the log is at {last}")
            (done,) = db.execute(
                "SELECT done_reason FROM sessions WHERE id = ?", (session_id,)
            ).fetchone()
            if done is not None:
                raise sqlite3.IntegrityError(f"the session is finished ({done})")
            db.execute(
                "INSERT INTO events (session_id, seq, kind, query_id, payload, created)"
                " VALUES (?, ?, ?, ?, ?, ?)",
                (session_id, seq, kind, query_id, json.dumps(payload), time.time()),
            )
            db.execute("DELETE FROM pending WHERE session_id = ?", (session_id,))
            db.execute("UPDATE sessions SET version = version + 1 WHERE id = ?", (session_id,))
            for sql, args in extra or []:
                db.execute(sql, args)
        return seq

    def ask_more(self, session_id: str, payload: dict[str, Any], *, expect_seq: int) -> int:
        """Record that the person asks for more questions after the session ended, and
        reopen it, in one transaction; returns the event's ``seq``. The event's payload
        gains ``after``: why the session had ended (the stopping rule's decision, the
        budget, the person's stop), so the log holds both.

        Raises:
            sqlite3.IntegrityError: the session is not finished, or another writer
                appended first (``expect_seq``).
        """
        with self.transaction() as db:
            (last,) = db.execute(
                "SELECT COALESCE(MAX(seq), 0) FROM events WHERE session_id = ?", (session_id,)
            ).fetchone()
            if last + 1 != expect_seq:
                raise sqlite3.IntegrityError(f"expected event {expect_seq}, the log is at {last}")
            (done,) = db.execute(
                "SELECT done_reason FROM sessions WHERE id = ?", (session_id,)
            ).fetchone()
            if done is None:
                raise sqlite3.IntegrityError("the session is not finished")
            db.execute(
                "INSERT INTO events (session_id, seq, kind, query_id, payload, created)"
                " VALUES (?, ?, 'more', NULL, ?, ?)",
                (session_id, expect_seq, json.dumps({**payload, "after": done}), time.time()),
            )
            db.execute(
                "UPDATE sessions SET done_reason = NULL, version = version + 1 WHERE id = ?",
                (session_id,),
            )
            db.execute("DELETE FROM pending WHERE session_id = ?", (session_id,))
        return expect_seq

    def count_events(self, kind: str | None = None) -> int:
        """Number of stored events (of one kind) over all sessions."""
        if kind is None:
            return self._query("SELECT COUNT(*) FROM events")[0][0]
        return self._query("SELECT COUNT(*) FROM events WHERE kind = ?", (kind,))[0][0]

    # ----- pending query -----------------------------------------------------------------
    def pending(self, session_id: str) -> dict[str, Any] | None:
        """The pending query of a session (its payload, with ``query_id``), or ``None``."""
        rows = self._query(
            "SELECT query_id, payload, created FROM pending WHERE session_id = ?", (session_id,)
        )
        if not rows:
            return None
        payload = json.loads(rows[0][1])
        payload["query_id"] = rows[0][0]
        payload["created"] = rows[0][2]
        return payload

    def set_pending(self, session_id: str, query_id: str, payload: dict[str, Any]) -> None:
        """Store the session's pending query, unless one is stored for the same position
        (``payload["seq"]``): the first one chosen, and shown, stays."""
        with self.transaction(durable=False) as db:
            rows = db.execute(
                "SELECT payload FROM pending WHERE session_id = ?", (session_id,)
            ).fetchall()
            if rows and json.loads(rows[0][0]).get("seq") == payload.get("seq"):
                return
            db.execute(
                "INSERT OR REPLACE INTO pending (session_id, query_id, payload, created)"
                " VALUES (?, ?, ?, ?)",
                (session_id, query_id, json.dumps(payload), time.time()),
            )

    def update_pending(self, session_id: str, query_id: str, payload: dict[str, Any]) -> None:
        """Rewrite the payload of the pending query ``query_id`` (e.g. when first shown)."""
        with self.transaction(durable=False) as db:
            db.execute(
                "UPDATE pending SET payload = ? WHERE session_id = ? AND query_id = ?",
                (json.dumps(payload), session_id, query_id),
            )

    # ----- media ------------------------------------------------------------------------
    def media(self, session_id: str, key: str, kind: str) -> tuple[bytes, dict[str, Any]] | None:
        """Stored media bytes and their metadata, or ``None``."""
        rows = self._query(
            "SELECT data, meta FROM media WHERE session_id = ? AND key = ? AND kind = ?",
            (session_id, key, kind),
        )
        return (bytes(rows[0][0]), json.loads(rows[0][1])) if rows else None

    def put_media(
        self, session_id: str, key: str, kind: str, data: bytes, meta: dict[str, Any]
    ) -> None:
        """Store media bytes (idempotent)."""
        with self.transaction(durable=False) as db:
            db.execute(
                "INSERT OR REPLACE INTO media (session_id, key, kind, data, meta)"
                " VALUES (?, ?, ?, ?, ?)",
                (session_id, key, kind, data, json.dumps(meta)),
            )

    # ----- uploaded trajectory sets --------------------------------------------------------
    def put_trajectory_set(
        self,
        set_id: str,
        features: bytes,
        names: list[str] | None,
        media: list[tuple[int, str, bytes, dict[str, Any]]],
    ) -> None:
        """Store an uploaded trajectory set with its media in one transaction."""
        with self.transaction() as db:
            db.execute(
                "INSERT INTO trajectory_sets (id, features, names, created) VALUES (?, ?, ?, ?)",
                (set_id, features, json.dumps(names), time.time()),
            )
            for idx, kind, data, meta in media:
                db.execute(
                    "INSERT INTO trajectory_media (set_id, idx, kind, data, meta)"
                    " VALUES (?, ?, ?, ?, ?)",
                    (set_id, idx, kind, data, json.dumps(meta)),
                )

    def trajectory_set(self, set_id: str) -> tuple[bytes, list[str] | None] | None:
        """Features (``.npy`` bytes) and names of an uploaded set, or ``None``."""
        rows = self._query("SELECT features, names FROM trajectory_sets WHERE id = ?", (set_id,))
        return (bytes(rows[0][0]), json.loads(rows[0][1])) if rows else None

    def trajectory_media(
        self, set_id: str, idx: int, kind: str
    ) -> tuple[bytes, dict[str, Any]] | None:
        """Media of one trajectory of an uploaded set, or ``None``."""
        rows = self._query(
            "SELECT data, meta FROM trajectory_media WHERE set_id = ? AND idx = ? AND kind = ?",
            (set_id, idx, kind),
        )
        return (bytes(rows[0][0]), json.loads(rows[0][1])) if rows else None

    # ----- studies ------------------------------------------------------------------------
    def create_study(self, study_id: str, password_hash: str, config: dict[str, Any]) -> None:
        """Insert a study."""
        with self.transaction() as db:
            db.execute(
                "INSERT INTO studies (id, password_hash, config, created) VALUES (?, ?, ?, ?)",
                (study_id, password_hash, json.dumps(config), time.time()),
            )

    def study(self, study_id: str) -> tuple[str, dict[str, Any]] | None:
        """``(password_hash, config)`` of a study, or ``None``."""
        rows = self._query("SELECT password_hash, config FROM studies WHERE id = ?", (study_id,))
        return (rows[0][0], json.loads(rows[0][1])) if rows else None

    def create_participant(
        self, participant_id: str, study_id: str, token_hash: str, config: dict[str, Any]
    ) -> None:
        """Insert a participant."""
        with self.transaction() as db:
            db.execute(
                "INSERT INTO participants (id, study_id, token_hash, config, created)"
                " VALUES (?, ?, ?, ?, ?)",
                (participant_id, study_id, token_hash, json.dumps(config), time.time()),
            )

    def participant(self, participant_id: str) -> tuple[str, str, dict[str, Any], float] | None:
        """``(study_id, token_hash, config, created)`` of a participant, or ``None``."""
        rows = self._query(
            "SELECT study_id, token_hash, config, created FROM participants WHERE id = ?",
            (participant_id,),
        )
        return (rows[0][0], rows[0][1], json.loads(rows[0][2]), rows[0][3]) if rows else None

    def participants(self, study_id: str) -> list[tuple[str, dict[str, Any], float]]:
        """``(id, config, created)`` of a study's participants, oldest first."""
        rows = self._query(
            "SELECT id, config, created FROM participants WHERE study_id = ? ORDER BY created, id",
            (study_id,),
        )
        return [(r[0], json.loads(r[1]), r[2]) for r in rows]

    def survey(self, participant_id: str) -> dict[str, dict[str, Any]]:
        """Survey items answered by a participant, by item name."""
        rows = self._query(
            "SELECT item, payload FROM survey WHERE participant_id = ? ORDER BY created",
            (participant_id,),
        )
        return {r[0]: json.loads(r[1]) for r in rows}

    @staticmethod
    def survey_statement(
        participant_id: str, item: str, payload: dict[str, Any]
    ) -> tuple[str, tuple]:
        """The statement storing one survey answer, to run inside another transaction."""
        return (
            "INSERT INTO survey (participant_id, item, payload, created) VALUES (?, ?, ?, ?)",
            (participant_id, item, json.dumps(payload), time.time()),
        )

    def put_participant_media(self, participant_id: str, rows: list[tuple[str, str, str]]) -> None:
        """Record the participant's media ids: ``(media_id, session_id, key)`` rows (a row
        stored before is kept)."""
        with self.transaction() as db:
            db.executemany(
                "INSERT OR IGNORE INTO participant_media (participant_id, media_id, session_id,"
                " key) VALUES (?, ?, ?, ?)",
                [(participant_id, *row) for row in rows],
            )

    def participant_media(self, participant_id: str, media_id: str) -> tuple[str, str] | None:
        """``(session_id, key)`` of one of the participant's media ids, or ``None``."""
        rows = self._query(
            "SELECT session_id, key FROM participant_media WHERE participant_id = ?"
            " AND media_id = ?",
            (participant_id, media_id),
        )
        return (rows[0][0], rows[0][1]) if rows else None

    # ----- rate limits ---------------------------------------------------------------------
    def rate_retry_after(
        self, bucket: str, client: str, limit: int, window: float, now: float | None = None
    ) -> float | None:
        """Seconds until ``client`` may try again in ``bucket``, or ``None`` if it may now
        (fewer than ``limit`` attempts in the last ``window`` seconds). Forgets older ones."""
        now = time.time() if now is None else now
        with self.transaction() as db:
            db.execute(
                "DELETE FROM rate_events WHERE bucket = ? AND client = ? AND at <= ?",
                (bucket, client, now - window),
            )
            rows = db.execute(
                "SELECT at FROM rate_events WHERE bucket = ? AND client = ? ORDER BY at",
                (bucket, client),
            ).fetchall()
        if len(rows) < limit:
            return None
        return rows[len(rows) - limit][0] + window - now

    def rate_count(self, bucket: str, client: str, at: float) -> None:
        """Count one attempt of ``client`` in ``bucket``."""
        with self.transaction() as db:
            db.execute(
                "INSERT INTO rate_events (bucket, client, at) VALUES (?, ?, ?)",
                (bucket, client, at),
            )

    def put_survey(self, participant_id: str, item: str, payload: dict[str, Any]) -> None:
        """Store one survey answer (an item answered twice is an IntegrityError)."""
        with self.transaction() as db:
            db.execute(
                "INSERT INTO survey (participant_id, item, payload, created) VALUES (?, ?, ?, ?)",
                (participant_id, item, json.dumps(payload), time.time()),
            )
