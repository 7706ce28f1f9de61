"""First use of a robot: its query set built in the background with the generator's progress."""

import time

import pytest

from dempref.app import resources
from dempref.app.resources import Preparation
from dempref.cli import main


def test_the_estimate_extrapolates_the_elapsed_time(monkeypatch):
    clock = [100.0]
    monkeypatch.setattr(resources.time, "monotonic", lambda: clock[0])
    preparation = Preparation("fetch", 2000)
    assert preparation.status()["eta_seconds"] is None  # no progress yet: no estimate
    clock[0] = 110.0
    preparation.progress(500, 2000)  # a quarter in 10 s: 30 s to go
    status = preparation.status()
    assert status["fraction"] == 0.25 and status["eta_seconds"] == 30.0
    assert not status["ready"] and status["elapsed"] == 10.0
    preparation.finished = 130.0
    assert preparation.status()["ready"] and preparation.status()["fraction"] == 1.0


def wait_ready(client, domain, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        status = client.post("/api/preparations", json={"domain": domain})
        assert status.status_code == 202, status.text
        if status.json()["ready"] or status.json()["failed"]:
            return status.json()
        time.sleep(0.1)
    raise AssertionError("the preparation did not finish")


def test_a_physics_set_is_prepared_in_stages_with_the_generators_progress(
    make_client, tmp_path, monkeypatch
):
    pytest.importorskip("Box2D")
    from dempref.app import preparation
    from dempref.app.preparation import Stage

    monkeypatch.setattr(preparation, "FIRST_TRAJECTORIES", 20)  # 190 pairs, then 300
    seen = []
    original = Stage.progress

    def record(self, n_done, n_total):
        seen.append((self.n_trajectories, n_done, n_total))
        original(self, n_done, n_total)

    monkeypatch.setattr(Stage, "progress", record)
    client = make_client(cache_dir=tmp_path / "fresh", sim_queries=150)
    assert client.get("/api/domains").json()["ready"]["lunar_lander"] is False
    status = wait_ready(client, "lunar_lander")
    assert status["ready"] and status["unit"] == "trajectories"
    assert (status["n_done"], status["n_total"], status["n_queries"]) == (20, 20, 190)
    assert client.get("/api/domains").json()["ready"]["lunar_lander"] is True
    created = client.post("/api/sessions", json={"domain": "lunar_lander"})
    assert created.status_code == 201  # on the first stage, the full one still building
    deadline = time.monotonic() + 600  # a bound on the wait: the child runs at low priority
    full = status
    while not full["full_ready"]:
        assert time.monotonic() < deadline
        time.sleep(0.1)
        full = client.post("/api/preparations", json={"domain": "lunar_lander"}).json()
    assert [(s["trajectories"], s["queries"], s["ready"]) for s in full["stages"]] == [
        (20, 190, True),
        (300, 300, True),
    ]
    assert full["elapsed"] == status["elapsed"]  # the first stage's build, done once
    # The first stage's progress, then the full one's, simulated in a child process whose
    # progress file is read: from the first 20 tries (not simulated again) to all 300.
    assert seen[0] == (20, 20, 20)
    later = [done for size, done, total in seen[1:] if (size, total) == (300, 300)]
    assert len(later) == len(seen) - 1 and later == sorted(later) and later[-1] == 300
    assert set(later) <= {20, 220, 300}  # every 100 queries simulated (200 trajectories)


def test_a_robot_whose_extra_is_missing_says_so_at_once_and_each_time(make_client, monkeypatch):
    from dempref.app import resources
    from dempref.errors import DependencyNotInstalled

    real = resources.domain_class

    def without_mujoco(name):
        if name in ("tosser", "fetch"):
            raise DependencyNotInstalled("mujoco", "domains")
        return real(name)

    monkeypatch.setattr(resources, "domain_class", without_mujoco)
    client = make_client()
    for _ in range(3):  # the first answer says it, and so does every poll after it
        status = client.post("/api/preparations", json={"domain": "fetch"}).json()
        assert status["failed"] and not status["ready"]
        assert 'pip install "dempref[domains]"' in status["error"]
    created = client.post("/api/sessions", json={"domain": "tosser"})
    assert created.status_code == 400
    assert 'pip install "dempref[domains]"' in created.json()["detail"]


def test_a_failed_build_says_why_and_is_tried_again(make_client, monkeypatch, tmp_path):
    import dempref.queries.generation as generation

    real = generation.cached_query_set
    calls = []

    def flaky(*args, **kwargs):
        calls.append(args)
        if len(calls) == 1:
            raise OSError("disk full")
        return real(*args, **kwargs)

    monkeypatch.setattr(generation, "cached_query_set", flaky)
    client = make_client(cache_dir=tmp_path / "flaky")
    failed = wait_ready(client, "lds")
    assert failed["failed"] and failed["error"] == "OSError: disk full"
    assert wait_ready(client, "lds")["ready"] and len(calls) == 2


def test_serve_refuses_an_unknown_domain_to_prepare(capsys, tmp_path):
    code = main(["serve", "--db", str(tmp_path / "x.sqlite"), "--prepare", "driver,nope"])
    assert code == 2
    assert "unknown domain 'nope'" in capsys.readouterr().err


def test_serve_prepare_prints_progress_then_ready(tmp_path, cache_dir, capsys):
    from dempref.app.sessions import SessionManager
    from dempref.app.store import Store
    from dempref.cli.serve import _prepare

    manager = SessionManager(Store(tmp_path / "p.sqlite"), n_queries=300, cache_dir=cache_dir)
    try:
        _prepare(manager, "lds")
    finally:
        manager.close()
        manager.store.close()
    assert "dempref serve: lds ready (" in capsys.readouterr().err
    assert manager.resources.preparation(manager.check_config({"domain": "lds"})) is not None


def test_serve_answers_while_the_default_robots_set_is_still_building(server_factory, tmp_path):
    """`dempref serve` listens at once: its first answer comes while the set of the robot
    the start page proposes is being built, which then finishes in the background."""
    httpx = pytest.importorskip("httpx2")
    fresh = str(tmp_path / "fresh")
    server = server_factory(extra=["--query-set-size", "400000", "--cache-dir", fresh])
    server.start()
    first = httpx.get(server.url + "/api/domains", timeout=30).json()
    assert first["ready"]["driver"] is False  # answered before the set was built
    deadline = time.monotonic() + 300
    while not httpx.get(server.url + "/api/domains", timeout=30).json()["ready"]["driver"]:
        assert time.monotonic() < deadline, server.log.read_text()
        time.sleep(0.2)
    while "dempref serve: driver ready (" not in server.log.read_text():  # said on stderr
        assert time.monotonic() < deadline, server.log.read_text()
        time.sleep(0.2)


def test_the_robot_choices_load_the_search_kernels_in_the_background(make_client):
    client = make_client()
    manager = client.app.state.manager
    assert manager._warm_up is None  # nothing before a page asks
    assert client.get("/api/domains").status_code == 200
    started = manager._warm_up
    assert started is not None and manager.warm_up() is started  # once per server
    started.join(120)
    assert not started.is_alive()
