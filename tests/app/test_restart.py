"""Kill and restart: `dempref serve` is SIGKILLed mid-session and restarted on the same
database; every session resumes with the same question and nothing is lost."""

import pytest

httpx = pytest.importorskip("httpx2")
pytest.importorskip("uvicorn")


def test_sigkill_and_restart_lose_nothing(server_factory):
    server = server_factory().start()
    with httpx.Client(base_url=server.url, timeout=30) as http:
        sessions = []
        for max_queries in (6, 3):
            body = {"max_queries": max_queries, "cost": 0.0}  # no stop before the answers
            created = http.post("/api/sessions", json=body).json()
            sessions.append((created["id"], {"Authorization": f"Bearer {created['token']}"}))
        http.cookies.clear()
        sid, headers = sessions[0]
        demo = http.post(
            f"/api/sessions/{sid}/demonstrations",
            headers=headers,
            json={"controls": [[0.2, 0.6]] * 50},
        )
        assert demo.status_code == 201
        for value in (0, 1, "about_equal"):
            query = http.get(f"/api/sessions/{sid}/query", headers=headers).json()
            response = http.post(
                f"/api/sessions/{sid}/answers",
                headers=headers,
                json={"query_id": query["query_id"], "answer": value},
            )
            assert response.status_code == 200
        pending = http.get(f"/api/sessions/{sid}/query", headers=headers).json()
        state = http.get(f"/api/sessions/{sid}", headers=headers).json()
        other_sid, other_headers = sessions[1]
        other_pending = http.get(f"/api/sessions/{other_sid}/query", headers=other_headers).json()

    server.kill()  # SIGKILL: no shutdown handlers run
    restarted = server_factory(port=server.port).start()
    with httpx.Client(base_url=restarted.url, timeout=30) as http:
        assert http.get(f"/api/sessions/{sid}/query", headers=headers).json() == pending
        assert http.get(f"/api/sessions/{sid}", headers=headers).json() == state
        assert state["n_answers"] == 3 and state["n_demonstrations"] == 1
        again = http.get(f"/api/sessions/{other_sid}/query", headers=other_headers).json()
        assert again == other_pending
        # Continue to the end.
        while True:
            query = http.get(f"/api/sessions/{sid}/query", headers=headers).json()
            if query["done"]:
                break
            http.post(
                f"/api/sessions/{sid}/answers",
                headers=headers,
                json={"query_id": query["query_id"], "answer": 0},
            ).raise_for_status()
        assert query["reason"] == "budget"
        export = http.get(f"/api/sessions/{sid}/export", headers=headers).json()
        assert [q["number"] for q in export["queries"]] == [1, 2, 3, 4, 5, 6]
        assert len({q["query_id"] for q in export["queries"]}) == 6
        assert len(export["demonstrations"]) == 1


def test_concurrent_answers_to_one_question_count_once(server_factory):
    """Eight clients answer the same question at once: one is taken, seven get 409."""
    from concurrent.futures import ThreadPoolExecutor

    server = server_factory().start()
    with httpx.Client(base_url=server.url, timeout=30) as http:
        created = http.post("/api/sessions", json={"max_queries": 5}).json()
        http.cookies.clear()
        sid, headers = created["id"], {"Authorization": f"Bearer {created['token']}"}
        query = http.get(f"/api/sessions/{sid}/query", headers=headers).json()

    def post(value):
        with httpx.Client(base_url=server.url, timeout=30) as client:
            body = {"query_id": query["query_id"], "answer": value % 2}
            return client.post(f"/api/sessions/{sid}/answers", headers=headers, json=body)

    with ThreadPoolExecutor(8) as pool:
        codes = sorted(r.status_code for r in pool.map(post, range(8)))
    assert codes == [200] + [409] * 7
    with httpx.Client(base_url=server.url, timeout=30) as http:
        export = http.get(f"/api/sessions/{sid}/export", headers=headers).json()
    assert len(export["queries"]) == 1


def test_commits_of_what_can_be_recomputed_skip_the_disk_wait_and_answers_do_not(tmp_path):
    """The pending question and media commit without fsync (synchronous=NORMAL); every other
    commit, an answer's included, waits for the disk (FULL), before and after them."""
    from dempref.app.store import Store

    store = Store(tmp_path / "s.sqlite")
    seen = []
    store._db.set_trace_callback(seen.append)
    try:
        store.create_session("a" * 16, "hash", {"domain": "driver"})
        store.set_pending("a" * 16, "q1-3", {"seq": 0, "index": 3})
        assert store.pending("a" * 16)["index"] == 3
        store.append_event("a" * 16, "answer", {"index": 3, "answer": 0}, query_id="q1-3",
                           expect_seq=1)  # fmt: skip
        sync = [s for s in seen if "synchronous" in s]
        assert sync == ["PRAGMA synchronous=NORMAL", "PRAGMA synchronous=FULL"]
        assert store._db.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL again
        assert len(store.events("a" * 16)) == 1
    finally:
        store.close()
