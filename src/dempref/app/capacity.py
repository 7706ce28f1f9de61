"""How many people this host serves at once: a load run of simulated people, and a sweep.

A *load run* starts ``dempref serve`` on 127.0.0.1 (a free port, a fresh
database, the given query-set cache) and runs ``n`` concurrent sessions on
Driver, each answering ``answers`` questions as a simulated person of the
library (weak answers, β = 5, from its own seed) who watches each question for
``think`` seconds on average (uniform in 0.5-1.5 times it). It then counts the
answers in the database (none may be lost or duplicated) and the latency of
getting the next question after an answer: ``next`` = POST ``/answers`` (store,
update, choose) + GET ``/query``.

A *sweep* finds the largest number of sessions whose ``next`` p95 stays within
a target with nothing lost: doubling from a first count until one fails, then
halving the bracket, a bounded number of runs, each on a fresh server. This is
what ``dempref serve --capacity`` runs on the host it is asked on, because
hosts of one kind differ several times in speed (``benchmarks/load_app.py``
runs the same with more options).

The clients use the standard library's HTTP client, so the app's extra is all
that is needed.
"""

from __future__ import annotations

import http.client
import json
import os
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from dempref.learner_spec import LearnerSpec
from dempref.runs import SeedTree, simulated_user
from dempref.users import DEFAULT_BETA


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def load_average() -> float:
    """The 1-minute load average (``nan`` where the system does not say)."""
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


class _Client:
    """A kept-alive HTTP connection to the server, JSON in and out; a request whose
    connection was closed under it is sent again once (as a browser does)."""

    def __init__(self, port: int, timeout: float) -> None:
        self.port, self.timeout = port, timeout
        self.headers: dict[str, str] = {"Content-Type": "application/json"}
        self.connection = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
        self.resent = 0

    def request(self, method: str, path: str, body: Any = None) -> tuple[int, Any]:
        payload = None if body is None else json.dumps(body)
        for attempt in (0, 1):
            try:
                self.connection.request(method, path, body=payload, headers=self.headers)
                response = self.connection.getresponse()
                data = response.read()
                return response.status, json.loads(data) if data else None
            except (http.client.HTTPException, ConnectionError, OSError):
                self.connection.close()
                self.connection = http.client.HTTPConnection(
                    "127.0.0.1", self.port, timeout=self.timeout
                )
                if attempt:
                    raise
                self.resent += 1
        raise AssertionError("unreachable")

    def close(self) -> None:
        self.connection.close()


def _one_session(
    port: int, n_answers: int, think: float, deadline: float, seed: int
) -> tuple[str, int, dict[str, Any]]:
    """One simulated person: create a session, answer ``n_answers`` questions."""
    rng = np.random.default_rng(seed)
    seeds = SeedTree.of_run(seed)
    person = None  # made when the feature dimension is known
    times: dict[str, Any] = {"query": [], "answer": [], "next": [], "spurious_409": 0}
    client = _Client(port, timeout=120)
    # each simulated person is a client of its own behind the proxy the server trusts, so
    # the per-client limits (sessions per 10 minutes) hold for each of them, not for all
    client.headers["X-Forwarded-For"] = f"10.{seed >> 16 & 255}.{seed >> 8 & 255}.{seed & 255}"
    try:
        status, body = client.request(
            "POST", "/api/sessions", {"max_queries": n_answers, "cost": 0.0}
        )
        if status != 201:
            raise RuntimeError(f"POST /api/sessions answered {status}: {body}")
        session_id = body["id"]
        client.headers["Authorization"] = f"Bearer {body['token']}"
        answered, last_answer = 0, None
        while answered < n_answers and time.monotonic() < deadline:
            start = time.perf_counter()
            status, query = client.request("GET", f"/api/sessions/{session_id}/query")
            if status != 200:
                raise RuntimeError(f"GET /query answered {status}: {query}")
            elapsed = time.perf_counter() - start
            times["query"].append(elapsed)
            if last_answer is not None:
                times["next"].append(last_answer + elapsed)
            if query["done"]:
                break
            features = np.array([list(o["features"].values()) for o in query["options"]])
            if person is None:
                spec = LearnerSpec(choice="weak", beta=DEFAULT_BETA)
                person = simulated_user(spec, features.shape[1], seeds)
            if think:
                time.sleep(rng.uniform(0.5, 1.5) * think)
            start = time.perf_counter()
            answer = {"query_id": query["query_id"], "answer": query["answers"][person(features)]}
            status, body = client.request("POST", f"/api/sessions/{session_id}/answers", answer)
            refused = status == 409 and "already answered" not in json.dumps(body)
            if refused:  # refused for no reason of the client's: ask again
                times["spurious_409"] += 1
                continue
            if status not in (200, 409):
                raise RuntimeError(f"POST /answers answered {status}: {body}")
            last_answer = time.perf_counter() - start
            times["answer"].append(last_answer)
            answered += 1
        if last_answer is not None:  # the question after the last answer (or "done")
            start = time.perf_counter()
            client.request("GET", f"/api/sessions/{session_id}/query")
            times["next"].append(last_answer + time.perf_counter() - start)
        times["resent"] = client.resent
        return session_id, answered, times
    finally:
        client.close()


def start_server(
    db: Path, port: int, *, queries: int, cache_dir: str | None, extra: tuple[str, ...] = ()
) -> subprocess.Popen:
    """``dempref serve`` on 127.0.0.1:``port`` (waits until it answers)."""
    command = [sys.executable, "-m", "dempref", "serve", "--host", "127.0.0.1",
               "--port", str(port), "--db", str(db), "--query-set-size", str(queries),
               "--trusted-proxy", "127.0.0.1", *extra]  # fmt: skip
    if cache_dir:
        command += ["--cache-dir", str(cache_dir)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError("the server exited while starting")
        try:
            status, body = _Client(port, timeout=5).request("GET", "/api/domains")
            if status == 200 and body["ready"].get("driver"):
                return process
        except OSError:
            pass
        time.sleep(0.3)
    process.kill()
    raise RuntimeError("the server did not start in time")


def run_load(
    n_sessions: int,
    *,
    answers: int = 10,
    think: float = 5.0,
    queries: int = 100_000,
    cache_dir: str | None = None,
    timeout: float = 900.0,
    serve_args: tuple[str, ...] = (),
) -> dict[str, Any]:
    """One load run of ``n_sessions`` simulated people on a fresh server.

    Returns:
        ``sessions``, ``answers_sent``, ``answers_in_db``, ``lost``, ``duplicated``,
        ``unexpected``, ``finished``, ``spurious_409``, ``resent``, ``answers_per_second``,
        ``load_before``, ``load_after``, and the p50 and p95 (s) of ``query`` (GET the
        open question), ``answer`` (POST an answer) and ``next`` (their sum).
    """
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "load.sqlite"
        port = free_port()
        load_before = load_average()
        process = start_server(db, port, queries=queries, cache_dir=cache_dir, extra=serve_args)
        try:
            deadline = time.monotonic() + timeout
            begin = time.perf_counter()
            with ThreadPoolExecutor(max_workers=n_sessions) as pool:
                futures = [
                    pool.submit(_one_session, port, answers, think, deadline, seed)
                    for seed in range(n_sessions)
                ]
                results = [future.result() for future in futures]
            wall = time.perf_counter() - begin
        finally:
            process.terminate()
            try:
                process.wait(20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(10)
        with sqlite3.connect(db) as connection:
            rows = connection.execute(
                "SELECT session_id, COUNT(*), COUNT(DISTINCT query_id) FROM events"
                " WHERE kind = 'answer' GROUP BY session_id"
            ).fetchall()
    stored = {sid: (count, distinct) for sid, count, distinct in rows}
    sent = {sid: answered for sid, answered, _ in results}
    latencies = {
        key: np.concatenate([np.asarray(t[key], dtype=float) for _, _, t in results])
        for key in ("query", "answer", "next")
    }
    summary = {
        "sessions": n_sessions,
        "think_s": think,
        "answers_sent": sum(sent.values()),
        "answers_in_db": sum(c for c, _ in stored.values()),
        "lost": sum(max(0, sent[s] - stored.get(s, (0, 0))[0]) for s in sent),
        "duplicated": sum(count - distinct for count, distinct in stored.values()),
        "unexpected": sum(max(0, stored.get(s, (0, 0))[0] - sent[s]) for s in sent),
        "finished": sum(sent.values()) == n_sessions * answers,
        "spurious_409": sum(t["spurious_409"] for _, _, t in results),
        "resent": sum(t["resent"] for _, _, t in results),
        "wall_seconds": round(wall, 1),
        "answers_per_second": round(sum(sent.values()) / wall, 2),
        "load_before": round(load_before, 2),
        "load_after": round(load_average(), 2),
    }
    for key, values in latencies.items():
        for q in (50, 95):
            value = round(float(np.percentile(values, q)), 3) if len(values) else None
            summary[f"{key}_p{q}_s"] = value
    return summary


def passes(summary: dict[str, Any], target: float) -> bool:
    """Whether a run kept the ``next`` p95 within ``target`` seconds and lost nothing."""
    return bool(
        summary["finished"]
        and summary["lost"] == summary["duplicated"] == summary["unexpected"] == 0
        and summary["next_p95_s"] is not None
        and summary["next_p95_s"] <= target
    )


def sweep(
    measure: Callable[[int], dict[str, Any]],
    first: int,
    *,
    target: float = 1.0,
    max_sessions: int = 400,
    max_runs: int = 6,
    on_run: Callable[[dict[str, Any]], None] | None = None,
) -> tuple[int, int | None, dict[int, dict[str, Any]]]:
    """The largest number of sessions that passes, by doubling then bisection (bounded).

    Args:
        measure: ``measure(n)``: one load run of ``n`` sessions (:func:`run_load`).
        first: the first count tried.
        target: p95 bound of ``next``, seconds.
        max_sessions, max_runs: bounds of the sweep.
        on_run: called with each run's summary as it ends.

    Returns:
        ``(largest passing, smallest failing or None, {count: summary})``.
    """
    tried: dict[int, dict[str, Any]] = {}

    def run(n: int) -> bool:
        tried[n] = measure(n)
        if on_run is not None:
            on_run(tried[n])
        return passes(tried[n], target)

    good, bad = (first, None) if run(first) else (0, first)
    while len(tried) < max_runs:
        if bad is None:
            if good >= max_sessions:
                break
            n = min(2 * good, max_sessions)
        else:
            if bad - good <= max(1, good // 10):  # within 10 %: close enough
                break
            n = (good + bad) // 2
        if n in tried or n < 1:
            break
        if run(n):
            good = max(good, n)
        else:
            bad = n if bad is None else min(bad, n)
    return good, bad, tried
