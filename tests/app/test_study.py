"""User-study mode: define, join, interleaved questions with survey items, final comparison,
password-protected dashboard and export."""

import pytest

pytest.importorskip("fastapi")
pytest.importorskip("httpx2")

STUDY = {
    "domain": "driver",
    "algorithms": [
        {"acquisition": "information", "query_type": "weak"},
        {"acquisition": "random", "query_type": "weak"},
    ],
    "questions_per_algorithm": 2,
    "password": "s3cret-pass",
}


def join(client, study_id):
    response = client.post(f"/api/studies/{study_id}/participants")
    assert response.status_code == 201
    body = response.json()
    client.cookies.clear()
    return body["id"], {"Authorization": f"Bearer {body['token']}"}


def test_a_participant_runs_through_a_study(client):
    created = client.post("/api/studies", json=STUDY)
    assert created.status_code == 201
    study_id = created.json()["id"]
    assert created.json()["join_url"].endswith(f"/study/{study_id}/join")
    pid, headers = join(client, study_id)
    seen_sessions = []
    for position in range(1, 5):
        step = client.get(f"/api/participants/{pid}/query", headers=headers).json()
        assert step["stage"] == "question" and step["position"] == position and step["total"] == 4
        assert "progress" not in step["query"]  # nothing that names the algorithm
        media_id = step["query"]["options"][0]["player_url"].split("/")[5]  # opaque
        store = client.app.state.manager.store
        seen_sessions.append(store.participant_media(pid, media_id)[0])
        # The survey items are required.
        missing = client.post(
            f"/api/participants/{pid}/answers",
            headers=headers,
            json={"query_id": step["query"]["query_id"], "answer": 0},
        )
        assert missing.status_code == 422
        for bad in ({"easy": 8, "distinguishable": True}, {"easy": 3, "distinguishable": "yes"}):
            response = client.post(
                f"/api/participants/{pid}/answers",
                headers=headers,
                json={"query_id": step["query"]["query_id"], "answer": 0, **bad},
            )
            assert response.status_code == 422
        response = client.post(
            f"/api/participants/{pid}/answers",
            headers=headers,
            json={
                "query_id": step["query"]["query_id"],
                "answer": position % 2,
                "easy": position,
                "distinguishable": position != 2,
            },
        )
        assert response.status_code == 200, response.text
    assert len(set(seen_sessions)) == 2  # both algorithms asked, interleaved
    assert client.post(f"/api/participants/{pid}/final", json={"rating": 3}).status_code == 403
    final = client.get(f"/api/participants/{pid}/query", headers=headers).json()
    assert final["stage"] == "final" and len(final["options"]) == 2
    for option in final["options"]:
        assert client.get(option["player_url"], headers=headers).status_code == 200
    bad = client.post(f"/api/participants/{pid}/final", headers=headers, json={"rating": 0})
    assert bad.status_code == 422
    good = client.post(f"/api/participants/{pid}/final", headers=headers, json={"rating": 6})
    assert good.status_code == 200
    done = client.get(f"/api/participants/{pid}/query", headers=headers).json()
    assert done == {"stage": "done", "study_id": study_id}
    again = client.post(f"/api/participants/{pid}/final", headers=headers, json={"rating": 6})
    assert again.status_code == 409

    # A second participant, only started.
    join(client, study_id)

    assert client.get(f"/api/studies/{study_id}").status_code == 403
    wrong = client.get(f"/api/studies/{study_id}", headers={"X-Study-Password": "nope"})
    assert wrong.status_code == 403
    secret = {"X-Study-Password": STUDY["password"]}
    board = client.get(f"/api/studies/{study_id}", headers=secret).json()
    assert [p["n_answers"] for p in board["participants"]] == [4, 0]
    assert [p["finished"] for p in board["participants"]] == [True, False]
    export = client.get(f"/api/studies/{study_id}/export", headers=secret).json()
    first = export["participants"][0]
    assert sorted(first["survey"]) == ["final0", "q1", "q2", "q3", "q4"]
    assert first["survey"]["q2"]["distinguishable"] is False and first["survey"]["q3"]["easy"] == 3
    assert first["survey"]["final0"]["rating"] == 6
    assert sorted(first["sessions"]) == ["information/weak", "random/weak"]
    assert sum(len(s["queries"]) for s in first["sessions"].values()) == 4
    assert export["items"]["easy"] == "It was easy to choose between the trajectories"
    assert client.get(f"/api/studies/{study_id}/export").status_code == 403


def test_participants_cannot_use_each_others_tokens(client):
    study_id = client.post("/api/studies", json=STUDY).json()["id"]
    first, _ = join(client, study_id)
    _, other_headers = join(client, study_id)
    response = client.get(f"/api/participants/{first}/query", headers=other_headers)
    assert response.status_code == 403
    assert client.get("/api/participants/nobody/query", headers=other_headers).status_code == 404
    assert client.post("/api/studies/nothing/participants").status_code == 404


@pytest.mark.parametrize(
    "change",
    [
        {"algorithms": []},
        {"password": "abc"},
        {"questions_per_algorithm": 0},
        {"algorithms": [{"acquisition": "magic"}]},
        {"domain": "spaceship"},
    ],
)
def test_bad_studies_are_rejected(client, change):
    response = client.post("/api/studies", json={**STUDY, **change})
    assert 400 <= response.status_code < 500 and response.json()["detail"]


def test_answer_and_survey_are_one_transaction(client):
    study_id = client.post("/api/studies", json=STUDY).json()["id"]
    pid, headers = join(client, study_id)
    step = client.get(f"/api/participants/{pid}/query", headers=headers).json()
    body = {"query_id": "q9-9", "answer": 0, "easy": 4, "distinguishable": True}
    stale = client.post(f"/api/participants/{pid}/answers", headers=headers, json=body)
    assert stale.status_code == 409
    assert client.app.state.manager.store.survey(pid) == {}
    body["query_id"] = step["query"]["query_id"]
    assert client.post(f"/api/participants/{pid}/answers", headers=headers, json=body).is_success
    assert list(client.app.state.manager.store.survey(pid)) == ["q1"]
