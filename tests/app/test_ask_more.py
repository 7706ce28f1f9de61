""" "Ask me more": a finished session asks again, its log records why it had ended and what
the person asked for, and a restarted server replays it to the same session."""

import sqlite3

import numpy as np


def query(client, sid, headers):
    response = client.get(f"/api/sessions/{sid}/query", headers=headers)
    assert response.status_code == 200, response.text
    return response.json()


def answer_open(client, sid, headers, value=0):
    open_query = query(client, sid, headers)
    assert not open_query["done"], open_query
    response = client.post(
        f"/api/sessions/{sid}/answers",
        headers=headers,
        json={"query_id": open_query["query_id"], "answer": value},
    )
    assert response.status_code == 200, response.text
    return open_query


def more(client, sid, headers, questions=3):
    return client.post(f"/api/sessions/{sid}/more", headers=headers, json={"questions": questions})


def test_more_questions_after_the_limit(client, start_session):
    sid, headers = start_session(client, domain="lds", max_queries=2)
    for value in (0, 1):
        answer_open(client, sid, headers, value)
    assert query(client, sid, headers) == {"done": True, "reason": "budget", "n_answers": 2}
    response = more(client, sid, headers, 3)
    assert response.status_code == 200, response.text
    assert response.json()["done"] is False
    numbers = [answer_open(client, sid, headers)["number"] for _ in range(3)]
    assert numbers == [3, 4, 5]
    finished = query(client, sid, headers)
    assert finished["done"] and finished["reason"] == "more" and finished["n_answers"] == 5
    export = client.get(f"/api/sessions/{sid}/export", headers=headers).json()
    assert [q["number"] for q in export["queries"]] == [1, 2, 3, 4, 5]
    (asked,) = export["asked_more"]
    assert (asked["after"], asked["more"], asked["n_answers"]) == ("budget", 3, 2)
    result = client.get(f"/api/sessions/{sid}/result", headers=headers).json()
    assert result["reason"] == "more" and result["n_answers"] == 5


def test_more_questions_after_the_stopping_rule_asks_despite_it(client, start_session):
    sid, headers = start_session(client, domain="lds", max_queries=20, cost=5.0)
    stopped = query(client, sid, headers)  # no question is worth 5 bits
    assert stopped["done"] and stopped["reason"] == "stopping_rule"
    assert more(client, sid, headers, 2).status_code == 200
    first = query(client, sid, headers)
    assert first["number"] == 1 and first["progress"]["max_queries"] == 2
    assert first["progress"]["stops_by_itself"] is False  # the rule had its say
    answer_open(client, sid, headers)
    answer_open(client, sid, headers)
    assert query(client, sid, headers)["reason"] == "more"
    # And once more: the log keeps every request with the reason it followed.
    assert more(client, sid, headers, 1).status_code == 200
    answer_open(client, sid, headers)
    export = client.get(f"/api/sessions/{sid}/export", headers=headers).json()
    assert [(m["after"], m["more"]) for m in export["asked_more"]] == [
        ("stopping_rule", 2),
        ("more", 1),
    ]


def test_more_is_refused_while_asking_and_checked(client, start_session):
    sid, headers = start_session(client, domain="lds", max_queries=3)
    response = more(client, sid, headers)
    assert response.status_code == 409 and "still asking" in response.json()["detail"]
    answer_open(client, sid, headers)
    assert more(client, sid, headers, 0).status_code == 422
    assert more(client, sid, headers, 51).status_code == 422


def test_a_restarted_server_replays_more_to_the_same_session(make_client, start_session):
    first = make_client()
    sid, headers = start_session(first, domain="lds", max_queries=2)
    for value in (0, "about_equal"):
        answer_open(first, sid, headers, value)
    query(first, sid, headers)  # finished: budget
    assert more(first, sid, headers, 3).status_code == 200
    answer_open(first, sid, headers, 1)
    pending = query(first, sid, headers)
    state = first.get(f"/api/sessions/{sid}", headers=headers).json()

    restarted = make_client()  # a new process on the same database
    assert query(restarted, sid, headers) == pending
    assert restarted.get(f"/api/sessions/{sid}", headers=headers).json() == state
    answer_open(restarted, sid, headers, 0)
    # Both replay the same log (the first one catches up on the answer) to the same belief.
    estimates = [
        np.asarray(c.get(f"/api/sessions/{sid}/result", headers=headers).json()["estimate"])
        for c in (first, restarted)
    ]
    np.testing.assert_allclose(estimates[0], estimates[1])


def test_an_old_database_learns_the_more_event(tmp_path):
    from dempref.app.store import Store

    path = tmp_path / "old.sqlite"
    db = sqlite3.connect(path)
    db.executescript(
        """
        CREATE TABLE sessions (id TEXT PRIMARY KEY, token_hash TEXT NOT NULL,
            config TEXT NOT NULL, created REAL NOT NULL, done_reason TEXT, study_id TEXT,
            participant_id TEXT, version INTEGER NOT NULL DEFAULT 0);
        CREATE TABLE events (session_id TEXT NOT NULL REFERENCES sessions(id),
            seq INTEGER NOT NULL,
            kind TEXT NOT NULL CHECK (kind IN ('demonstration', 'answer')),
            query_id TEXT, payload TEXT NOT NULL, created REAL NOT NULL,
            PRIMARY KEY (session_id, seq));
        INSERT INTO sessions VALUES ('s1', 'h', '{}', 0, 'budget', NULL, NULL, 3);
        INSERT INTO events VALUES ('s1', 1, 'answer', 'q1-0', '{"answer": 0}', 0);
        """
    )
    db.commit()
    db.close()
    store = Store(path)
    try:
        assert [e.kind for e in store.events("s1")] == ["answer"]
        assert store.ask_more("s1", {"more": 2}, expect_seq=2) == 2
        assert [e.kind for e in store.events("s1")] == ["answer", "more"]
        assert store.events("s1")[1].payload == {"more": 2, "after": "budget"}
        assert store.version("s1") == (4, None)
    finally:
        store.close()
