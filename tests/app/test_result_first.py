"""The result page opens at once on the best trajectory of the set; the trajectory
optimized over the controls replaces it when ready, with the optimizer's progress."""

import threading
import time

import numpy as np
import pytest

pytest.importorskip("fastapi")


def finish(client, sid, headers, answers):
    for value in answers:
        query = client.get(f"/api/sessions/{sid}/query", headers=headers).json()
        body = {"query_id": query["query_id"], "answer": value}
        assert client.post(f"/api/sessions/{sid}/answers", headers=headers, json=body).is_success


def test_the_result_shows_the_sets_best_then_the_optimized_trajectory(
    client, start_session, monkeypatch
):
    import dempref.domains.trajopt as trajopt

    gate, started = threading.Event(), threading.Event()
    real = trajopt.optimize_trajectory

    def held(domain, **kwargs):
        started.set()
        domain.batch_features(domain.sample_params(500, rng=0))  # a quarter of the budget
        assert gate.wait(60)
        return real(domain, **kwargs)

    monkeypatch.setattr(trajopt, "optimize_trajectory", held)
    sid, headers = start_session(client, max_queries=2)
    finish(client, sid, headers, (0, 1))
    result = client.get(f"/api/sessions/{sid}/result", headers=headers).json()
    first = result["robot_choice"]
    assert first["source"] == "best of the query set" and first["optimizing"] is not None
    # The best of the set under the posterior-mean reward (brute force over the set).
    learner = client.app.state.manager.live(sid).learner
    rewards = learner.mean_reward(learner.query_set.trajectory_features)
    assert first["player_url"].endswith(f"/media/t{int(np.argmax(rewards))}")
    assert client.get(first["player_url"], headers=headers).status_code == 200
    assert started.wait(60)
    deadline = time.monotonic() + 60
    while (progress := client.get(f"/api/sessions/{sid}/result/choice", headers=headers).json())[
        "optimizing"
    ]["fraction"] < 0.1:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert progress["optimizing"]["fraction"] == pytest.approx(500 / 4000, abs=1e-3)
    gate.set()
    deadline = time.monotonic() + 120
    while (choice := client.get(f"/api/sessions/{sid}/result/choice", headers=headers).json())[
        "optimizing"
    ]:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert choice["source"] in ("optimized under the learned reward", "best of the query set")
    chosen = np.array(list(choice["features"].values()))
    assert learner.mean_reward(chosen[None])[0] >= rewards.max() - 1e-9
    again = client.get(f"/api/sessions/{sid}/result", headers=headers).json()["robot_choice"]
    assert again == choice  # stored: the same at every visit
    waited = client.get(f"/api/sessions/{sid}/result?wait=true", headers=headers).json()
    assert waited["robot_choice"] == choice


def test_a_failed_optimization_leaves_the_sets_best(client, start_session, monkeypatch):
    import dempref.domains.trajopt as trajopt
    from dempref.errors import InputError

    def broken(domain, **kwargs):
        raise InputError("no rollout budget left")

    monkeypatch.setattr(trajopt, "optimize_trajectory", broken)
    sid, headers = start_session(client, max_queries=1)
    finish(client, sid, headers, (0,))
    result = client.get(f"/api/sessions/{sid}/result?wait=true", headers=headers)
    assert result.status_code == 200
    choice = result.json()["robot_choice"]
    assert choice["source"] == "best of the query set" and choice["optimizing"] is None
