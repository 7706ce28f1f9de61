"""Several server processes on one database behave as one server: every request decides from
the committed event log, so no answer is lost, none is refused spuriously, and all agree."""

import random
from concurrent.futures import ThreadPoolExecutor

import pytest

httpx = pytest.importorskip("httpx2")


def _create(client, **config):
    # No cost of a question: every session runs to its budget (the stopping rule is not
    # what these tests are about, and the default cost depends on the tuning).
    created = client.post("/api/sessions", json={"max_queries": 6, "cost": 0.0, **config})
    assert created.status_code == 201, created.text
    client.cookies.clear()
    body = created.json()
    return body["id"], {"Authorization": f"Bearer {body['token']}"}


def _answer(client, sid, headers, value=0):
    query = client.get(f"/api/sessions/{sid}/query", headers=headers).json()
    if query["done"]:
        return query, None
    response = client.post(
        f"/api/sessions/{sid}/answers",
        headers=headers,
        json={"query_id": query["query_id"], "answer": value},
    )
    return query, response


def test_a_session_answered_on_another_server_is_current_on_this_one(make_client):
    first, second = make_client(), make_client()
    sid, headers = _create(first)
    asked = first.get(f"/api/sessions/{sid}/query", headers=headers).json()
    query, response = _answer(second, sid, headers)
    assert query["query_id"] == asked["query_id"] and response.status_code == 200
    # The first server must not serve the answered question again, and must take the next one.
    fresh = first.get(f"/api/sessions/{sid}/query", headers=headers).json()
    assert fresh["query_id"] != asked["query_id"]
    assert fresh == second.get(f"/api/sessions/{sid}/query", headers=headers).json()
    _, response = _answer(first, sid, headers, 1)
    assert response.status_code == 200, response.text
    states = [c.get(f"/api/sessions/{sid}", headers=headers).json() for c in (first, second)]
    assert states[0] == states[1] and states[0]["n_answers"] == 2
    stopped = second.post(f"/api/sessions/{sid}/stop", headers=headers)
    assert stopped.json()["done"] is True
    late = first.post(
        f"/api/sessions/{sid}/answers",
        headers=headers,
        json={"query_id": fresh["query_id"], "answer": 0},
    )
    assert late.status_code == 409 and "finished" in late.json()["detail"]


def test_a_random_burst_over_two_servers_loses_nothing_and_refuses_nothing(make_client):
    servers = [make_client(), make_client()]
    sessions = [_create(servers[0]) for _ in range(4)]
    rng = random.Random(0)
    plans = [[rng.randrange(2) for _ in range(12)] for _ in sessions]

    def run(k):
        sid, headers = sessions[k]
        acknowledged, refused = 0, []
        for pick in plans[k]:
            query, response = _answer(servers[pick], sid, headers, pick)
            if response is None:
                break
            if response.status_code == 200:
                acknowledged += 1
            else:
                refused.append(response.text)
        return acknowledged, refused

    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(run, range(len(sessions))))
    assert [refused for _, refused in results] == [[]] * len(sessions)
    store = servers[0].app.state.manager.store
    for (sid, headers), (acknowledged, _) in zip(sessions, results, strict=True):
        assert acknowledged == 6  # each session ran to its budget
        stored = [e for e in store.events(sid) if e.kind == "answer"]
        assert len(stored) == acknowledged
        views = [s.get(f"/api/sessions/{sid}", headers=headers).json() for s in servers]
        assert views[0] == views[1] and views[0]["n_answers"] == 6 and views[0]["done"]


def test_concurrent_answers_to_one_question_on_two_servers_count_once(make_client):
    servers = [make_client(), make_client()]
    sid, headers = _create(servers[0])
    query = servers[1].get(f"/api/sessions/{sid}/query", headers=headers).json()

    def post(k):
        return (
            servers[k % 2]
            .post(
                f"/api/sessions/{sid}/answers",
                headers=headers,
                json={"query_id": query["query_id"], "answer": k % 2},
            )
            .status_code
        )

    with ThreadPoolExecutor(6) as pool:
        codes = sorted(pool.map(post, range(6)))
    assert codes == [200] + [409] * 5
    assert len(servers[0].app.state.manager.store.events(sid)) == 1


def test_serve_with_two_workers_answers_a_burst_without_loss_or_spurious_409(server_factory):
    server = server_factory(extra=["--workers", "2"]).start(timeout=120)

    def session(k):
        acknowledged, refused = 0, []
        with httpx.Client(base_url=server.url, timeout=60) as http:
            created = http.post("/api/sessions", json={"max_queries": 4, "cost": 0.0}).json()
            headers = {"Authorization": f"Bearer {created['token']}"}
        for _ in range(4):
            with httpx.Client(base_url=server.url, timeout=60) as http:  # a new connection
                query = http.get(f"/api/sessions/{created['id']}/query", headers=headers).json()
            with httpx.Client(base_url=server.url, timeout=60) as http:
                response = http.post(
                    f"/api/sessions/{created['id']}/answers",
                    headers=headers,
                    json={"query_id": query["query_id"], "answer": k % 2},
                )
            if response.status_code == 200:
                acknowledged += 1
            else:
                refused.append(response.text)
        return created["id"], acknowledged, refused

    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(session, range(4)))
    assert [r[2] for r in results] == [[]] * 4 and [r[1] for r in results] == [4] * 4
    import sqlite3

    with sqlite3.connect(server.db) as db:
        (stored,) = db.execute("SELECT COUNT(*) FROM events WHERE kind = 'answer'").fetchone()
    assert stored == 16


def test_a_database_written_before_session_versions_replays_in_full(make_client, tmp_path):
    """Sessions of an older database (no ``version`` column) are replayed, not left empty."""
    import sqlite3

    first = make_client()
    sid, headers = _create(first)
    _answer(first, sid, headers)
    state = first.get(f"/api/sessions/{sid}", headers=headers).json()
    db = tmp_path / "app.sqlite"
    with sqlite3.connect(db) as connection:  # as an older dempref left it
        connection.execute("ALTER TABLE sessions DROP COLUMN version")
    assert make_client().get(f"/api/sessions/{sid}", headers=headers).json() == state


@pytest.mark.parametrize("domain", ["lunar_lander", "fetch"])
def test_a_teleoperation_episode_stepped_on_two_servers_is_one_episode(
    make_client, start_session, domain
):
    """Steps alternating between two processes reach the poses one process reaches."""
    first, second = make_client(), make_client()
    action = [0.6, 0.3] if domain == "lunar_lander" else [0.5, -0.4, 0.2]

    def episode(clients):
        sid, auth = start_session(clients[0], domain=domain)
        started = clients[0].post(f"/api/sessions/{sid}/teleop", headers=auth)
        assert started.status_code == 201, started.text
        url = f"/api/sessions/{sid}/teleop/{started.json()['teleop_id']}"
        poses = []
        for k in range(6):
            client = clients[k % len(clients)]
            step = client.post(url + "/step", json={"action": action, "repeat": 3}, headers=auth)
            assert step.status_code == 200, step.text
            poses += step.json()["poses"]
            assert step.json()["t"] == len(poses)
        return sid, auth, url, poses

    _, _, _, alone = episode([first])
    sid, auth, url, shared = episode([first, second])
    assert len(shared) == len(alone) == 18
    assert shared == alone  # the same simulator states, exactly
    # Closed on one server, the episode is gone on the other one too.
    assert second.delete(url, headers=auth).status_code == 204
    step = first.post(url + "/step", json={"action": action}, headers=auth)
    assert step.status_code == 404, step.text
