"""Live teleoperation stepped on the server (Lunar Lander, Fetch): start an episode, step it,
refuse bad actions and unknown episodes, keep the recorded controls as a demonstration."""

import numpy as np
import pytest

from dempref.app.teleop import TeleopManager


def _start(client, start_session, domain):
    session_id, auth = start_session(client, domain=domain)
    response = client.post(f"/api/sessions/{session_id}/teleop", headers=auth)
    assert response.status_code == 201, response.text
    return session_id, auth, response.json()


def _run(client, session_id, auth, tid, action, steps, repeat=3):
    controls = []
    while len(controls) < steps:
        response = client.post(
            f"/api/sessions/{session_id}/teleop/{tid}/step",
            json={"action": action, "repeat": repeat},
            headers=auth,
        )
        assert response.status_code == 200, response.text
        body = response.json()
        assert len(body["poses"]) == body["applied"] >= 1
        controls += [action] * body["applied"]
        assert body["t"] == len(controls)
        if body["done"]:
            break
    return controls, body


def _stored_features_match(client, session_id, auth, controls, domain_name):
    from dempref.domains import make

    response = client.post(
        f"/api/sessions/{session_id}/demonstrations", json={"controls": controls}, headers=auth
    )
    assert response.status_code == 201, response.text
    domain = make(domain_name)
    padded = np.zeros((domain.horizon, domain.n_control))  # the rest coasts: zero controls
    padded[: len(controls)] = controls
    expected = domain.trajectory_features(domain.rollout_controls(padded))
    np.testing.assert_allclose(response.json()["features"], expected, atol=1e-12)
    state = client.get(f"/api/sessions/{session_id}", headers=auth).json()
    assert state["n_demonstrations"] == 1


def test_lander_teleop_episode_and_demonstration(client, start_session):
    session_id, auth, start = _start(client, start_session, "lunar_lander")
    state = client.get(f"/api/sessions/{session_id}", headers=auth).json()
    assert state["teleoperation"] is True and state["teleop_mode"] == "server"
    assert start["dt"] == 0.02 and start["horizon"] == 150
    scene = start["scene"]
    assert scene["kind"] == "lander" and len(scene["terrain"]) >= 2
    assert set(start["pose"]) == {"x", "y", "angle", "legs"}
    tid = start["teleop_id"]
    base = f"/api/sessions/{session_id}/teleop/{tid}/step"
    for bad in ([2.0, 0.0], [0.0], [0.0, 0.0, 0.0], [], ["up", 0.0]):
        response = client.post(base, json={"action": bad}, headers=auth)
        assert 400 <= response.status_code < 500, (bad, response.text)
        assert response.json()["detail"]
    for raw in (b'{"action": [NaN, 0]}', b'{"action": [0, Infinity]}', b'{"action": [1e999, 0]}'):
        json_headers = {**auth, "Content-Type": "application/json"}
        assert client.post(base, content=raw, headers=json_headers).status_code == 422
    response = client.post(base, json={"action": [0.0, 0.0], "repeat": 11}, headers=auth)
    assert response.status_code == 422
    unknown = f"/api/sessions/{session_id}/teleop/0123456789abcdef/step"
    assert client.post(unknown, json={"action": [0.0, 0.0]}, headers=auth).status_code == 404
    assert client.post(base, json={"action": [0.0, 0.0]}).status_code in (401, 403)

    # Main engine on and a push to the right: the flight ends early (crash or off screen).
    controls, body = _run(client, session_id, auth, tid, [1.0, 0.8], 150)
    assert body["done"] and 1 <= len(controls) <= 150
    response = client.post(base, json={"action": [0.0, 0.0]}, headers=auth)
    assert response.status_code == 409  # the episode has ended
    _stored_features_match(client, session_id, auth, controls, "lunar_lander")
    response = client.delete(f"/api/sessions/{session_id}/teleop/{tid}", headers=auth)
    assert response.status_code == 204
    assert client.post(base, json={"action": [0.0, 0.0]}, headers=auth).status_code == 404


def test_lander_stopped_early_is_padded(client, start_session):
    session_id, auth, start = _start(client, start_session, "lunar_lander")
    controls, body = _run(client, session_id, auth, start["teleop_id"], [-1.0, 0.0], 20, 4)
    assert not body["done"] and len(controls) == 20
    _stored_features_match(client, session_id, auth, controls, "lunar_lander")


def test_fetch_teleop_episode_and_demonstration(client, start_session):
    session_id, auth, start = _start(client, start_session, "fetch")
    assert start["dt"] == pytest.approx(0.01) and start["scene"]["kind"] == "fetch"
    assert set(start["scene"]) == {"kind", "table", "obstacle", "goal"}
    tid = start["teleop_id"]
    base = f"/api/sessions/{session_id}/teleop/{tid}/step"
    assert client.post(base, json={"action": [0.0, 0.0]}, headers=auth).status_code == 400
    assert client.post(base, json={"action": [0, 0, 1.5]}, headers=auth).status_code == 400
    first = start["pose"]["grip"]
    controls, body = _run(client, session_id, auth, tid, [1.0, 0.0, -0.5], 30, 10)
    assert body["poses"][-1]["grip"][0] > first[0] + 0.05  # moved along +x
    _stored_features_match(client, session_id, auth, controls, "fetch")
    # The full horizon ends the episode.
    session2, auth2, start2 = _start(client, start_session, "fetch")
    controls, body = _run(client, session2, auth2, start2["teleop_id"], [0.0, 1.0, 0.0], 200, 10)
    assert body["done"] and body["reason"] == "horizon" and len(controls) == 150


def test_teleop_refused_for_other_domains(client, start_session):
    session_id, auth = start_session(client, domain="driver")
    assert client.post(f"/api/sessions/{session_id}/teleop", headers=auth).status_code == 409
    assert client.get("/api/domains").json()["teleoperation"] == ["driver", "lunar_lander", "fetch"]


def test_teleop_episodes_are_bounded(client, start_session):
    session_id, auth = start_session(client, domain="lunar_lander")
    teleops = client.app.state.teleop
    ids = [
        client.post(f"/api/sessions/{session_id}/teleop", headers=auth).json()["teleop_id"]
        for _ in range(4)
    ]
    assert len(teleops) == 2  # the oldest of the session were closed
    step = f"/api/sessions/{session_id}/teleop/{ids[0]}/step"
    assert client.post(step, json={"action": [0.0, 0.0]}, headers=auth).status_code == 404
    step = f"/api/sessions/{session_id}/teleop/{ids[-1]}/step"
    assert client.post(step, json={"action": [0.0, 0.0]}, headers=auth).status_code == 200
    teleops.idle_seconds = 0.0  # everything idle expires
    assert client.post(step, json={"action": [0.0, 0.0]}, headers=auth).status_code == 404
    assert len(teleops) == 0


def test_teleop_manager_capacity():
    from dempref.app.sessions import AppError
    from dempref.domains import make

    domain = make("lunar_lander")
    manager = TeleopManager(max_episodes=2)
    manager.start("a", "lunar_lander", domain)
    manager.start("b", "lunar_lander", domain)
    with pytest.raises(AppError) as error:
        manager.start("c", "lunar_lander", domain)
    assert error.value.status == 503
    manager.close()
    assert len(manager) == 0


def test_teleop_episode_belongs_to_its_session(client, start_session):
    session_id, auth, start = _start(client, start_session, "lunar_lander")
    other_id, other_auth = start_session(client, domain="lunar_lander")
    tid = start["teleop_id"]
    step = f"/api/sessions/{other_id}/teleop/{tid}/step"
    assert client.post(step, json={"action": [0.0, 0.0]}, headers=other_auth).status_code == 404
    delete = f"/api/sessions/{other_id}/teleop/{tid}"
    assert client.delete(delete, headers=other_auth).status_code == 404
    step = f"/api/sessions/{session_id}/teleop/{tid}/step"
    assert client.post(step, json={"action": [0.0, 0.0]}, headers=auth).status_code == 200


@pytest.mark.parametrize("stored", [False, True], ids=["one-process", "store"])
def test_the_33rd_episode_is_a_503_and_no_client_holds_more_than_8(tmp_path, stored):
    """32 live episodes at most (the 33rd: 503 with Retry-After), 8 per client (the 9th
    from one client: 429), so four clients are needed to fill the server."""
    from dempref.app.errors import AppError
    from dempref.app.store import Store
    from dempref.app.teleop import MAX_EPISODES, MAX_PER_CLIENT
    from dempref.domains import make

    domain = make("lunar_lander")
    store = Store(tmp_path / "teleop.sqlite") if stored else None
    manager = TeleopManager(store=store, domains=lambda name: domain)
    assert (MAX_EPISODES, MAX_PER_CLIENT) == (32, 8)
    try:
        for k in range(MAX_PER_CLIENT):
            manager.start(f"s{k}", "lunar_lander", domain, client="198.51.100.1")
        with pytest.raises(AppError) as greedy:
            manager.start("s-more", "lunar_lander", domain, client="198.51.100.1")
        assert greedy.value.status == 429 and 100 <= greedy.value.retry_after <= 120
        assert "8 live teleoperation episodes" in greedy.value.message
        for k in range(MAX_EPISODES - MAX_PER_CLIENT):
            manager.start(f"t{k}", "lunar_lander", domain, client=f"192.0.2.{k // 8}")
        with pytest.raises(AppError) as full:
            manager.start("u", "lunar_lander", domain, client="203.0.113.1")
        assert full.value.status == 503 and 100 <= full.value.retry_after <= 120
        assert "all 32 live teleoperation episodes are taken" in full.value.message
    finally:
        manager.close()
        if store is not None:
            store.close()


def test_a_full_server_answers_503_with_retry_after(client, start_session):
    client.app.state.teleop.max_episodes = 1
    _start(client, start_session, "lunar_lander")
    other, auth = start_session(client, domain="lunar_lander")
    response = client.post(f"/api/sessions/{other}/teleop", headers=auth)
    assert response.status_code == 503
    assert 1 <= int(response.headers["Retry-After"]) <= 120
    assert "try again in" in response.json()["detail"]


def test_one_client_over_its_share_gets_429_with_retry_after(client, start_session):
    client.app.state.teleop.max_per_client = 1
    _start(client, start_session, "lunar_lander")
    other, auth = start_session(client, domain="lunar_lander")
    response = client.post(f"/api/sessions/{other}/teleop", headers=auth)
    assert response.status_code == 429 and int(response.headers["Retry-After"]) >= 1
