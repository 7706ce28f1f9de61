"""Property-based fuzzing of the real app from its own OpenAPI schema (Schemathesis): every
operation, with generated parameters and bodies, on real sessions and participants, never
gets a 5xx, and every documented response matches its schema. Bounded per operation."""

import shutil
import tempfile
from pathlib import Path

import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.checks import not_a_server_error, response_schema_conformance  # noqa: E402

EXAMPLES_PER_OPERATION = 12


def _app():
    from dempref.app.server import create_app

    folder = Path(tempfile.mkdtemp(prefix="dempref-fuzz-"))
    return folder, create_app(
        folder / "fuzz.sqlite",
        n_queries=200,
        cache_dir=folder / "query-sets",
        prerender=False,
        allowed_hosts=("testserver",),  # the host Schemathesis's ASGI transport names
    )


# Loaded at import: Schemathesis's lazy fixture loader does not run under this pytest.
FOLDER, APP = _app()
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@pytest.fixture(scope="module")
def app():
    yield APP
    APP.state.manager.close()
    APP.state.manager.store.close()
    shutil.rmtree(FOLDER, ignore_errors=True)


@pytest.fixture(scope="module")
def identities(app):
    """A study with one participant, to point generated participant and study ids at."""
    from fastapi.testclient import TestClient

    with TestClient(app, base_url="http://127.0.0.1") as client:
        study = client.post(
            "/api/studies",
            json={"algorithms": [{"acquisition": "random"}], "password": "pass-word"},
        ).json()
        participant = client.post(f"/api/studies/{study['id']}/participants").json()
    return {"study_id": study["id"], "participant": participant}


@schema.parametrize()
@settings(
    max_examples=EXAMPLES_PER_OPERATION,
    deadline=None,
    suppress_health_check=list(HealthCheck),
)
def test_no_operation_reaches_a_5xx_or_breaks_its_schema(case, app, identities):
    from fastapi.testclient import TestClient

    parameters = case.path_parameters or {}
    headers = dict(case.headers or {})
    with TestClient(app, base_url="http://127.0.0.1") as client:
        if "session_id" in parameters:  # a fresh real session: its token opens it
            created = client.post("/api/sessions", json={"max_queries": 3}).json()
            parameters["session_id"] = created["id"]
            headers["Authorization"] = f"Bearer {created['token']}"
        if "participant_id" in parameters:
            parameters["participant_id"] = identities["participant"]["id"]
            headers["Authorization"] = f"Bearer {identities['participant']['token']}"
        if "study_id" in parameters:
            parameters["study_id"] = identities["study_id"]
    case.headers = headers
    response = case.call_and_validate(checks=[not_a_server_error, response_schema_conformance])
    assert response.status_code < 500
