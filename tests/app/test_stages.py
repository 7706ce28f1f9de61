"""A simulator's candidates in stages: a small set first, the full one later, the same
indices in both; sessions move to the full set at a question and replay exactly."""

import threading
import time
from math import comb

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dempref.app import preparation as stages
from dempref.app.resources import Resources
from dempref.app.sessions import SessionManager
from dempref.app.store import Store
from dempref.queries import generation
from dempref.queries.generation import cached_trajectory_set, colex_pairs, nested_pairs


# ----- sizes and pairs -------------------------------------------------------------------------
def test_stages_of_the_default_server_and_of_small_ones():
    assert stages.query_stages(100_000, 2000) == [
        {"trajectories": 200, "queries": 19_900},
        {"trajectories": 4000, "queries": 100_000},
    ]
    # All pairs of 25 trajectories are 300: the first stage is the whole set.
    assert stages.query_stages(300, 2000) == [{"trajectories": 25, "queries": 300}]
    # 100 trajectories give fewer pairs than asked for: one stage of all of them.
    assert stages.query_stages(100_000, 50) == [{"trajectories": 100, "queries": 4950}]


def test_a_slow_simulator_starts_on_fewer_tries_sized_by_its_rollout_time():
    assert stages.first_trajectories(None) == stages.FIRST_TRAJECTORIES == 200
    assert stages.first_trajectories(0.001) == 200  # fast rollouts: the usual first stage
    assert stages.first_trajectories(0.05) == 60  # 3 s of simulation at 50 ms a try
    assert stages.first_trajectories(10.0) == stages.MIN_FIRST_TRAJECTORIES
    assert stages.query_stages(100_000, 2000, rollout_seconds=0.05) == [
        {"trajectories": 60, "queries": 1770},
        {"trajectories": 4000, "queries": 100_000},
    ]
    with pytest.raises(ValueError, match="`rollout_seconds` must be positive; got 0"):
        stages.first_trajectories(0)


def test_a_session_on_fetch_starts_on_the_stage_its_rollout_time_allows(tmp_path):
    pytest.importorskip("mujoco")
    from dempref.domains.fetch import Fetch
    from dempref.domains.tosser import Tosser

    assert Tosser.rollout_seconds is None and Fetch.rollout_seconds is not None
    manager = SessionManager(Store(tmp_path / "a.sqlite"), cache_dir=tmp_path / "cache")
    try:  # the server's default sizes (nothing is built)
        fetch = manager.check_config({"domain": "fetch"})["stages"]
        tosser = manager.check_config({"domain": "tosser"})["stages"]
    finally:
        manager.close()
        manager.store.close()
    n_first = stages.first_trajectories(Fetch.rollout_seconds)
    assert fetch[0] == {"trajectories": n_first, "queries": comb(n_first, 2)} and n_first < 100
    assert tosser[0] == {"trajectories": 200, "queries": 19_900}
    assert fetch[1] == tosser[1] == {"trajectories": 4000, "queries": 100_000}


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10**12))
def test_colex_pairs_invert_the_colexicographic_position(k):
    (i, j) = colex_pairs(k).tolist()
    assert 0 <= i < j and j * (j - 1) // 2 + i == k


def test_colex_pairs_of_the_first_m_trajectories_are_their_pairs():
    for m in (2, 3, 10, 57):
        pairs = colex_pairs(np.arange(comb(m, 2)))
        assert {tuple(p) for p in pairs.tolist()} == {(i, j) for j in range(m) for i in range(j)}


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 30), st.integers(0, 60), st.data())
def test_nested_pairs_keep_the_first_set_whole_and_draw_distinct_new_ones(first, more, data):
    total = first + more
    n_pairs = data.draw(st.integers(comb(first, 2), comb(total, 2)))
    pairs = nested_pairs(first, total, n_pairs, seed=3)
    assert pairs.shape == (n_pairs, 2) and np.all(pairs[:, 0] < pairs[:, 1])
    assert len({tuple(p) for p in pairs.tolist()}) == n_pairs
    np.testing.assert_array_equal(pairs[: comb(first, 2)], colex_pairs(np.arange(comb(first, 2))))
    assert np.all(pairs[comb(first, 2) :, 1] >= first) and np.all(pairs[:, 1] < total)
    np.testing.assert_array_equal(pairs, nested_pairs(first, total, n_pairs, seed=3))


def test_nested_pairs_refuse_sizes_that_do_not_nest():
    with pytest.raises(ValueError, match="between C\\(n_first, 2\\) = 45"):
        nested_pairs(10, 20, 40, seed=0)


def test_a_grown_trajectory_set_extends_the_first_and_simulates_only_the_new(tmp_path, monkeypatch):
    pytest.importorskip("Box2D")
    from dempref.domains.lunar_lander import LunarLander

    first = cached_trajectory_set("lunar_lander", 20, 190, n_first=20, cache_dir=tmp_path)
    simulated = []
    real = LunarLander.batch_features
    monkeypatch.setattr(
        LunarLander, "batch_features", lambda self, p: simulated.append(len(p)) or real(self, p)
    )
    grown = cached_trajectory_set("lunar_lander", 60, 400, n_first=20, cache_dir=tmp_path)
    assert sum(simulated) == 40  # only the trajectories beyond the first 20
    np.testing.assert_array_equal(grown.features[:20], first.features)
    np.testing.assert_array_equal(grown.params[:20], first.params)
    for index in (0, 57, 189):  # a query of the first set is the same query of the grown one
        np.testing.assert_array_equal(grown.query(index), first.query(index))
        assert grown.options(index) == first.options(index)
    scratch = generation.generate_query_set("lunar_lander", 30, seed=0, jobs=1)
    np.testing.assert_array_equal(grown.features, scratch.features.reshape(60, 4))
    assert grown.metadata["trajectories"] == "60" and grown.n_queries == 400


# ----- sessions across stages ---------------------------------------------------------------------
@pytest.fixture
def held_stage(monkeypatch):
    """Later stages wait until ``release()`` (a session is seen on the first stage first)."""
    pytest.importorskip("Box2D")
    monkeypatch.setattr(stages, "FIRST_TRAJECTORIES", 20)  # 190 pairs first, then 300
    gate = threading.Event()
    real = Resources._build_later

    def held(self, config, preparation, index):
        gate.wait(120)
        real(self, config, preparation, index)

    monkeypatch.setattr(Resources, "_build_later", held)
    return gate


def make_manager(path, cache_dir, prerender=False):
    return SessionManager(
        Store(path), n_queries=300, sim_queries=50, cache_dir=cache_dir, prerender=prerender
    )


def wait_for_stage(manager, config, stage, timeout=120):
    deadline = time.monotonic() + timeout
    while manager.resources.ready_stage(config) < stage:
        assert time.monotonic() < deadline, "the stage was not built in time"
        time.sleep(0.05)


def answer_all(manager, sid, answers):
    indices = []
    for answer in answers:
        query = manager.query(sid)
        indices.append(query["query_id"])
        manager.answer(sid, query["query_id"], answer)
    return indices


def test_a_session_starts_on_the_first_stage_and_moves_at_a_question(tmp_path, held_stage):
    cache = tmp_path / "cache"
    m = make_manager(tmp_path / "s.sqlite", cache)
    other = make_manager(tmp_path / "s.sqlite", cache)  # a second process on the database
    try:
        sid, _ = m.create({"domain": "lunar_lander", "seed": 11, "max_queries": 8, "cost": 0.0})
        config = m.live(sid).config
        assert config["stages"] == [
            {"trajectories": 20, "queries": 190},
            {"trajectories": 100, "queries": 300},
        ]
        status = m.prepare({"domain": "lunar_lander"}).status()
        assert status["ready"] and not status["full_ready"] and status["unit"] == "trajectories"
        answer_all(m, sid, [0, 1])
        assert m.live(sid).stage == 0 and len(m.live(sid).learner.query_set) == 190
        other.live(sid)  # the other process holds the session on the first stage
        held_stage.set()
        wait_for_stage(m, config, 1)
        pending_before = m.store.pending(sid)
        assert pending_before["stage"] == 0  # chosen before; served unchanged
        answer_all(m, sid, [0, "about_equal", 1])
        live = m.live(sid)
        assert live.stage == 1 and len(live.learner.query_set) == 300
        stages_asked = [e.payload["stage"] for e in m.store.events(sid) if e.kind == "answer"]
        assert stages_asked == [0, 0, 0, 1, 1]
        assert m.store.pending(sid)["stage"] == 1
        # The other process catches up to the later stage with the same belief.
        np.testing.assert_array_equal(
            other.live(sid).learner.samples.weights, live.learner.samples.weights
        )
        assert other.live(sid).stage == 1
        assert other.query(sid) == m.query(sid)
        pending_id = m.store.pending(sid)["query_id"]
    finally:
        for manager in (m, other):
            manager.close()
            manager.store.close()
    # A restarted server rebuilds over the stage the log records: same belief, same question.
    restarted = make_manager(tmp_path / "s.sqlite", cache)
    try:
        again = restarted.live(sid)
        assert again.stage == 1
        np.testing.assert_array_equal(again.learner.samples.weights, live.learner.samples.weights)
        assert restarted.query(sid)["query_id"] == pending_id
    finally:
        restarted.close()
        restarted.store.close()


def test_a_session_moved_by_work_ahead_replays_to_the_same_belief(tmp_path, held_stage):
    cache = tmp_path / "cache"
    m = make_manager(tmp_path / "a.sqlite", cache, prerender=True)
    try:
        sid, _ = m.create({"domain": "lunar_lander", "seed": 4, "max_queries": 6, "cost": 0.0})
        config = m.live(sid).config
        answer_all(m, sid, [1])
        held_stage.set()
        wait_for_stage(m, config, 1)
        for answer in (0, 1, 0):
            query = m.query(sid)
            assert m.speculator.wait_idle(120)  # every outcome computed ahead of time
            m.answer(sid, query["query_id"], answer)
        assert m.speculator.adopted >= 3
        live = m.live(sid)
        assert live.stage == 1
        weights = live.learner.samples.weights.copy()
        pending = m.store.pending(sid)
    finally:
        m.close()
        m.store.close()
    replayed = make_manager(tmp_path / "a.sqlite", cache)
    try:
        np.testing.assert_array_equal(replayed.live(sid).learner.samples.weights, weights)
        assert replayed.store.pending(sid) == pending
    finally:
        replayed.close()
        replayed.store.close()


def test_a_trajectory_shown_in_one_session_plays_at_once_in_another(make_client, monkeypatch):
    """A generated set's trajectory is rendered once for every session that shows it; a
    demonstration stays the session's own."""
    pytest.importorskip("mujoco")
    from dempref.domains.tosser import Tosser

    renders = []
    real = Tosser.render
    monkeypatch.setattr(
        Tosser, "render", lambda self, *a, **k: renders.append(1) or real(self, *a, **k)
    )
    client = make_client()
    sessions = []
    for seed_cost in (0.0, 0.1):  # two people, two configurations, one set of trajectories
        created = client.post("/api/sessions", json={"domain": "tosser", "cost": seed_cost})
        client.cookies.clear()
        body = created.json()
        sessions.append((body["id"], {"Authorization": f"Bearer {body['token']}"}))
    (a, auth_a), (b, auth_b) = sessions
    first = client.get(f"/api/sessions/{a}/media/t3", headers=auth_a)
    assert first.status_code == 200 and first.json()["kind"] == "strip" and len(renders) == 1
    again = client.get(f"/api/sessions/{b}/media/t3", headers=auth_b)
    assert again.json()["n_frames"] == first.json()["n_frames"] and len(renders) == 1
    strip_a = client.get(f"/api/sessions/{a}/media/t3/strip.jpg", headers=auth_a).content
    strip_b = client.get(f"/api/sessions/{b}/media/t3/strip.jpg", headers=auth_b).content
    assert strip_a == strip_b and len(renders) == 1
    demo = {"trajectory": 3}
    kept = client.post(f"/api/sessions/{a}/demonstrations", headers=auth_a, json=demo)
    assert kept.status_code == 201
    assert client.get(f"/api/sessions/{a}/media/d1", headers=auth_a).status_code == 200
    assert len(renders) == 2  # the session's own key, rendered for it
    assert client.get(f"/api/sessions/{b}/media/d1", headers=auth_b).status_code == 404
