"""SQLite storage of a study's participants and ratings (WAL mode, one transaction per rating).

A participant is known to the server only by a random token (stored as its SHA-256, so the
database alone does not let anyone impersonate a participant) and a neutral number. Each
participant's clip order is fixed when they consent. A rating is accepted only for the
participant's next unrated clip, so ratings cannot be repeated or skipped; ``UNIQUE``
constraints make a duplicate impossible even across processes sharing the file.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import math
import os
import secrets
import sqlite3
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from affectmotion.atomic import ensure_dir
from affectmotion.errors import ConfigError, DataNotFoundError, OutputError

SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS participants (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    token_hash TEXT NOT NULL UNIQUE,
    clip_order TEXT NOT NULL,
    created_utc TEXT NOT NULL,
    finished_utc TEXT,
    user_agent TEXT
);
CREATE TABLE IF NOT EXISTS ratings (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    participant_id INTEGER NOT NULL REFERENCES participants(id),
    clip_id TEXT NOT NULL,
    position INTEGER NOT NULL,
    valence REAL NOT NULL CHECK (valence BETWEEN -1.0 AND 1.0),
    arousal REAL NOT NULL CHECK (arousal BETWEEN -1.0 AND 1.0),
    plays INTEGER,
    response_ms INTEGER,
    created_utc TEXT NOT NULL,
    UNIQUE (participant_id, clip_id),
    UNIQUE (participant_id, position)
);
"""


class RatingRejected(Exception):
    """A rating the store refuses; ``code`` is machine-readable, the message says why."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


@dataclass(frozen=True)
class Progress:
    """One participant's state: their clip order and how many of those clips they have rated."""

    participant: int
    order: list[str]
    done: int

    @property
    def next_clip(self) -> str | None:
        return self.order[self.done] if self.done < len(self.order) else None

    @property
    def finished(self) -> bool:
        return self.done >= len(self.order)


@dataclass(frozen=True)
class RatingRecord:
    """One stored rating, as exported."""

    participant: int
    clip_id: str
    position: int
    valence: float
    arousal: float
    plays: int | None
    response_ms: int | None
    created_utc: str

    @property
    def participant_label(self) -> str:
        return participant_label(self.participant)


def participant_label(number: int) -> str:
    """The neutral name of participant ``number`` in exports (``P0007``)."""
    return f"P{number:04d}"


def grid_value(name: str, value: object) -> float:
    """``value`` as a rating on the grid, or :class:`RatingRejected`: numbers only (not bools,
    strings or objects), finite, in ``[-1, 1]``. Types are checked first and integers compared
    exactly, so a 500-digit integer is refused like 2 (no ``OverflowError`` in a float)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RatingRejected("bad_value", f"{name} must be a finite number in [-1, 1]")
    if isinstance(value, float) and not math.isfinite(value):
        raise RatingRejected("bad_value", f"{name} must be a finite number in [-1, 1]")
    if not -1 <= value <= 1:
        huge = isinstance(value, int) and abs(value) > 10**12
        shown = "(an integer of more than 12 digits)" if huge else f"{value:g}"
        raise RatingRejected("outside_grid", f"{name} {shown} is outside the grid [-1, 1]")
    return float(value)


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


#: SQLite's primary result codes of a database that cannot be written, and what they mean.
_SQLITE_REASONS = {
    3: "permission denied",  # SQLITE_PERM
    8: "read-only",  # SQLITE_READONLY
    10: "input/output error",  # SQLITE_IOERR
    13: "no space left on the device",  # SQLITE_FULL
    14: "cannot create or open it",  # SQLITE_CANTOPEN
}


def database_error(path: Path, exc: sqlite3.Error) -> ConfigError | OutputError:
    """``exc`` (raised opening or setting up the database ``path``) as a one-line user error:
    OutputError with the reason for a file that cannot be written (a read-only folder or file
    system, a full disk, no permission), else ConfigError (not a study database)."""
    code = (getattr(exc, "sqlite_errorcode", None) or 0) & 0xFF
    reason = _SQLITE_REASONS.get(code)
    if reason is None:
        return ConfigError(f"{path}: not a usable study database: {exc}")
    if code in (3, 8, 14):  # say why, where the folder tells
        folder = path.parent
        with contextlib.suppress(OSError):
            if os.statvfs(folder).f_flag & os.ST_RDONLY:
                reason = "read-only file system"
            elif not os.access(folder, os.W_OK) or (
                os.path.exists(path) and not os.access(path, os.W_OK)
            ):
                reason = "permission denied"
    return OutputError(f"{path}: cannot write the study database: {reason}")


def _clip_set_digest(clip_ids: Sequence[str]) -> str:
    return hashlib.sha256("\n".join(sorted(clip_ids)).encode("utf-8")).hexdigest()


class StudyStore:
    """The ratings database of one study. Safe to call from several threads (one lock)."""

    def __init__(self, path: str | Path, clip_ids: Sequence[str]) -> None:
        self.path = Path(path)
        self.clip_ids = frozenset(clip_ids)
        self._lock = threading.Lock()
        ensure_dir(self.path.parent)
        existed = os.path.lexists(self.path)
        try:
            self._db = sqlite3.connect(
                self.path, isolation_level=None, check_same_thread=False, timeout=10.0
            )
            mode = self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.execute("PRAGMA busy_timeout=10000")
            self._db.executescript(_SCHEMA)
            if str(mode).lower() != "wal":
                raise ConfigError(f"{self.path}: SQLite refused WAL mode (got {mode!r})")
            self.journal_mode = str(mode).lower()
            self._check_meta(clip_ids)
        except (sqlite3.Error, ConfigError) as exc:
            if hasattr(self, "_db"):
                self._db.close()
            if not existed:  # a database this call began: nothing of it left behind
                for suffix in ("", "-wal", "-shm", "-journal"):
                    with contextlib.suppress(OSError):
                        os.unlink(f"{self.path}{suffix}")
            if isinstance(exc, ConfigError):
                raise
            raise database_error(self.path, exc) from None

    def _check_meta(self, clip_ids: Sequence[str]) -> None:
        digest = _clip_set_digest(clip_ids)
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                rows = dict(self._db.execute("SELECT key, value FROM meta").fetchall())
                if not rows:
                    self._db.executemany(
                        "INSERT INTO meta (key, value) VALUES (?, ?)",
                        [("schema_version", str(SCHEMA_VERSION)), ("clip_set", digest)],
                    )
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
        if rows and rows.get("schema_version") != str(SCHEMA_VERSION):
            raise ConfigError(
                f"{self.path}: database schema {rows.get('schema_version')!r} is not supported"
            )
        if rows and rows.get("clip_set") != digest:
            raise ConfigError(
                f"{self.path}: this database belongs to a study with other clips than the "
                "manifest; use a new --db for a re-prepared study"
            )

    def close(self) -> None:
        with self._lock:
            self._db.close()

    # participants ---------------------------------------------------------------------------

    def create_participant(self, order: Sequence[str], user_agent: str | None = None) -> str:
        """Register a participant who will see ``order``; return their secret token."""
        order = list(order)
        if sorted(order) != sorted(self.clip_ids) or len(set(order)) != len(order):
            raise ValueError("a participant's order must be a permutation of the study's clips")
        token = secrets.token_urlsafe(24)
        with self._lock:
            self._db.execute(
                "INSERT INTO participants (token_hash, clip_order, created_utc, user_agent) "
                "VALUES (?, ?, ?, ?)",
                (hash_token(token), json.dumps(order), _now(), (user_agent or "")[:300]),
            )
        return token

    def _progress_locked(self, token: str) -> Progress | None:
        row = self._db.execute(
            "SELECT id, clip_order FROM participants WHERE token_hash = ?", (hash_token(token),)
        ).fetchone()
        if row is None:
            return None
        done = self._db.execute(
            "SELECT COUNT(*) FROM ratings WHERE participant_id = ?", (row[0],)
        ).fetchone()[0]
        return Progress(participant=int(row[0]), order=json.loads(row[1]), done=int(done))

    def progress(self, token: str) -> Progress | None:
        """The participant's progress, or None for an unknown token."""
        with self._lock:
            return self._progress_locked(token)

    # ratings --------------------------------------------------------------------------------

    def add_rating(
        self,
        token: str,
        clip_id: str,
        valence: float,
        arousal: float,
        plays: int | None = None,
        response_ms: int | None = None,
    ) -> Progress:
        """Store one rating for the participant's next clip; raise :class:`RatingRejected`."""
        valence = grid_value("valence", valence)
        arousal = grid_value("arousal", arousal)
        if clip_id not in self.clip_ids:
            raise RatingRejected("unknown_clip", f"unknown clip id {clip_id!r}")
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                progress = self._progress_locked(token)
                if progress is None:
                    raise RatingRejected("unknown_participant", "unknown participant")
                if clip_id in progress.order[: progress.done]:
                    raise RatingRejected("already_rated", f"clip {clip_id} is already rated")
                if clip_id != progress.next_clip:
                    raise RatingRejected(
                        "out_of_order", f"clip {clip_id} is not this participant's next clip"
                    )
                now = _now()
                self._db.execute(
                    "INSERT INTO ratings (participant_id, clip_id, position, valence, arousal, "
                    "plays, response_ms, created_utc) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                    (
                        progress.participant,
                        clip_id,
                        progress.done,
                        float(valence),
                        float(arousal),
                        plays,
                        response_ms,
                        now,
                    ),
                )
                if progress.done + 1 == len(progress.order):
                    self._db.execute(
                        "UPDATE participants SET finished_utc = ? WHERE id = ?",
                        (now, progress.participant),
                    )
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
        return Progress(progress.participant, progress.order, progress.done + 1)

    def ratings(self) -> list[RatingRecord]:
        with self._lock:
            return _read_ratings(self._db)

    def counts(self) -> tuple[int, int]:
        """(participants, ratings) stored."""
        with self._lock:
            p = self._db.execute("SELECT COUNT(*) FROM participants").fetchone()[0]
            r = self._db.execute("SELECT COUNT(*) FROM ratings").fetchone()[0]
        return int(p), int(r)


def _read_ratings(db: sqlite3.Connection) -> list[RatingRecord]:
    rows = db.execute(
        "SELECT participant_id, clip_id, position, valence, arousal, plays, response_ms, "
        "created_utc FROM ratings ORDER BY participant_id, position"
    ).fetchall()
    return [RatingRecord(*row) for row in rows]


def read_ratings(db_path: str | Path) -> list[RatingRecord]:
    """All ratings of a study database, opened read-only (safe while the server runs)."""
    db_path = Path(db_path)
    if not db_path.is_file():
        raise DataNotFoundError(f"{db_path}: no study database (has `study serve` run?)")
    try:
        db = sqlite3.connect(f"{db_path.resolve().as_uri()}?mode=ro", uri=True, timeout=10.0)
        try:
            return _read_ratings(db)
        finally:
            db.close()
    except sqlite3.DatabaseError as exc:
        raise ConfigError(f"{db_path}: not a study database: {exc}") from exc
