"""Fixtures of the app tests: a TestClient on a throw-away database, small query sets."""

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

N_QUERIES = 300
ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts"


@pytest.fixture(scope="session")
def artifacts():
    """Where the browser tests save screenshots (``test-artifacts/``, not in git)."""
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS


@pytest.fixture(scope="session")
def n_queries():
    return N_QUERIES


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("query-sets")


@pytest.fixture
def make_client(tmp_path, cache_dir):
    """A factory of TestClients on one database file (a new one is a restarted server)."""
    from fastapi.testclient import TestClient

    from dempref.app.server import create_app

    clients = []

    def make(**kwargs):
        settings = {"n_queries": N_QUERIES, "cache_dir": cache_dir, "prerender": False}
        app = create_app(tmp_path / "app.sqlite", **{**settings, **kwargs})
        client = TestClient(app, base_url="http://127.0.0.1")
        client.__enter__()  # one event loop for every request, as under uvicorn
        clients.append(client)
        return client

    yield make
    for client in clients:
        client.__exit__(None, None, None)
        client.app.state.manager.close()
        client.app.state.manager.store.close()


@pytest.fixture
def client(make_client):
    return make_client()


def _start_session(client, **config):
    # Without the stopping rule unless a test asks for a cost: tests count their questions.
    config.setdefault("cost", 0.0)
    response = client.post("/api/sessions", json=config)
    assert response.status_code == 201, response.text
    body = response.json()
    client.cookies.clear()
    return body["id"], {"Authorization": f"Bearer {body['token']}"}


@pytest.fixture
def start_session():
    """``start_session(client, **config) -> (id, auth headers)``; clears the cookie it set."""
    return _start_session


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``dempref serve`` as a subprocess on 127.0.0.1 (always stopped by the fixture)."""

    def __init__(self, db, cache_dir, port=None, extra=(), env=None):
        self.db, self.cache_dir, self.extra = db, cache_dir, list(extra)
        self.env = dict(env or {})
        self.port = port or free_port()
        self.process = None

    @property
    def url(self):
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout=120):
        import httpx2 as httpx

        env = dict(os.environ, PYTHONUNBUFFERED="1", **self.env)
        # A file, not a pipe: a pipe nobody reads would block a talkative server.
        self.log = Path(str(self.db) + f".{self.port}.log")
        with open(self.log, "wb") as log:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "dempref", "serve", "--port", str(self.port), "--db",
                 str(self.db), "--query-set-size", str(N_QUERIES), "--cache-dir",
                 str(self.cache_dir), *self.extra],
                stdout=subprocess.DEVNULL,
                stderr=log,
                env=env,
            )  # fmt: skip
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"server exited: {self.log.read_text()}")
            try:
                httpx.get(self.url + "/api/domains", timeout=1)
                return self
            except httpx.HTTPError:
                time.sleep(0.2)
        raise RuntimeError("server did not start in time")

    def kill(self):
        if self.process and self.process.poll() is None:
            self.process.kill()
            self.process.wait(10)

    def stop(self):
        if self.process and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(10)


@pytest.fixture
def server_factory(tmp_path, cache_dir):
    servers = []

    def make(**kwargs):
        server = Server(tmp_path / "served.sqlite", cache_dir, **kwargs)
        servers.append(server)
        return server

    yield make
    for server in servers:
        server.stop()


@pytest.fixture(scope="module")
def module_server(tmp_path_factory, cache_dir):
    """``module_server(**kwargs)``: one started server shared by a module's tests."""
    servers = []

    def make(**kwargs):
        db = tmp_path_factory.mktemp("served") / "served.sqlite"
        servers.append(Server(db, cache_dir, **kwargs))
        return servers[-1].start()

    yield make
    for server in servers:
        server.stop()
