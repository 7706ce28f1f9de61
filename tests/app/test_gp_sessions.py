"""Sessions with a GP reward through the HTTP API: what they refuse, their result page
(the reward along each feature, the robot's choice), export and replay."""

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("httpx2")


def open_query(client, sid, headers):
    response = client.get(f"/api/sessions/{sid}/query", headers=headers)
    assert response.status_code == 200, response.text
    return response.json()


def answer_all(client, sid, headers, values):
    for value in values:
        query = open_query(client, sid, headers)
        body = {"query_id": query["query_id"], "answer": value}
        response = client.post(f"/api/sessions/{sid}/answers", headers=headers, json=body)
        assert response.status_code == 200, response.text


def test_the_start_page_is_offered_both_rewards(client):
    assert client.get("/api/domains").json()["rewards"] == ["linear", "gp"]


@pytest.mark.parametrize(
    ("fields", "status", "named"),
    [
        ({"cost_kind": "interpretability"}, 400, "cost_kind='constant'"),
        ({"demo_likelihood": "paper"}, 400, "demo_likelihood='inclusive'"),
        ({"reward": "neural"}, 422, "reward"),
    ],
)
def test_what_a_gp_session_cannot_take_is_refused_by_name(client, fields, status, named):
    response = client.post("/api/sessions", json={"reward": "gp", **fields})
    assert response.status_code == status
    assert named in response.text


def test_a_gp_session_shows_the_reward_along_each_feature(client, start_session):
    sid, headers = start_session(client, reward="gp", max_queries=3)
    demo = {"params": [0.0, 1.0] * 5}
    assert client.post(f"/api/sessions/{sid}/demonstrations", headers=headers, json=demo).is_success
    answer_all(client, sid, headers, (0, 1, "about_equal"))
    result = client.get(f"/api/sessions/{sid}/result", headers=headers).json()
    names = ["lane", "speed", "heading", "collision"]
    assert result["reward"] == "gp" and result["feature_names"] == names
    assert [f["feature"] for f in result["features"]] == names
    for feature in result["features"]:
        assert len(feature["grid"]) == len(feature["mean"]) == 25
        assert np.all(np.asarray(feature["lower"]) <= np.asarray(feature["upper"]))
        assert feature["phrase"]
    # The weights shown are the samples' linear fits: (M, d), not the D of z.
    assert result["weights_are"] == "linear fits of the learned reward"
    assert np.asarray(result["samples"]).shape == (100, 4)
    assert np.linalg.norm(result["estimate"]) == pytest.approx(1.0)
    png = client.get(result["plot_url"], headers=headers)
    assert result["plot_url"].endswith("/result/reward.png")
    assert png.status_code == 200 and png.content.startswith(b"\x89PNG")
    weights = client.get(f"/api/sessions/{sid}/result/weights.png", headers=headers)
    assert weights.status_code == 400 and "reward.png" in weights.json()["detail"]
    state = client.get(f"/api/sessions/{sid}", headers=headers).json()
    assert state["estimate"] == result["estimate"] and len(state["uncertainty"]) == 4

    # The robot's choice is at least as good, under the posterior-mean reward, as every
    # trajectory of the session's query set (brute force over the set).
    learner = client.app.state.manager.live(sid).learner
    best_in_set = learner.mean_reward(learner.query_set.trajectory_features).max()
    chosen = np.array([result["robot_choice"]["features"][n] for n in names])
    assert learner.mean_reward(chosen[None])[0] >= best_in_set - 1e-9
    player = client.get(result["robot_choice"]["player_url"], headers=headers)
    assert player.status_code == 200

    export = client.get(f"/api/sessions/{sid}/export", headers=headers).json()
    assert export["session"]["config"]["reward"] == "gp"
    assert np.asarray(export["belief_samples"]).shape == (100, 200)  # samples of v, D = 200
    url = f"/api/sessions/{sid}/export?format=csv&part=samples"
    rows = client.get(url, headers=headers).text.splitlines()
    assert len(rows) == 101 and rows[0].split(",")[:3] == ["sample", "v0", "v1"]
    assert len(rows[0].split(",")) == 201


def test_a_linear_session_plots_its_reward_along_each_feature_too(client, start_session):
    sid, headers = start_session(client, max_queries=2)
    answer_all(client, sid, headers, (0, 1))
    result = client.get(f"/api/sessions/{sid}/result", headers=headers).json()
    assert result["reward"] == "linear" and result["features"] is None
    assert result["plot_url"].endswith("/result/weights.png")
    png = client.get(f"/api/sessions/{sid}/result/reward.png", headers=headers)
    assert png.status_code == 200 and png.content.startswith(b"\x89PNG")
    rows = client.get(f"/api/sessions/{sid}/export?format=csv&part=samples", headers=headers)
    assert rows.text.splitlines()[0] == "sample,lane,speed,heading,collision"


def test_a_restarted_server_replays_a_gp_session(make_client, start_session):
    first = make_client()
    sid, headers = start_session(first, reward="gp", domain="lds", max_queries=10)
    answer_all(first, sid, headers, (0, "about_equal", 1))
    pending = open_query(first, sid, headers)
    samples = first.app.state.manager.live(sid).learner.samples.weights.copy()

    second = make_client()  # nothing in memory, the same database
    assert open_query(second, sid, headers) == pending
    replayed = second.app.state.manager.live(sid).learner.samples.weights
    assert replayed.shape == (100, 200)
    np.testing.assert_array_equal(replayed, samples)
