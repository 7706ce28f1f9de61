"""Study integrity and web security: hidden sessions, blinding, rate limits, same-origin
writes, trusted hosts and security headers, through the real app."""

from concurrent.futures import ThreadPoolExecutor

import pytest

pytest.importorskip("fastapi")
pytest.importorskip("httpx2")

STUDY = {
    "domain": "driver",
    "algorithms": [
        {"acquisition": "information", "query_type": "weak"},
        {"acquisition": "random", "query_type": "weak"},
    ],
    "questions_per_algorithm": 1,
    "password": "s3cret-pass",
}
SAME_ORIGIN = {"Origin": "http://127.0.0.1"}


def _study(client):
    response = client.post("/api/studies", json=STUDY)
    assert response.status_code == 201, response.text
    return response.json()["id"]


def _join(client, study_id):
    response = client.post(f"/api/studies/{study_id}/participants")
    body = response.json()
    cookies = dict(response.cookies)
    client.cookies.clear()
    return body["id"], {"Authorization": f"Bearer {body['token']}"}, cookies


def _hidden_sessions(client, pid):
    return client.app.state.manager.store.participant(pid)[2]["sessions"]


# ----- study integrity -------------------------------------------------------------------------
def test_a_participant_token_does_not_open_the_hidden_sessions(client):
    pid, headers, cookies = _join(client, _study(client))
    assert set(cookies) == {f"dempref_p_{pid}"}  # no cookie for the hidden sessions
    for sid in _hidden_sessions(client, pid):
        for method, path, body in [
            ("GET", f"/api/sessions/{sid}", None),
            ("GET", f"/api/sessions/{sid}/query", None),
            ("GET", f"/api/sessions/{sid}/export", None),
            ("GET", f"/api/sessions/{sid}/media/t0", None),
            ("POST", f"/api/sessions/{sid}/answers", {"query_id": "q1-0", "answer": 0}),
            ("POST", f"/api/sessions/{sid}/stop", None),
        ]:
            response = client.request(method, path, headers={**headers, **SAME_ORIGIN}, json=body)
            assert response.status_code == 403, (method, path, response.text)
            assert "study" in response.json()["detail"]
    export = client.get(
        f"/api/studies/{_study_id(client, pid)}/export", headers={"X-Study-Password": "s3cret-pass"}
    ).json()
    assert all(not s["session"]["done"] for s in export["participants"][0]["sessions"].values())


def _study_id(client, pid):
    return client.app.state.manager.store.participant(pid)[0]


def test_the_participant_sees_no_configuration_and_gets_media_through_the_study(client):
    pid, headers, _ = _join(client, _study(client))
    step = client.get(f"/api/participants/{pid}/query", headers=headers)
    text = step.text
    for word in ("acquisition", "information", "volume", "random", "config", "progress"):
        assert word not in text, word
    option = step.json()["query"]["options"][0]
    assert option["player_url"].startswith(f"/api/participants/{pid}/media/")
    meta = client.get(option["player_url"], headers=headers)
    assert meta.status_code == 200 and meta.json()["kind"] == "drawn"
    other_pid, other_headers, _ = _join(client, _study_id(client, pid) and _study(client))
    assert client.get(option["player_url"], headers=other_headers).status_code == 403
    foreign = option["player_url"].replace(pid, other_pid)
    assert client.get(foreign, headers=other_headers).status_code == 404


def test_concurrent_final_ratings_store_one_and_answer_409(client):
    study = {**STUDY, "algorithms": STUDY["algorithms"][:1] * 2}
    pid, headers, _ = _join(client, client.post("/api/studies", json=study).json()["id"])
    while (step := client.get(f"/api/participants/{pid}/query", headers=headers).json())[
        "stage"
    ] == "question":
        body = {"query_id": step["query"]["query_id"], "answer": 0, "easy": 4}
        body["distinguishable"] = True
        assert client.post(
            f"/api/participants/{pid}/answers", headers=headers, json=body
        ).is_success
    assert step["stage"] == "final"

    def rate(value):
        return client.post(
            f"/api/participants/{pid}/final", headers=headers, json={"rating": 1 + value % 7}
        ).status_code

    with ThreadPoolExecutor(8) as pool:
        codes = sorted(pool.map(rate, range(8)))
    assert codes == [200] + [409] * 7
    assert list(client.app.state.manager.store.survey(pid)).count("final0") == 1


def test_wrong_passwords_are_rate_limited_per_client(client):
    study_id = _study(client)
    wrong = {"X-Study-Password": "guess"}
    codes = [client.get(f"/api/studies/{study_id}", headers=wrong).status_code for _ in range(7)]
    assert codes == [403] * 5 + [429] * 2
    limited = client.get(f"/api/studies/{study_id}", headers={"X-Study-Password": "s3cret-pass"})
    assert limited.status_code == 429  # even the right one waits: no guessing through
    assert 1 <= int(limited.headers["Retry-After"]) <= 60
    assert "try again" in limited.json()["detail"]


def test_the_password_limit_is_shared_by_every_server_on_the_database(make_client):
    first, second = make_client(), make_client()
    study_id = _study(first)
    for _ in range(5):
        first.get(f"/api/studies/{study_id}", headers={"X-Study-Password": "x"})
    assert second.get(f"/api/studies/{study_id}/export").status_code == 429


def test_study_creation_is_rate_limited(client):
    codes = [client.post("/api/studies", json=STUDY).status_code for _ in range(11)]
    assert codes == [201] * 10 + [429]


# ----- web security ----------------------------------------------------------------------------
def _session(client):
    created = client.post("/api/sessions", json={"max_queries": 3})
    assert created.status_code == 201
    return created.json()["id"]


def test_a_cross_origin_form_post_with_the_cookie_is_refused(client):
    sid = _session(client)  # the client keeps the session cookie, as a browser would
    form = {"Content-Type": "application/x-www-form-urlencoded"}
    evil = client.post(
        f"/api/sessions/{sid}/stop", headers={**form, "Origin": "http://evil.example"}
    )
    assert evil.status_code == 403 and "cross-origin" in evil.json()["detail"]
    port = client.post(f"/api/sessions/{sid}/stop", headers={"Origin": "http://127.0.0.1:9999"})
    assert port.status_code == 403  # another port of the same machine is another origin
    referer = client.post(f"/api/sessions/{sid}/stop", headers={"Referer": "http://evil.example/"})
    assert referer.status_code == 403
    fetch = client.post(f"/api/sessions/{sid}/stop", headers={"Sec-Fetch-Site": "cross-site"})
    assert fetch.status_code == 403
    assert client.get(f"/api/sessions/{sid}").json()["done"] is False
    ok = client.post(f"/api/sessions/{sid}/stop", headers=SAME_ORIGIN)
    assert ok.status_code == 200 and ok.json()["done"] is True


def test_unknown_hosts_are_refused_and_allowed_hosts_served(make_client):
    client = make_client()
    rebound = client.get("/api/domains", headers={"Host": "attacker.example"})
    assert rebound.status_code == 400 and "--allowed-host" in rebound.json()["detail"]
    for host in ("localhost:8000", "127.0.0.1", "[::1]:8000"):
        assert client.get("/api/domains", headers={"Host": host}).status_code == 200
    lab = make_client(allowed_hosts=("lab.example",))
    assert lab.get("/api/domains", headers={"Host": "lab.example:8000"}).status_code == 200


def test_every_response_carries_the_security_headers(client):
    for path in ("/", "/api/domains", "/static/app.js", "/api/sessions/0123456789abcdef"):
        response = client.get(path)
        assert response.headers["x-content-type-options"] == "nosniff"
        assert response.headers["referrer-policy"] == "same-origin"
        policy = response.headers["content-security-policy"]
        assert "default-src 'self'" in policy and "script-src 'self';" in policy
        assert "frame-ancestors 'none'" in policy
