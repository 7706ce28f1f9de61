"""Reliability figures of the app and the CLI: hostile input per surface, injected faults.

Everything runs against real processes on 127.0.0.1 (free ports, temporary
databases) and prints one table, the one in the README's reliability section:

- hostile input: Hypothesis-generated ``.npz`` archives to the upload endpoint,
  JSON values as the body of every state-changing endpoint (on real sessions,
  participants and studies), ``.npz`` files to ``dempref simulate`` and JSON-lines
  files to ``dempref learn``; counted: tried, answered 4xx (or a one-line exit 2),
  5xx or tracebacks;
- SIGKILL during a burst: ``--sessions`` sessions answer at once, the server is
  killed mid-burst and restarted, ``--kills`` times; counted: answers
  acknowledged (HTTP 200 received) and answers stored;
- two workers: ``dempref serve --workers 2``, sessions answering over new
  connections (so over both processes); counted: acknowledged, stored, 409s.

    python benchmarks/reliability.py                 # the README's figures
    python benchmarks/reliability.py --quick         # a small run
"""

import argparse
import contextlib
import io
import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx2 as httpx
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from hostile import JSON_VALUES, hostile_jsonl, hostile_npz  # noqa: E402


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Served:
    """``dempref serve`` as a subprocess."""

    def __init__(self, db, cache, extra=(), port=None):
        self.db, self.port = db, port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.process = subprocess.Popen(
            [sys.executable, "-m", "dempref", "serve", "--port", str(self.port), "--db", str(db),
             "--queries", "300", "--cache-dir", str(cache), "--no-prerender", *extra],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        deadline = time.monotonic() + 180
        while True:
            try:
                httpx.get(self.url + "/api/domains", timeout=2)
                return
            except httpx.HTTPError:
                if time.monotonic() > deadline or self.process.poll() is not None:
                    raise SystemExit("the server did not start") from None
                time.sleep(0.3)

    def kill(self):
        self.process.send_signal(signal.SIGKILL)
        self.process.wait(30)

    def stop(self):
        if self.process.poll() is None:
            self.process.terminate()
            self.process.wait(30)


def stored_answers(db):
    """``(session id, query id)`` of every stored answer."""
    with sqlite3.connect(db) as connection:
        rows = connection.execute(
            "SELECT session_id, query_id FROM events WHERE kind = 'answer'"
        ).fetchall()
    return set(rows)


def fuzz(strategy, n, body):
    """Run ``body`` on ``n`` examples of ``strategy``; returns ``(tried, [outcome, ...])``."""
    outcomes = []

    @settings(max_examples=n, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(strategy)
    def run(example):
        outcomes.append(body(example))

    run()
    return outcomes


def http_upload(server, n):
    def body(archive):
        files = [("features", ("set.npz", archive, "application/octet-stream"))]
        files += [("media", (f"{i}.gif", GIF, "image/gif")) for i in range(2)]
        return httpx.post(server.url + "/api/trajectory-sets", files=files, timeout=120).status_code

    return fuzz(hostile_npz(), n, body)


def http_bodies(server, n):
    """JSON values as the body of every state-changing endpoint of real resources."""
    with httpx.Client(base_url=server.url, timeout=120) as http:
        session = http.post("/api/sessions", json={"max_queries": 500}).json()
        study = http.post(
            "/api/studies",
            json={"algorithms": [{"acquisition": "random"}], "password": "pass-word"},
        ).json()
        participant = http.post(f"/api/studies/{study['id']}/participants").json()
    sid, pid = session["id"], participant["id"]
    targets = [
        ("/api/sessions", None),
        (f"/api/sessions/{sid}/demonstrations", session["token"]),
        (f"/api/sessions/{sid}/answers", session["token"]),
        (f"/api/sessions/{sid}/teleop/x/step", session["token"]),
        ("/api/studies", None),
        (f"/api/participants/{pid}/answers", participant["token"]),
        (f"/api/participants/{pid}/final", participant["token"]),
    ]

    def body(example):
        (path, token), value = example
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.post(server.url + path, json=value, headers=headers, timeout=120).status_code

    return fuzz(st.tuples(st.sampled_from(targets), JSON_VALUES), n, body)


def cli(argv_for, strategy, n, folder, suffix):
    from dempref.cli import main

    def body(content):
        path = folder / f"hostile{suffix}"
        path.write_bytes(content)
        out, err = io.StringIO(), io.StringIO()
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(argv_for(path))
        except BaseException:  # noqa: BLE001 - a traceback is what is being counted
            return "traceback"
        lines = err.getvalue().strip().splitlines()
        if code == 0:
            return "ran"
        return "one line" if code == 2 and len(lines) == 1 else "traceback"

    return fuzz(strategy, n, body)


def burst(url, sessions, n_answers, new_connections):
    """Sessions answering at once; returns ``(acknowledged, refused)``: the ``(session id,
    query id)`` of every answer that got its 200, and the texts of the 409s."""
    acknowledged, refused = [], []
    lock = threading.Lock()

    def one(k):
        try:
            with httpx.Client(base_url=url, timeout=120) as http:
                created = http.post("/api/sessions", json={"max_queries": n_answers}).json()
            headers = {"Authorization": f"Bearer {created['token']}"}
            client = None if new_connections else httpx.Client(base_url=url, timeout=120)
            for _ in range(n_answers):
                http = client or httpx.Client(base_url=url, timeout=120)
                query = http.get(f"/api/sessions/{created['id']}/query", headers=headers).json()
                if query.get("done"):
                    break
                body = {"query_id": query["query_id"], "answer": k % 2}
                http = client or httpx.Client(base_url=url, timeout=120)
                response = http.post(
                    f"/api/sessions/{created['id']}/answers", headers=headers, json=body
                )
                with lock:
                    if response.status_code == 200:
                        acknowledged.append((created["id"], query["query_id"]))
                    elif response.status_code == 409:
                        refused.append(response.text)
        except (httpx.HTTPError, KeyError, json.JSONDecodeError):
            pass  # the server was killed under this session

    with ThreadPoolExecutor(sessions) as pool:
        list(pool.map(one, range(sessions)))
    return acknowledged, refused


def sigkill_bursts(folder, kills, sessions):
    db = folder / "kill.sqlite"
    acknowledged = []
    for round_ in range(kills):
        server = Served(db, folder / "cache")
        killer = threading.Timer(2.0 + round_ % 3, server.kill)
        killer.start()
        done, _ = burst(server.url, sessions, 20, new_connections=False)
        killer.join()
        server.stop()
        acknowledged += done
    stored = stored_answers(db)
    return len(acknowledged), len(stored), len(set(acknowledged) - stored)


def two_workers(folder, sessions, n_answers):
    db = folder / "workers.sqlite"
    server = Served(db, folder / "cache", extra=["--workers", "2"])
    try:
        acknowledged, refused = burst(server.url, sessions, n_answers, new_connections=True)
    finally:
        server.stop()
    stored = stored_answers(db)
    return len(acknowledged), len(stored), len(set(acknowledged) - stored), len(refused)


GIF = b""


def main():
    global GIF
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small run")
    args = parser.parse_args()
    n = 20 if args.quick else 150
    kills, sessions = (1, 4) if args.quick else (3, 10)
    import numpy as np

    from dempref import media

    GIF = media.gif([np.full((8, 8, 3), 40 * k, dtype=np.uint8) for k in range(3)], 5.0)
    load = os.getloadavg()[0]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        server = Served(folder / "fuzz.sqlite", folder / "cache")
        try:
            codes = http_upload(server, n)
            rows.append(("HTTP upload (.npz)", len(codes), sum(400 <= c < 500 for c in codes),
                         sum(c < 300 for c in codes), sum(c >= 500 for c in codes)))  # fmt: skip
            codes = http_bodies(server, n)
            rows.append(("HTTP JSON bodies", len(codes), sum(400 <= c < 500 for c in codes),
                         sum(c < 300 for c in codes), sum(c >= 500 for c in codes)))  # fmt: skip
        finally:
            server.stop()
        outcomes = cli(
            lambda p: ["simulate", "--features", str(p), "--queries", "1", "--samples", "4",
                       "--quiet"],
            hostile_npz(), n, folder, ".npz",
        )  # fmt: skip
        rows.append(("simulate --features", len(outcomes), outcomes.count("one line"),
                     outcomes.count("ran"), outcomes.count("traceback")))  # fmt: skip
        outcomes = cli(
            lambda p: ["learn", "--data", str(p), "--samples", "4"], hostile_jsonl(), n, folder,
            ".jsonl",
        )  # fmt: skip
        rows.append(("learn --data", len(outcomes), outcomes.count("one line"),
                     outcomes.count("ran"), outcomes.count("traceback")))  # fmt: skip
        killed = sigkill_bursts(folder, kills, sessions)
        workers = two_workers(folder, sessions // 2 or 1, 6)
    print(f"load average at the start: {load:.2f}")
    print(
        "| surface | inputs tried | refused with a message | accepted (valid) | 5xx or traceback |"
    )
    print("|---|---|---|---|---|")
    for name, tried, refused, accepted, broken in rows:
        print(f"| {name} | {tried} | {refused} | {accepted} | {broken} |")
    print()
    print("| fault injected | answers acknowledged | answers stored | lost | spurious 409 |")
    print("|---|---|---|---|---|")
    print(f"| SIGKILL during a burst of {sessions} sessions, {kills}x | {killed[0]} | {killed[1]} "
          f"| {killed[2]} | - |")  # fmt: skip
    print(f"| 2 workers, {sessions // 2 or 1} sessions over new connections | {workers[0]} "
          f"| {workers[1]} | {workers[2]} | {workers[3]} |")  # fmt: skip
    broken = sum(r[4] for r in rows) + killed[2] + workers[2] + workers[3]
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
