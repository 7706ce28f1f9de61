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


def test_nothing_the_participant_receives_names_a_hidden_session_or_its_question(client):
    """Media URLs are opaque per-question ids, the query id is opaque and the number is
    the participant's own count: no hidden session id, no session's question number."""
    pid, headers, _ = _join(client, _study(client))
    hidden = _hidden_sessions(client, pid)
    seen_ids = set()
    for position in (1, 2):
        step = client.get(f"/api/participants/{pid}/query", headers=headers)
        query = step.json()["query"]
        assert query["number"] == position
        stored = client.app.state.manager.store
        real = {stored.pending(sid)["query_id"] for sid in hidden if stored.pending(sid)}
        texts = [step.text]
        for option in query["options"]:
            meta = client.get(option["player_url"], headers=headers)
            assert meta.status_code == 200
            texts.append(meta.text)
            media_id = option["player_url"].rsplit("/", 1)[1]
            assert len(media_id) == 24 and media_id not in seen_ids
            seen_ids.add(media_id)
            assert client.get(option["media_url"], headers=headers).status_code == 200
        for text in texts:
            assert not any(sid in text for sid in hidden)
            assert not any(f'"{qid}"' in text for qid in real)
        # The real query id is not an answer: only the opaque one the participant saw (any
        # other text, non-ASCII too, is a 409, not a failed comparison).
        body = {"answer": 0, "easy": 4, "distinguishable": True}
        for qid in [*real, "\u00d49", ""]:
            refused = client.post(
                f"/api/participants/{pid}/answers", headers=headers, json={**body, "query_id": qid}
            )
            assert refused.status_code == 409
        answered = client.post(
            f"/api/participants/{pid}/answers",
            headers=headers,
            json={**body, "query_id": query["query_id"]},
        )
        assert answered.status_code == 200, answered.text
        again = client.post(
            f"/api/participants/{pid}/answers",
            headers=headers,
            json={**body, "query_id": query["query_id"]},
        )
        assert again.status_code == 409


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


# ----- the origin: scheme, host and port -------------------------------------------------------
@pytest.mark.parametrize(
    "origin",
    ["https://127.0.0.1", "http://127.0.0.1:81", "", "null", "http://127.0.0.1.evil.example",
     "http://127.0.0.1:99999", "127.0.0.1"],
    ids=["https", "port", "empty", "null", "suffix", "bad-port", "no-scheme"],
)  # fmt: skip
def test_an_origin_of_another_scheme_port_or_none_at_all_is_refused(client, origin):
    sid = _session(client)
    refused = client.post(f"/api/sessions/{sid}/stop", headers={"Origin": origin})
    assert refused.status_code == 403 and "cross-origin" in refused.json()["detail"]
    assert client.get(f"/api/sessions/{sid}").json()["done"] is False


def test_the_own_origin_with_or_without_its_default_port_is_served(client):
    for origin in ("http://127.0.0.1", "http://127.0.0.1:80", "HTTP://127.0.0.1"):
        sid = _session(client)
        assert client.post(f"/api/sessions/{sid}/stop", headers={"Origin": origin}).is_success
    sid = _session(client)
    on_port = {"Host": "127.0.0.1:8000", "Origin": "http://127.0.0.1:8000"}
    assert client.post(f"/api/sessions/{sid}/stop", headers=on_port).is_success
    sid = _session(client)
    referer = {"Referer": "http://127.0.0.1/#/session/x"}
    assert client.post(f"/api/sessions/{sid}/stop", headers=referer).is_success
    sid = _session(client)
    assert (
        client.post(f"/api/sessions/{sid}/stop", headers={"Referer": "https://127.0.0.1/"})
    ).status_code == 403


def test_behind_a_trusted_tls_proxy_the_https_origin_is_the_own_one(tmp_path, cache_dir):
    """The proxy terminates TLS: its X-Forwarded-Proto makes https the app's scheme, and
    its X-Forwarded-For names the client; from anyone else both are ignored."""
    from fastapi.testclient import TestClient

    from dempref.app.server import create_app

    app = create_app(
        tmp_path / "proxied.sqlite",
        n_queries=300,
        cache_dir=cache_dir,
        prerender=False,
        allowed_hosts=("lab.example",),
        trusted_proxies=("10.0.0.0/8",),
    )
    tls = {"Host": "lab.example", "Origin": "https://lab.example", "X-Forwarded-Proto": "https"}
    try:
        for peer, expected in ((("10.0.0.5", 4000), 200), (("192.0.2.9", 4000), 403)):
            with TestClient(app, base_url="http://lab.example", client=peer) as client:
                sid = _session(client)
                stopped = client.post(f"/api/sessions/{sid}/stop", headers=tls)
                assert stopped.status_code == expected, (peer, stopped.text)
        with TestClient(app, base_url="http://lab.example", client=("10.0.0.5", 4000)) as proxy:
            study_id = _study(proxy)
            wrong = {"X-Study-Password": "guess"}
            for _ in range(5):
                proxy.get(
                    f"/api/studies/{study_id}", headers={**wrong, "X-Forwarded-For": "192.0.2.1"}
                )
            locked = proxy.get(
                f"/api/studies/{study_id}", headers={**wrong, "X-Forwarded-For": "192.0.2.1"}
            )
            other = proxy.get(
                f"/api/studies/{study_id}", headers={**wrong, "X-Forwarded-For": "192.0.2.2"}
            )
            assert (locked.status_code, other.status_code) == (429, 403)
    finally:
        app.state.manager.close()
        app.state.manager.store.close()


def test_trusted_proxies_must_be_addresses():
    from dempref.app.security import check_trusted_proxies
    from dempref.errors import InputError

    assert check_trusted_proxies(["127.0.0.1", " ::1 ", "10.0.0.0/8"]) == (
        "127.0.0.1",
        "::1",
        "10.0.0.0/8",
    )
    for bad in ("*", "proxy.example", "10.0.0.0/33", ""):
        with pytest.raises(InputError, match="not an IP address or network"):
            check_trusted_proxies([bad])


# ----- tokens are never cached ---------------------------------------------------------------
def test_replies_that_carry_a_token_are_not_cached(client):
    created = client.post("/api/sessions", json={"max_queries": 3})
    assert created.headers["cache-control"] == "no-store"
    sid, token = created.json()["id"], created.json()["token"]
    auth = {"Authorization": f"Bearer {token}"}
    link = client.get(f"/api/sessions/{sid}/resume-link", headers=auth)
    assert link.status_code == 200 and token in link.json()["url"]
    assert link.headers["cache-control"] == "no-store"
    resumed = client.post(f"/api/sessions/{sid}/resume", headers=auth)
    assert resumed.headers["cache-control"] == "no-store"
    joined = client.post(f"/api/studies/{_study(client)}/participants")
    assert joined.status_code == 201 and joined.headers["cache-control"] == "no-store"


# ----- rate limits keyed on the real client ----------------------------------------------------
def test_session_creation_and_study_joins_are_limited_per_client(make_client):
    client = make_client(rate_limits={"session": (3, 600.0), "join": (2, 600.0)})
    codes = [client.post("/api/sessions", json={"max_queries": 3}).status_code for _ in range(4)]
    assert codes == [201] * 3 + [429]
    limited = client.post("/api/sessions", json={"max_queries": 3})
    assert 500 <= int(limited.headers["Retry-After"]) <= 600
    assert "new sessions" in limited.json()["detail"]
    study_id = _study(client)
    joins = [client.post(f"/api/studies/{study_id}/participants").status_code for _ in range(3)]
    assert joins == [201, 201, 429]
    assert len(client.app.state.manager.store.participants(study_id)) == 2


def test_the_default_limits_are_the_declared_ones(client):
    from dempref.app.security import JOIN_LIMIT, SESSION_LIMIT

    assert (SESSION_LIMIT.limit, SESSION_LIMIT.window) == (60, 600.0)
    assert (JOIN_LIMIT.limit, JOIN_LIMIT.window) == (60, 600.0)
    with pytest.raises(ValueError, match="unknown rate limit"):
        from dempref.app.security import RateLimits

        RateLimits(client.app.state.manager.store, {"sesions": (1, 1.0)})


def _rotating_guesses(url, study_id, n, headers_of):
    import httpx2 as httpx

    codes = []
    for k in range(n):
        headers = {"X-Study-Password": f"guess-{k}", **headers_of(k)}
        codes.append(httpx.get(f"{url}/api/studies/{study_id}", headers=headers).status_code)
    return codes


def test_a_rotating_forwarded_header_does_not_lift_the_limit_on_the_real_server(server_factory):
    """The issue's attack on `dempref serve` itself: each wrong password with a new
    X-Forwarded-For. uvicorn would believe the header from 127.0.0.1; the server does not."""
    import httpx2 as httpx

    server = server_factory(extra=["--no-prerender"]).start()
    study = httpx.post(f"{server.url}/api/studies", json=STUDY).json()["id"]
    codes = _rotating_guesses(
        server.url,
        study,
        8,
        lambda k: {"X-Forwarded-For": f"203.0.113.{k}", "X-Real-IP": "1.2.3.4"},
    )
    assert codes == [403] * 5 + [429] * 3
    # The new-study limit is not lifted by it either.
    made = [
        httpx.post(
            f"{server.url}/api/studies", json=STUDY, headers={"X-Forwarded-For": f"198.51.100.{k}"}
        ).status_code
        for k in range(10)
    ]
    assert made == [201] * 9 + [429]  # one study was made above


def test_behind_a_trusted_proxy_each_forwarded_client_has_its_own_limit(server_factory):
    import httpx2 as httpx

    server = server_factory(extra=["--no-prerender", "--trusted-proxy", "127.0.0.1"]).start()
    study = httpx.post(f"{server.url}/api/studies", json=STUDY).json()["id"]
    one_client = _rotating_guesses(
        server.url, study, 7, lambda k: {"X-Forwarded-For": "203.0.113.7"}
    )
    assert one_client == [403] * 5 + [429] * 2
    others = _rotating_guesses(server.url, study, 4, lambda k: {"X-Forwarded-For": f"192.0.2.{k}"})
    assert others == [403] * 4  # other people behind the proxy are not locked out
    # A client that puts its own X-Forwarded-For before the proxy's is the proxy's word:
    # the last address the trusted proxy appended is the client.
    spoofed = _rotating_guesses(
        server.url, study, 2, lambda k: {"X-Forwarded-For": f"10.9.9.{k}, 203.0.113.7"}
    )
    assert spoofed == [429, 429]
