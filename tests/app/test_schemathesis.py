"""Schemathesis over the live server, as `schemathesis run --checks all` runs it: every
operation of the app's own OpenAPI schema, with generated parameters and bodies (the
coverage, fuzzing and stateful phases), on real sessions, a study and a participant
(``tests/app/schemathesis.toml``), a bounded number of examples per operation. Every
check must pass: no 5xx, no undocumented status code or content type, every response
matching its schema, schema-valid data accepted and invalid data refused."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("schemathesis")
httpx = pytest.importorskip("httpx2")

CONFIG = Path(__file__).with_name("schemathesis.toml")
EXAMPLES_PER_OPERATION = 8
SEED = 0


def _resources(url):
    """Real resources for the operations that need them, named as the config reads them."""
    with httpx.Client(base_url=url, timeout=300) as http:

        def session(**config):
            created = http.post("/api/sessions", json={"max_queries": 50, **config})
            assert created.status_code == 201, created.text
            return created.json()["id"], created.json()["token"]

        env = {}
        env["DEMPREF_SESSION"], env["DEMPREF_SESSION_TOKEN"] = session()
        env["DEMPREF_STOPPED_SESSION"], env["DEMPREF_STOPPED_SESSION_TOKEN"] = session()
        lander, token = session(domain="lunar_lander")
        env["DEMPREF_LANDER_SESSION"], env["DEMPREF_LANDER_SESSION_TOKEN"] = lander, token
        password = "pass-word"
        study = http.post(
            "/api/studies", json={"algorithms": [{"acquisition": "random"}], "password": password}
        ).json()
        participant = http.post(f"/api/studies/{study['id']}/participants").json()
        step = http.get(
            f"/api/participants/{participant['id']}/query",
            headers={"Authorization": f"Bearer {participant['token']}"},
        ).json()
        env["DEMPREF_MEDIA"] = step["query"]["options"][0]["player_url"].rsplit("/", 1)[1]
        env.update(
            DEMPREF_STUDY=study["id"],
            DEMPREF_STUDY_PASSWORD=password,
            DEMPREF_PARTICIPANT=participant["id"],
            DEMPREF_PARTICIPANT_TOKEN=participant["token"],
        )
    return env


def test_schemathesis_with_every_check_passes_on_the_live_server(server_factory):
    server = server_factory(extra=["--no-prerender", "--sim-queries", "60"]).start()
    env = dict(os.environ, **_resources(server.url), NO_COLOR="1")
    done = subprocess.run(
        [sys.executable, "-m", "schemathesis.cli", "--config-file", str(CONFIG), "run",
         f"{server.url}/openapi.json", "--checks", "all",
         "--max-examples", str(EXAMPLES_PER_OPERATION), "--seed", str(SEED),
         "--workers", "1", "--no-shrink"],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
        check=False,
    )  # fmt: skip
    summary = done.stdout[done.stdout.rfind("SUMMARY") :]
    assert done.returncode == 0, done.stdout[-6000:] + done.stderr[-2000:]
    schema = httpx.get(f"{server.url}/openapi.json", timeout=60).json()
    n = sum(len(methods) for methods in schema["paths"].values())  # every operation, tested
    assert n >= 30 and f"Selected: {n}/{n}" in summary and f"Tested: {n}" in summary, summary
    generated = re.search(r"(\d+) generated", summary)
    assert generated and int(generated.group(1)) > 500, summary
    assert "failure" not in summary.split("Test cases:")[1].splitlines()[1], summary
    print(summary, file=sys.stderr)  # the counts, for the record (-s shows them)
    server_log = Path(server.log).read_text()
    assert "Traceback" not in server_log, server_log[-3000:]
