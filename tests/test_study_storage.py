"""The SQLite ratings store: WAL mode, one rating per clip in the participant's order,
refusals that store nothing, persistence across reopen, read-only access while writing."""

from __future__ import annotations

import sqlite3
import threading

import pytest

from affectmotion.apps.study.storage import RatingRejected, StudyStore, hash_token, read_ratings
from affectmotion.errors import ConfigError

CLIPS = ["clip_0001", "clip_0002", "clip_0003"]


def test_store_accepts_ratings_in_order_and_persists(tmp_path) -> None:
    db = tmp_path / "s.sqlite"
    store = StudyStore(db, CLIPS)
    assert store.journal_mode == "wal"
    assert sqlite3.connect(db).execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    order = ["clip_0002", "clip_0003", "clip_0001"]
    tok = store.create_participant(order, "ua")
    # the token itself is not stored, only its hash
    raw = sqlite3.connect(db).execute("SELECT token_hash FROM participants").fetchall()
    assert raw == [(hash_token(tok),)] and tok not in raw[0][0]
    assert store.progress(tok).next_clip == "clip_0002"
    p = store.add_rating(tok, "clip_0002", 0.25, -0.5, plays=2, response_ms=1200)
    assert p.done == 1 and p.next_clip == "clip_0003"
    # visible to a separate read-only connection while the writer is open
    got = read_ratings(db)
    assert [(r.clip_id, r.position, r.valence, r.arousal, r.plays) for r in got] == [
        ("clip_0002", 0, 0.25, -0.5, 2)
    ]
    store.close()
    again = StudyStore(db, CLIPS)
    assert again.progress(tok).done == 1
    again.add_rating(tok, "clip_0003", 1.0, 1.0)
    again.add_rating(tok, "clip_0001", -1.0, -1.0)
    assert again.progress(tok).finished
    assert again.counts() == (1, 3)


@pytest.mark.parametrize(
    ("clip", "v", "a", "code"),
    [
        ("clip_0002", 1.01, 0.0, "outside_grid"),
        ("clip_0002", 0.0, -1.5, "outside_grid"),
        ("clip_0002", float("nan"), 0.0, "bad_value"),
        ("clip_9999", 0.0, 0.0, "unknown_clip"),
        ("clip_0003", 0.0, 0.0, "out_of_order"),
        ("clip_0001", 0.0, 0.0, "already_rated"),
    ],
)
def test_store_refusals_store_nothing(tmp_path, clip, v, a, code) -> None:
    store = StudyStore(tmp_path / "s.sqlite", CLIPS)
    tok = store.create_participant(["clip_0001", "clip_0002", "clip_0003"])
    store.add_rating(tok, "clip_0001", 0.0, 0.0)
    with pytest.raises(RatingRejected) as info:
        store.add_rating(tok, clip, v, a)
    assert info.value.code == code
    assert store.counts() == (1, 1)
    with pytest.raises(RatingRejected) as info:
        store.add_rating("x" * 32, "clip_0002", 0.0, 0.0)
    assert info.value.code == "unknown_participant"
    assert store.counts() == (1, 1)


def test_store_rejects_a_database_of_another_study(tmp_path) -> None:
    db = tmp_path / "s.sqlite"
    StudyStore(db, CLIPS).close()
    with pytest.raises(ConfigError, match="other clips"):
        StudyStore(db, [*CLIPS, "clip_0004"])
    (tmp_path / "junk.sqlite").write_bytes(b"not a database at all" * 100)
    with pytest.raises(ConfigError, match=r"junk\.sqlite: not a usable study database"):
        StudyStore(tmp_path / "junk.sqlite", CLIPS)
    # a refused file that was there before is left as it was, and so is the other study's
    assert (tmp_path / "junk.sqlite").read_bytes() == b"not a database at all" * 100
    assert StudyStore(db, CLIPS).counts() == (0, 0)
    with pytest.raises(ValueError):
        StudyStore(db, CLIPS).create_participant(["clip_0001", "clip_0001", "clip_0002"])


def test_concurrent_duplicate_submissions_store_exactly_one(tmp_path) -> None:
    """Two store objects (two connections, as two server processes would have) race."""
    db = tmp_path / "s.sqlite"
    a, b = StudyStore(db, CLIPS), StudyStore(db, CLIPS)
    tokens = [a.create_participant(CLIPS) for _ in range(20)]
    results: list[str] = []
    lock = threading.Lock()
    barrier = threading.Barrier(40)

    def submit(store: StudyStore, tok: str) -> None:
        barrier.wait(timeout=30)
        try:
            store.add_rating(tok, "clip_0001", 0.5, 0.5)
            out = "ok"
        except RatingRejected as exc:
            out = exc.code
        with lock:
            results.append(out)

    threads = [threading.Thread(target=submit, args=(s, t)) for t in tokens for s in (a, b)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert sorted(results) == ["already_rated"] * 20 + ["ok"] * 20
    rows = (
        sqlite3.connect(db)
        .execute("SELECT participant_id, COUNT(*) FROM ratings GROUP BY participant_id")
        .fetchall()
    )
    assert len(rows) == 20 and all(n == 1 for _, n in rows)
