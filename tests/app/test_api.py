"""The HTTP API: every endpoint, every bad input, tokens, persistence and replay."""

import io

import numpy as np
import pytest

from dempref.core.strategies import STRATEGY_NAMES

pytest.importorskip("fastapi")
pytest.importorskip("httpx2")


def open_query(client, sid, headers):
    response = client.get(f"/api/sessions/{sid}/query", headers=headers)
    assert response.status_code == 200, response.text
    return response.json()


def answer(client, sid, headers, query_id, value):
    body = {"query_id": query_id, "answer": value}
    return client.post(f"/api/sessions/{sid}/answers", headers=headers, json=body)


# ----- schema, pages ----------------------------------------------------------------------
def test_openapi_lists_the_api(client):
    paths = client.get("/openapi.json").json()["paths"]
    for path in [
        "/api/sessions",
        "/api/sessions/{session_id}",
        "/api/sessions/{session_id}/demonstrations",
        "/api/sessions/{session_id}/query",
        "/api/sessions/{session_id}/answers",
        "/api/sessions/{session_id}/export",
        "/api/studies",
    ]:
        assert path in paths


def test_front_end_is_served(client):
    page = client.get("/")
    assert page.status_code == 200 and "app.js" in page.text
    assert client.get("/static/app.js").status_code == 200
    assert client.get("/static/../server.py").status_code == 404
    domains = client.get("/api/domains").json()
    assert domains["default"] == "driver" and "lds" in domains["domains"]
    assert not any(name.endswith("_test") for name in domains["domains"])
    assert domains["acquisitions"] == list(STRATEGY_NAMES)  # what the library offers
    assert domains["query_types"] == ["strict", "weak"]  # rankings are not a button each


# ----- sessions ------------------------------------------------------------------------------
def test_create_session_returns_id_token_and_cookie(client):
    response = client.post("/api/sessions", json={"domain": "driver"})
    assert response.status_code == 201
    body = response.json()
    assert set(body) == {"id", "token"} and len(body["token"]) >= 40
    assert client.cookies.get(f"dempref_{body['id']}") == body["token"]
    # The browser's cookie authorizes without a header.
    state = client.get(f"/api/sessions/{body['id']}").json()
    assert state["n_answers"] == 0 and state["config"]["choice"] == "weak"
    assert state["config"]["acquisition"] == "information" and state["done"] is False


def test_tokens_are_unguessable_and_distinct(client, start_session):
    tokens = {client.post("/api/sessions", json={}).json()["token"] for _ in range(5)}
    assert len(tokens) == 5


@pytest.mark.parametrize(
    "body",
    [
        {"max_queries": "5"},  # wrong type (no coercion)
        {"max_queries": 5.5},
        {"max_queries": 0},  # out of range
        {"max_queries": 100_000},
        {"cost": -1},
        {"query_type": "ranking"},
        {"acquisition": "magic"},
        {"cost_kind": "other"},
        {"surprise": 1},  # unknown field
        {"domain": 3},
        {"domain": "x" * 500},
        [],
    ],
)
def test_create_session_rejects_bad_fields(client, body):
    response = client.post("/api/sessions", json=body)
    assert response.status_code == 422
    assert response.json()["detail"]


def test_create_session_rejects_unknown_domain(client):
    """The schema lists the domains (a pattern), so an unknown one is a 422 naming them."""
    response = client.post("/api/sessions", json={"domain": "spaceship"})
    assert response.status_code == 422
    assert "domain" in response.json()["detail"] and "lunar_lander" in response.json()["detail"]


@pytest.mark.parametrize(
    "raw",
    [b"{", b'{"cost": NaN}', b'{"cost": Infinity}', b'{"cost": -Infinity}', b'{"cost": 1e999}',
     b"not json", b"\xff\xfe"],
)  # fmt: skip
def test_malformed_and_non_finite_json_is_rejected(client, raw):
    response = client.post(
        "/api/sessions", content=raw, headers={"Content-Type": "application/json"}
    )
    assert 400 <= response.status_code < 500
    assert response.json()["detail"]


def test_oversized_body_is_rejected(client, start_session):
    response = client.post(
        "/api/sessions",
        content=b'{"domain": "' + b"x" * (2 << 20) + b'"}',
        headers={"Content-Type": "application/json"},
    )
    assert response.status_code == 413
    sid, headers = start_session(client)
    huge = {"controls": [[0.0, 0.0]] * 200_000}
    response = client.post(f"/api/sessions/{sid}/demonstrations", headers=headers, json=huge)
    assert response.status_code == 413


def test_tokens_guard_every_session_endpoint(client, start_session):
    sid, headers = start_session(client)
    other, other_headers = start_session(client)
    query = open_query(client, sid, headers)
    calls = [
        ("get", f"/api/sessions/{sid}", None),
        ("get", f"/api/sessions/{sid}/query", None),
        ("post", f"/api/sessions/{sid}/answers", {"query_id": query["query_id"], "answer": 0}),
        ("post", f"/api/sessions/{sid}/demonstrations", {"params": [0.0] * 10}),
        ("get", f"/api/sessions/{sid}/gallery", None),
        ("post", f"/api/sessions/{sid}/stop", None),
        ("get", f"/api/sessions/{sid}/result", None),
        ("get", f"/api/sessions/{sid}/result/weights.png", None),
        ("get", f"/api/sessions/{sid}/export", None),
        ("get", f"/api/sessions/{sid}/media/t0", None),
        ("get", f"/api/sessions/{sid}/media/t0/animation.gif", None),
    ]
    for method, url, body in calls:
        kwargs = {"json": body} if body is not None else {}
        assert getattr(client, method)(url, **kwargs).status_code == 403, url  # no token
        wrong = getattr(client, method)(url, headers=other_headers, **kwargs)
        assert wrong.status_code == 403, url  # another session's token
        forged = {"Authorization": "Bearer " + "A" * 43}
        assert getattr(client, method)(url, headers=forged, **kwargs).status_code == 403, url
    # Nothing changed in the session.
    state = client.get(f"/api/sessions/{sid}", headers=headers).json()
    assert state["n_answers"] == 0 and state["n_demonstrations"] == 0 and not state["done"]
    assert client.get("/api/sessions/0123456789abcdef", headers=headers).status_code == 404
    assert client.get("/api/sessions/..%2F..%2Fetc", headers=headers).status_code == 404
    assert client.get(f"/api/sessions/{other}", headers=other_headers).status_code == 200


# ----- questions and answers ----------------------------------------------------------------
@pytest.mark.parametrize("acquisition", ["volume", "information"])
def test_a_person_is_never_asked_the_same_query_twice(client, start_session, acquisition):
    # Four trajectories make six pairs; volume removal would happily re-ask its favourite.
    domain = _upload(client).json()["domain"]
    sid, headers = start_session(client, domain=domain, acquisition=acquisition, max_queries=6)
    shown = []
    for _ in range(6):
        query = open_query(client, sid, headers)
        shown.append(frozenset(o["trajectory"] for o in query["options"]))
        assert answer(client, sid, headers, query["query_id"], 0).status_code == 200
    assert len(set(shown)) == 6


def test_query_is_stable_until_answered(client, start_session):
    sid, headers = start_session(client, max_queries=5)
    first = open_query(client, sid, headers)
    assert first["done"] is False
    assert open_query(client, sid, headers)["query_id"] == first["query_id"]
    assert len(first["options"]) == 2
    for option in first["options"]:
        assert set(option["features"]) == {"lane", "speed", "heading", "collision"}
        assert option["media_url"].startswith(f"/api/sessions/{sid}/media/")
    assert first["explanation"]["text"]
    assert first["answers"] == [0, 1, "about_equal"]
    assert first["progress"]["value"] > 0
    response = answer(client, sid, headers, first["query_id"], 0)
    assert response.status_code == 200 and response.json()["n_answers"] == 1
    second = open_query(client, sid, headers)
    assert second["query_id"] != first["query_id"] and second["number"] == 2


def test_answering_twice_or_stale_changes_nothing(client, start_session):
    sid, headers = start_session(client, max_queries=5)
    first = open_query(client, sid, headers)
    assert answer(client, sid, headers, first["query_id"], 1).status_code == 200
    before = client.get(f"/api/sessions/{sid}", headers=headers).json()
    pending = open_query(client, sid, headers)
    again = answer(client, sid, headers, first["query_id"], 0)
    assert again.status_code == 409 and "already answered" in again.json()["detail"]
    unknown = answer(client, sid, headers, "q99-1", 0)
    assert unknown.status_code == 409 and "not the open question" in unknown.json()["detail"]
    after = client.get(f"/api/sessions/{sid}", headers=headers).json()
    assert after == before
    assert open_query(client, sid, headers)["query_id"] == pending["query_id"]
    manager = client.app.state.manager
    assert len(manager.store.events(sid)) == 1


@pytest.mark.parametrize(
    "value, status",
    [(2, 422), (-1, 422), ("yes", 422), (True, 422), (0.5, 422), (None, 422), ([0], 422)],
)
def test_bad_answers_are_rejected(client, start_session, value, status):
    sid, headers = start_session(client)
    query = open_query(client, sid, headers)
    response = answer(client, sid, headers, query["query_id"], value)
    assert response.status_code == status and response.json()["detail"]
    assert client.get(f"/api/sessions/{sid}", headers=headers).json()["n_answers"] == 0


def test_a_whole_number_written_as_a_float_is_the_integer_json_schema_says_it_is(
    client, start_session
):
    """JSON Schema counts 1.0 as an integer; the schema says "integer", so it is taken."""
    sid, headers = start_session(client)
    query = open_query(client, sid, headers)
    response = answer(client, sid, headers, query["query_id"], 1.0)
    assert response.status_code == 200, response.text
    assert client.app.state.manager.store.events(sid)[-1].payload["answer"] == 1
    created = client.post("/api/sessions", json={"max_queries": 7.0})
    assert created.status_code == 201
    for bad in (7.5, True, "7"):
        assert client.post("/api/sessions", json={"max_queries": bad}).status_code == 422


@pytest.mark.parametrize("body", [{"answer": 0}, {"query_id": 5, "answer": 0}, {}, {"x": 1}])
def test_answer_body_is_validated(client, start_session, body):
    sid, headers = start_session(client)
    response = client.post(f"/api/sessions/{sid}/answers", headers=headers, json=body)
    assert response.status_code == 422


def test_about_equal_only_for_weak_queries(client, start_session):
    sid, headers = start_session(client)
    query = open_query(client, sid, headers)
    assert answer(client, sid, headers, query["query_id"], "about_equal").status_code == 200
    strict, strict_headers = start_session(client, query_type="strict")
    query = open_query(client, strict, strict_headers)
    assert query["answers"] == [0, 1]
    response = answer(client, strict, strict_headers, query["query_id"], "about_equal")
    assert response.status_code == 400


def test_budget_ends_the_session(client, start_session):
    sid, headers = start_session(client, max_queries=2)
    for value in (0, 1):
        query = open_query(client, sid, headers)
        assert answer(client, sid, headers, query["query_id"], value).status_code == 200
    done = open_query(client, sid, headers)
    assert done == {"done": True, "reason": "budget", "n_answers": 2}
    assert answer(client, sid, headers, "q3-1", 0).status_code == 409
    demo = client.post(
        f"/api/sessions/{sid}/demonstrations", headers=headers, json={"params": [0.0] * 10}
    )
    assert demo.status_code == 409


def test_optimal_stopping_ends_the_session(client, start_session):
    sid, headers = start_session(client, cost=50.0)
    assert open_query(client, sid, headers) == {
        "done": True,
        "reason": "stopping_rule",
        "n_answers": 0,
    }


def test_person_can_stop(client, start_session):
    sid, headers = start_session(client)
    open_query(client, sid, headers)
    state = client.post(f"/api/sessions/{sid}/stop", headers=headers).json()
    assert state["done"] and state["reason"] == "user"
    assert open_query(client, sid, headers)["done"] is True


@pytest.mark.parametrize("acquisition", [n for n in STRATEGY_NAMES if n != "information"])
def test_other_acquisitions(client, start_session, acquisition):
    """Every strategy of the library, offered by the app's schema, asks and takes answers."""
    sid, headers = start_session(client, acquisition=acquisition, cost=0.5)
    for _ in range(2):
        query = open_query(client, sid, headers)
        assert query["done"] is False  # no optimal stopping without information gain
        assert answer(client, sid, headers, query["query_id"], 0).status_code == 200


# ----- demonstrations -----------------------------------------------------------------------
def test_demonstrations_by_controls_params_and_trajectory(client, start_session):
    sid, headers = start_session(client)
    url = f"/api/sessions/{sid}/demonstrations"
    prior = client.get(f"/api/sessions/{sid}", headers=headers).json()["estimate"]
    r = client.post(url, headers=headers, json={"controls": [[0.0, 0.4]] * 50})
    assert r.status_code == 201 and r.json()["n_demonstrations"] == 1
    assert len(r.json()["features"]) == 4
    r = client.post(url, headers=headers, json={"controls": [[0.1, 0.4]] * 20})  # cut short
    assert r.status_code == 201
    r = client.post(url, headers=headers, json={"params": [0.0, 0.5] * 5})
    assert r.status_code == 201
    gallery = client.get(f"/api/sessions/{sid}/gallery?n=4", headers=headers).json()
    assert len(gallery["trajectories"]) == 4
    pick = gallery["trajectories"][0]["trajectory"]
    r = client.post(url, headers=headers, json={"trajectory": pick})
    assert r.status_code == 201 and r.json()["n_demonstrations"] == 4
    state = client.get(f"/api/sessions/{sid}", headers=headers).json()
    assert state["n_demonstrations"] == 4 and state["estimate"] != prior
    meta = client.get(f"/api/sessions/{sid}/media/d1", headers=headers).json()
    assert meta["kind"] == "drawn" and meta["drawer"] == "road" and meta["n_frames"] == 51
    assert meta["states"][0] == [0.0, -0.3, np.pi / 2, 0.4]


@pytest.mark.parametrize("likelihood", ["normalized", "paper"])
def test_a_demonstration_is_compared_with_the_sessions_trajectories(
    client, start_session, likelihood
):
    sid, headers = start_session(client, demo_likelihood=likelihood)
    url = f"/api/sessions/{sid}/demonstrations"
    assert client.post(url, headers=headers, json={"params": [0.0, 0.5] * 5}).status_code == 201
    learner = client.app.state.manager.live(sid).learner
    belief = learner.belief
    assert belief.demo_likelihood == likelihood and belief.n_answers == 0
    if likelihood == "paper":
        assert belief.demo_normalizer is None and belief.beta_demo == 1.0
        return
    assert belief.beta_demo == 5.0
    trajectories = learner.query_set.trajectory_features
    rows = {tuple(r) for r in np.round(trajectories, 12)}
    assert len(belief.demo_normalizer) == min(len(trajectories), 1000)
    assert all(tuple(r) in rows for r in np.round(belief.demo_normalizer, 12))


@pytest.mark.parametrize(
    "body, status",
    [
        ({}, 400),
        ({"params": [0.0] * 10, "trajectory": 1}, 400),
        ({"params": [0.0] * 3}, 400),  # wrong length
        ({"params": [5.0] * 10}, 400),  # out of bounds
        ({"controls": [[0.0, 0.0, 0.0]] * 50}, 400),  # wrong width
        ({"controls": [[0.0, 0.0]] * 51}, 400),  # too long
        ({"controls": [[3.0, 0.0]] * 50}, 400),  # out of bounds
        ({"controls": []}, 400),
        ({"controls": [["a", 0.0]] * 50}, 422),
        ({"controls": [[0.0, 0.0]] * 10 + [[0.0]]}, 400),  # ragged
        ({"trajectory": 10**9}, 400),
        ({"trajectory": -1}, 422),
        ({"params": "0,0"}, 422),
    ],
)
def test_bad_demonstrations_are_rejected(client, start_session, body, status):
    sid, headers = start_session(client)
    response = client.post(f"/api/sessions/{sid}/demonstrations", headers=headers, json=body)
    assert response.status_code == status, response.text
    assert response.json()["detail"]
    assert client.get(f"/api/sessions/{sid}", headers=headers).json()["n_demonstrations"] == 0


def test_non_finite_demonstration_is_rejected(client, start_session):
    sid, headers = start_session(client)
    raw = b'{"params": [0, 0, 0, 0, 0, 0, 0, 0, 0, NaN]}'
    response = client.post(
        f"/api/sessions/{sid}/demonstrations",
        headers={**headers, "Content-Type": "application/json"},
        content=raw,
    )
    assert response.status_code == 422


def test_demonstrations_come_before_questions(client, start_session):
    sid, headers = start_session(client)
    query = open_query(client, sid, headers)
    answer(client, sid, headers, query["query_id"], 0)
    response = client.post(
        f"/api/sessions/{sid}/demonstrations", headers=headers, json={"params": [0.0] * 10}
    )
    assert response.status_code == 409 and "Theorem 2" in response.json()["detail"]


def test_demonstration_changes_the_pending_query(client, start_session):
    sid, headers = start_session(client)
    before = open_query(client, sid, headers)
    client.post(
        f"/api/sessions/{sid}/demonstrations", headers=headers, json={"params": [0.0, 1.0] * 5}
    )
    after = open_query(client, sid, headers)
    assert after["query_id"] != before["query_id"]
    assert answer(client, sid, headers, before["query_id"], 0).status_code == 409


# ----- result, export, media ------------------------------------------------------------------
def test_result_plot_and_exports(client, start_session):
    sid, headers = start_session(client, max_queries=2)
    client.post(
        f"/api/sessions/{sid}/demonstrations", headers=headers, json={"params": [0.0, 1.0] * 5}
    )
    for value in (0, "about_equal"):
        query = open_query(client, sid, headers)
        answer(client, sid, headers, query["query_id"], value)
    result = client.get(f"/api/sessions/{sid}/result", headers=headers).json()
    assert result["done"] and result["reason"] == "budget"
    assert len(result["estimate"]) == 4 and len(result["std"]) == 4
    assert np.asarray(result["samples"]).shape == (100, 4)
    choice = result["robot_choice"]
    assert set(choice["features"]) == {"lane", "speed", "heading", "collision"}
    player = client.get(choice["player_url"], headers=headers)
    assert player.status_code == 200 and player.json()["n_frames"] == 51
    png = client.get(result["plot_url"], headers=headers)
    assert png.status_code == 200 and png.content.startswith(b"\x89PNG")
    export = client.get(f"/api/sessions/{sid}/export", headers=headers).json()
    assert len(export["demonstrations"]) == 1 and len(export["queries"]) == 2
    assert [q["answer_label"] for q in export["queries"]] == ["A", "about_equal"]
    assert all(q["seconds_to_answer"] >= 0 for q in export["queries"])
    assert np.asarray(export["belief_samples"]).shape == (100, 4)
    url = f"/api/sessions/{sid}/export?format=csv"
    queries = client.get(url + "&part=queries", headers=headers).text.splitlines()
    assert len(queries) == 3 and queries[0].startswith("number,query_id")
    demos = client.get(url + "&part=demonstrations", headers=headers).text.splitlines()
    assert len(demos) == 2
    samples = client.get(url + "&part=samples", headers=headers).text.splitlines()
    assert len(samples) == 101
    assert client.get(url + "&part=nope", headers=headers).status_code == 422
    bad = client.get(f"/api/sessions/{sid}/export?format=xml", headers=headers)
    assert bad.status_code == 422


def test_media_come_only_from_the_store(client, start_session):
    sid, headers = start_session(client, domain="lds")
    query = open_query(client, sid, headers)
    meta = client.get(query["options"][0]["player_url"], headers=headers).json()
    # LDS is drawn by the browser from its states: 26 states of 6 values.
    assert meta["kind"] == "drawn" and meta["drawer"] == "state-plots" and meta["n_frames"] == 26
    assert np.asarray(meta["states"]).shape == (26, 6)
    strip = client.get(meta["strip_url"], headers=headers)
    assert strip.status_code == 200 and strip.headers["content-type"] == "image/jpeg"
    gif = client.get(query["options"][0]["media_url"], headers=headers)
    assert gif.status_code == 200 and gif.content.startswith(b"GIF8")
    base = f"/api/sessions/{sid}/media"
    for path in [
        "/t99999999",
        "/x1",
        "/..%2F..%2Fetc%2Fpasswd",
        "/t0/..%2F..%2Fserver.py",
        "/t0/passwd",
        "/t0/strip.png",
        "/d1",  # no demonstration yet
        "/r5",
    ]:
        response = client.get(base + path, headers=headers)
        assert response.status_code == 404, path
    assert client.get(f"/api/sessions/{sid}/media/../../../etc/passwd").status_code == 404


# ----- persistence and replay -----------------------------------------------------------------
def test_restarted_server_replays_the_same_belief_and_question(make_client, start_session):
    first = make_client()
    sid, headers = start_session(first, max_queries=10)
    first.post(
        f"/api/sessions/{sid}/demonstrations", headers=headers, json={"params": [0.2, 0.8] * 5}
    )
    for value in (0, 1, "about_equal"):
        query = open_query(first, sid, headers)
        answer(first, sid, headers, query["query_id"], value)
    pending = open_query(first, sid, headers)
    state = first.get(f"/api/sessions/{sid}", headers=headers).json()
    samples = first.app.state.manager.live(sid).learner.samples.weights.copy()

    second = make_client()  # a fresh process: nothing in memory, same database
    assert open_query(second, sid, headers) == pending
    assert second.get(f"/api/sessions/{sid}", headers=headers).json() == state
    replayed = second.app.state.manager.live(sid).learner.samples.weights
    np.testing.assert_array_equal(replayed, samples)
    # Both continue identically.
    assert answer(second, sid, headers, pending["query_id"], 0).status_code == 200
    next_second = open_query(second, sid, headers)
    assert answer(first, sid, headers, pending["query_id"], 0).status_code == 409  # stored
    third = make_client()
    assert open_query(third, sid, headers) == next_second


# ----- uploaded trajectory sets ---------------------------------------------------------------
def _upload(client, n=4, d=3, files=None, features=None):
    from dempref.util import media

    buffer = io.BytesIO()
    rng = np.random.default_rng(0)
    np.savez(buffer, features=rng.normal(size=(n, d)) if features is None else features)
    frames = [np.full((16, 16, 3), 40 * k, dtype=np.uint8) for k in range(5)]
    gif = media.gif(frames, 5.0)
    if files is None:
        files = [(f"traj{i}.gif", gif) for i in range(n)]
    parts = [("features", ("set.npz", buffer.getvalue(), "application/octet-stream"))]
    parts += [("media", (name, data, "image/gif")) for name, data in files]
    return client.post("/api/trajectory-sets", files=parts, data={"names": "a,b,c"})


def test_uploaded_trajectory_set(client, start_session):
    response = _upload(client)
    assert response.status_code == 201, response.text
    domain = response.json()["domain"]
    sid, headers = start_session(client, domain=domain)
    state = client.get(f"/api/sessions/{sid}", headers=headers).json()
    assert state["feature_names"] == ["a", "b", "c"] and state["teleoperation"] is False
    r = client.post(f"/api/sessions/{sid}/demonstrations", headers=headers, json={"trajectory": 2})
    assert r.status_code == 201
    r = client.post(f"/api/sessions/{sid}/demonstrations", headers=headers, json={"params": [0.0]})
    assert r.status_code == 400
    query = open_query(client, sid, headers)
    meta = client.get(query["options"][0]["player_url"], headers=headers).json()
    assert meta["kind"] == "strip" and meta["n_frames"] == 5
    gif = client.get(query["options"][1]["media_url"], headers=headers)
    assert gif.status_code == 200 and gif.content.startswith(b"GIF8")
    assert answer(client, sid, headers, query["query_id"], 1).status_code == 200


def test_bad_uploads_are_rejected(client):
    assert _upload(client, files=[("a.gif", b"GIF89a")] * 3).status_code == 400  # count
    assert _upload(client, files=[(f"{i}.txt", b"x") for i in range(4)]).status_code == 400
    assert _upload(client, files=[(f"{i}.gif", b"nope") for i in range(4)]).status_code == 400
    bad = np.full((4, 3), np.nan)
    assert _upload(client, features=bad).status_code == 400
    response = client.post(
        "/api/trajectory-sets",
        files=[("features", ("x.npz", b"not a zip", "application/octet-stream"))]
        + [("media", ("a.gif", b"GIF", "image/gif"))],
    )
    assert response.status_code == 400
    assert client.post("/api/trajectory-sets").status_code == 422
    assert client.post("/api/sessions", json={"domain": "upload:nothing"}).status_code == 422
    missing = client.post("/api/sessions", json={"domain": "upload:0123456789abcdef"})
    assert missing.status_code == 404 and "no such uploaded" in missing.json()["detail"]


def test_oversized_upload_is_rejected(make_client):
    small = make_client(max_upload=10_000)
    big = [(f"{i}.gif", b"G" * 5000) for i in range(4)]
    assert _upload(small, files=big).status_code == 413


# ----- server settings ------------------------------------------------------------------------
def test_selection_threads_reach_the_sessions_learners(make_client, start_session):
    client = make_client(selection_threads=1)
    sid, headers = start_session(client)
    assert open_query(client, sid, headers)["done"] is False
    assert client.app.state.manager.live(sid).learner.n_threads == 1


@pytest.mark.parametrize("setting", ["selection_threads", "compute_threads"])
def test_bad_thread_settings_are_rejected_by_name(tmp_path, setting):
    from dempref.app.server import create_app
    from dempref.errors import InputError

    with pytest.raises(InputError, match=setting):
        create_app(tmp_path / "app.sqlite", prerender=False, **{setting: 0})


# ----- defaults, resuming, words, failed media ---------------------------------------------
def test_the_default_cost_is_the_domains_tuned_epsilon(client, start_session):
    from dempref.app.facts import default_costs

    linear_costs = default_costs("linear")
    listed = client.get("/api/domains").json()["default_costs"]
    assert listed == {name: linear_costs[name] for name in listed}
    assert set(linear_costs) >= {"driver", "lds", "lunar_lander", "tosser", "fetch"}
    sid, headers = start_session(client, domain="lds", cost=None)  # no cost given
    config = client.get(f"/api/sessions/{sid}", headers=headers).json()["config"]
    assert config["cost"] == linear_costs["lds"] > 0
    sid, headers = start_session(client, domain="lds", cost=0.0)  # an explicit cost wins
    assert client.get(f"/api/sessions/{sid}", headers=headers).json()["config"]["cost"] == 0.0


def test_a_gp_session_gets_the_cost_tuned_for_a_gp_reward(client, start_session):
    from dempref.app.facts import default_costs

    linear_costs, gp_costs = default_costs("linear"), default_costs("gp")
    by_reward = client.get("/api/domains").json()["default_costs_by_reward"]
    assert by_reward["linear"] == client.get("/api/domains").json()["default_costs"]
    assert by_reward["gp"] == {name: gp_costs[name] for name in by_reward["gp"]}
    assert set(gp_costs) == set(linear_costs)
    sid, headers = start_session(client, domain="lds", reward="gp", cost=None)
    config = client.get(f"/api/sessions/{sid}", headers=headers).json()["config"]
    assert config["cost"] == gp_costs["lds"] != linear_costs["lds"]


def test_a_resume_link_opens_the_session_in_another_browser(make_client, start_session):
    first = make_client()
    sid, headers = start_session(first)
    link = first.get(f"/api/sessions/{sid}/resume-link", headers=headers).json()["url"]
    assert link.startswith(f"/#/resume/{sid}/")
    token = link.rsplit("/", 1)[1]
    assert headers["Authorization"] == f"Bearer {token}"
    other = make_client()  # no cookie: the session is closed to it, with a way in
    refused = other.get(f"/api/sessions/{sid}")
    assert refused.status_code == 403 and "resume link" in refused.json()["detail"]
    resumed = other.post(
        f"/api/sessions/{sid}/resume", headers={"Authorization": f"Bearer {token}"}
    )
    assert resumed.status_code == 200 and resumed.json()["id"] == sid
    assert other.get(f"/api/sessions/{sid}").status_code == 200  # by its cookie now
    assert other.post(f"/api/sessions/{sid}/resume").status_code == 200  # the cookie suffices
    assert make_client().post(f"/api/sessions/{sid}/resume").status_code == 403
    assert first.get(f"/api/sessions/{sid}/resume-link").status_code == 403  # no token


def test_demonstrations_and_the_robots_choice_are_described_in_words(client, start_session):
    sid, headers = start_session(client, max_queries=1)
    kept = client.post(
        f"/api/sessions/{sid}/demonstrations", headers=headers, json={"params": [0.0, 1.0] * 5}
    ).json()
    assert kept["description"].startswith("Compared with the robot's random tries, it ")
    assert "+" not in kept["description"]  # words, not raw feature numbers
    query = open_query(client, sid, headers)
    answer(client, sid, headers, query["query_id"], 0)
    result = client.get(f"/api/sessions/{sid}/result", headers=headers).json()
    assert "random tries" in result["robot_choice"]["description"]


def test_describe_names_the_extreme_features_against_a_brute_force_rank():
    from dempref.app.explain import describe, feature_phrase, lower_phrase

    rng = np.random.default_rng(0)
    reference = rng.normal(size=(400, 4))
    names = ["lane", "speed", "heading", "collision"]
    trajectory = np.array([3.0, -3.0, 0.01, 0.6])  # top, bottom, middle, 73rd percentile
    ranks = [np.mean([r < trajectory[i] for r in reference[:, i]]) for i in range(4)]
    assert ranks[0] > 0.99 and ranks[1] < 0.01 and 0.25 < ranks[2] < 0.75
    text = describe("driver", names, trajectory, reference)
    assert feature_phrase("driver", "lane") in text and lower_phrase("driver", "speed") in text
    typical = "Typical in heading along the road and closeness to the other car."
    assert text.endswith(typical) == (ranks[3] < 0.75)  # the features named in words
    assert describe("driver", names, np.median(reference, axis=0), reference).startswith(
        "A typical try"
    )
    # Without a reference set: each feature as its quantity, in the domain's units. By hand:
    # sqrt(-ln(6 * 0.15343634) / 30) / 0.17 = 0.309 lane widths; acos(16 * 0.06112367) = 12.0°.
    alone = describe("driver", ["lane", "heading"], np.array([6.0, 16.0]))
    assert alone == "keeping to a lane centre: 0.31 lane widths; heading along the road: 12°"


def test_a_failed_render_is_a_503_with_words_and_its_pick_is_refused(
    client, start_session, monkeypatch
):
    from dempref.app.players import Players
    from dempref.domains._mujoco import RenderingUnavailable

    def fail(self, session_id, config, key):
        raise RenderingUnavailable("offscreen MuJoCo rendering is unavailable (no EGL)")

    monkeypatch.setattr(Players, "_frames", fail)
    sid, headers = start_session(client, domain="tosser")
    tried = client.get(f"/api/sessions/{sid}/gallery?n=2", headers=headers).json()
    first = tried["trajectories"][0]
    player = client.get(first["player_url"], headers=headers)
    assert player.status_code == 503
    assert "could not be made (offscreen MuJoCo rendering is unavailable" in player.json()["detail"]
    pick = client.post(
        f"/api/sessions/{sid}/demonstrations",
        headers=headers,
        json={"trajectory": first["trajectory"]},
    )
    assert pick.status_code == 409 and "not kept" in pick.json()["detail"]
    assert client.get(f"/api/sessions/{sid}", headers=headers).json()["n_demonstrations"] == 0
    monkeypatch.undo()  # rendering works again: the same try renders and can be picked
    assert client.get(first["player_url"], headers=headers).json()["kind"] == "strip"
    pick = client.post(
        f"/api/sessions/{sid}/demonstrations",
        headers=headers,
        json={"trajectory": first["trajectory"]},
    )
    assert pick.status_code == 201


def test_concurrent_requests_for_one_animation_render_it_once(client, start_session, monkeypatch):
    import time
    from concurrent.futures import ThreadPoolExecutor

    from dempref.app.players import Players

    calls = []
    real = Players._frames

    def counted(self, *args):
        calls.append(args)
        time.sleep(0.3)  # long enough for the others to find it in progress
        return real(self, *args)

    monkeypatch.setattr(Players, "_frames", counted)
    sid, headers = start_session(client, domain="tosser")
    key = f"t{open_query(client, sid, headers)['options'][0]['trajectory']}"
    manager = client.app.state.manager
    with ThreadPoolExecutor(4) as pool:  # four request threads at once
        metas = list(pool.map(lambda _: manager.player(sid, key), range(4)))
    assert len(calls) == 1 and all(m == metas[0] for m in metas)
    assert metas[0]["kind"] == "strip" and metas[0]["frame_width"] == 320


def test_the_linear_default_costs_are_the_app_cost_reports_app_defaults():
    """The linear table is the last column ("app default") of the committed app-cost
    report, domain by domain."""
    import re
    from pathlib import Path

    from dempref.app import facts as config

    report = Path(__file__).resolve().parents[2] / "docs" / "results" / "app-cost" / "report.md"
    adopted = {
        m.group(1): float(m.group(2))
        for m in re.finditer(
            r"^\| (\w+) \| \d+\.\d+ \|.*\| (\d+\.\d+) \|$", report.read_text(), re.M
        )
    }
    assert adopted == config.default_costs("linear")


@pytest.mark.parametrize(("folder", "reward"), [("stopping-constant-beta1-gp", "gp")])
def test_the_default_costs_are_the_tuning_experiments_epsilons(folder, reward):
    """Each table is the tuned epsilon of its experiment's committed report, domain by
    domain (re-running the experiment and not the table, or the reverse, fails here)."""
    import re
    from pathlib import Path

    from dempref.app import facts as config

    report = Path(__file__).resolve().parents[2] / "docs" / "results" / folder / "report.md"
    tuned = {
        m.group(1): float(m.group(2))
        for m in re.finditer(
            r"^\| (\w+) \| [^|]+ \| [^|]+ \| (\d+\.\d+) \(\d+\) \|", report.read_text(), re.M
        )
    }
    assert tuned == config.default_costs(reward)
