"""Load test of the web app: many people answering questions at once.

Starts ``dempref serve`` on 127.0.0.1 itself (a free port, a temporary
database), runs ``--sessions`` concurrent sessions on Driver that each answer
``--answers`` questions, then counts the answers in the database (none lost,
none duplicated) and prints latency percentiles. Bounded in count and time:
the whole run stops after ``--timeout`` seconds.

    python benchmarks/load_app.py                       # 50 sessions x 10 answers, 100,000 queries
    python benchmarks/load_app.py --think 5             # with 5 s of "watching" per question
    python benchmarks/load_app.py --think 5 --sweep     # and the most sessions keeping p95 <= 1 s
    python benchmarks/load_app.py --workers 2           # two server processes on the database

A 409 that is not "already answered" (an answer refused for no fault of the
client) is counted as ``spurious_409``; a run passes with none.

Each simulated person is its own client, as people behind a reverse proxy are:
the server trusts 127.0.0.1 as its proxy (``--trusted-proxy``) and each session
sends its own ``X-Forwarded-For``, so the per-client limit on new sessions
(60 in 10 minutes) counts each person, not the benchmark.

Latencies: ``query`` is GET /query (the next question, already chosen),
``answer`` is POST /answers (stores the answer, updates the belief, chooses the
next question), ``next`` is their sum: from sending an answer to holding the
next question.

``--sweep`` then looks for the largest number of sessions whose ``next`` p95
stays within ``--target`` seconds with nothing lost or duplicated, each
count on a fresh server: doubling from ``--sessions`` until a count fails or
``--sweep-max`` is reached, then halving the bracket; at most
``--sweep-runs`` runs in all, so the sweep is bounded in time.
"""

import argparse
import json
import os
import socket
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import httpx2 as httpx
import numpy as np

from dempref.learner_spec import LearnerSpec
from dempref.runs import SeedTree, simulated_user
from dempref.users import CALIBRATED_BETA


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_ready(url, process, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise SystemExit("the server exited during startup")
        try:
            httpx.get(url + "/api/domains", timeout=2)
            return
        except httpx.HTTPError:
            time.sleep(0.5)
    raise SystemExit("the server did not start in time")


RESET = (httpx.ReadError, httpx.WriteError, httpx.RemoteProtocolError)


def send(http, method, path, stats, **kwargs):
    """A request, sent again once if a kept-alive connection was closed under it (as a
    browser does). An answer sent twice is safe: the server refuses the second (409)."""
    try:
        return http.request(method, path, **kwargs)
    except RESET:
        stats["resent"] += 1
        return http.request(method, path, **kwargs)


def simulated_answer(person, query):
    """The answer a simulated person gives to a query of the API, as the API takes it."""
    features = np.array([list(option["features"].values()) for option in query["options"]])
    return query["answers"][person(features)]


def one_session(url, n_answers, think, deadline, rng_seed):
    rng = np.random.default_rng(rng_seed)
    seeds = SeedTree.of_run(rng_seed)
    person = None  # a simulated user of the library's, made when the features' size is known
    times = {"query": [], "answer": [], "next": [], "resent": 0, "spurious_409": 0}
    person_address = f"10.{rng_seed >> 16 & 255}.{rng_seed >> 8 & 255}.{rng_seed & 255}"
    forwarded = {"X-Forwarded-For": person_address}  # this person, behind the proxy
    with httpx.Client(base_url=url, timeout=120, headers=forwarded) as http:
        created = http.post("/api/sessions", json={"max_queries": n_answers, "cost": 0.0})
        created.raise_for_status()
        body = created.json()
        http.cookies.clear()
        headers = {"Authorization": f"Bearer {body['token']}"}
        answered = 0
        last_answer = None
        while answered < n_answers and time.monotonic() < deadline:
            start = time.perf_counter()
            query = send(http, "GET", f"/api/sessions/{body['id']}/query", times, headers=headers)
            query.raise_for_status()
            elapsed = time.perf_counter() - start
            times["query"].append(elapsed)
            if last_answer is not None:
                times["next"].append(last_answer + elapsed)
            query = query.json()
            if query["done"]:
                break
            if person is None:
                spec = LearnerSpec(choice="weak", beta=CALIBRATED_BETA)
                person = simulated_user(spec, len(query["options"][0]["features"]), seeds)
            if think:
                time.sleep(rng.uniform(0.5, 1.5) * think)
            start = time.perf_counter()
            response = send(
                http,
                "POST",
                f"/api/sessions/{body['id']}/answers",
                times,
                headers=headers,
                json={"query_id": query["query_id"], "answer": simulated_answer(person, query)},
            )
            if response.status_code == 409 and "already answered" not in response.text:
                times["spurious_409"] += 1  # refused for no reason of the client's: ask again
                continue
            if not (response.status_code == 409 and "already answered" in response.text):
                response.raise_for_status()  # a 409 "already answered": the first one arrived
            last_answer = time.perf_counter() - start
            times["answer"].append(last_answer)
            answered += 1
        if last_answer is not None:  # the question after the last answer (or "done")
            start = time.perf_counter()
            last = send(http, "GET", f"/api/sessions/{body['id']}/query", times, headers=headers)
            last.raise_for_status()
            times["next"].append(last_answer + time.perf_counter() - start)
    return body["id"], answered, times


def run_load(args, n_sessions):
    """One load run on a fresh server; the summary dict."""
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "load.sqlite"
        port = free_port()
        url = f"http://127.0.0.1:{port}"
        command = [sys.executable, "-m", "dempref", "serve", "--host", "127.0.0.1",
                   "--port", str(port), "--db", str(db),
                   "--queries", str(args.queries), "--trusted-proxy", "127.0.0.1"]  # fmt: skip
        if args.cache_dir:
            command += ["--cache-dir", args.cache_dir]
        if args.selection_threads:
            command += ["--selection-threads", str(args.selection_threads)]
        if args.workers > 1:
            command += ["--workers", str(args.workers)]
        started = time.monotonic()
        load_before = os.getloadavg()[0]
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, env=dict(os.environ))
        try:
            wait_ready(url, process, timeout=min(args.timeout, 600))
            ready = time.monotonic() - started
            print(f"server ready in {ready:.1f} s ({args.queries} Driver queries), "
                  f"{n_sessions} sessions", flush=True)  # fmt: skip
            deadline = time.monotonic() + args.timeout
            begin = time.perf_counter()
            results = []
            lock = threading.Lock()
            with ThreadPoolExecutor(max_workers=n_sessions) as pool:
                futures = [
                    pool.submit(one_session, url, args.answers, args.think, deadline, seed)
                    for seed in range(n_sessions)
                ]
                for future in as_completed(futures):
                    with lock:
                        results.append(future.result())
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
    lost = sum(max(0, sent[s] - stored.get(s, (0, 0))[0]) for s in sent)
    duplicated = sum(count - distinct for count, distinct in stored.values())
    extra = sum(max(0, stored.get(s, (0, 0))[0] - sent[s]) for s in sent)
    summary = {
        "sessions": n_sessions,
        "think_s": args.think,
        "answers_sent": sum(sent.values()),
        "answers_in_db": sum(c for c, _ in stored.values()),
        "lost": lost,
        "duplicated": duplicated,
        "unexpected": extra,
        "finished": sum(sent.values()) == n_sessions * args.answers,
        "resent": sum(t["resent"] for _, _, t in results),
        "spurious_409": sum(t["spurious_409"] for _, _, t in results),
        "wall_seconds": round(wall, 1),
        "answers_per_second": round(sum(sent.values()) / wall, 2),
        "load_before": round(load_before, 2),
        "load_after": round(os.getloadavg()[0], 2),
    }
    for key in ("query", "answer", "next"):
        values = np.concatenate([np.asarray(t[key]) for _, _, t in results])
        summary[f"{key}_p50_s"] = round(float(np.percentile(values, 50)), 3)
        summary[f"{key}_p95_s"] = round(float(np.percentile(values, 95)), 3)
    return summary


def passes(summary, target):
    """Whether a run kept the ``next`` p95 within ``target`` and lost nothing."""
    return (
        summary["finished"]
        and summary["lost"] == summary["duplicated"] == summary["unexpected"] == 0
        and summary["next_p95_s"] <= target
    )


def sweep(args, first):
    """The largest number of sessions that passes, by doubling then bisection (bounded)."""
    tried = {first["sessions"]: first}
    good = first["sessions"] if passes(first, args.target) else 0
    bad = None if good else first["sessions"]
    while len(tried) < args.sweep_runs:
        if bad is None:
            if good >= args.sweep_max:
                break
            n = min(2 * good, args.sweep_max)
        else:
            n = (good + bad) // 2
            if bad - good <= max(1, good // 10):  # within 10 %: close enough
                break
        if n in tried or n < 1:
            break
        tried[n] = run_load(args, n)
        print(json.dumps(tried[n]), flush=True)
        if passes(tried[n], args.target):
            good = max(good, n)
        else:
            bad = n if bad is None else min(bad, n)
    return good, bad, tried


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=50)
    parser.add_argument("--answers", type=int, default=10)
    parser.add_argument("--queries", type=int, default=100_000)
    parser.add_argument("--think", type=float, default=0.0, help="mean seconds per question")
    parser.add_argument("--timeout", type=float, default=900.0, help="bound on one run (s)")
    parser.add_argument("--cache-dir", default=None, help="query-set cache (default dempref's)")
    parser.add_argument(
        "--selection-threads", type=int, default=None, help="passed to dempref serve"
    )
    parser.add_argument("--workers", type=int, default=1, help="server processes (dempref serve)")
    parser.add_argument("--sweep", action="store_true", help="find the most sessions that pass")
    parser.add_argument("--target", type=float, default=1.0, help="p95 of next, seconds")
    parser.add_argument("--sweep-max", type=int, default=400, help="most sessions tried")
    parser.add_argument("--sweep-runs", type=int, default=6, help="most runs in the sweep")
    parser.add_argument("--json", default=None, help="write the summaries here")
    args = parser.parse_args()
    if not (1 <= args.sessions <= 400 and 1 <= args.answers <= 100):
        raise SystemExit("--sessions must be 1..400 and --answers 1..100")
    if not (1 <= args.sweep_max <= 400 and 1 <= args.sweep_runs <= 12):
        raise SystemExit("--sweep-max must be 1..400 and --sweep-runs 1..12")

    summary = run_load(args, args.sessions)
    print(json.dumps(summary, indent=2), flush=True)
    ok = summary["lost"] == summary["duplicated"] == summary["unexpected"] == 0
    ok = ok and summary["spurious_409"] == 0
    report = {"run": summary}
    if args.sweep:
        good, bad, tried = sweep(args, summary)
        report.update(largest_passing=good, smallest_failing=bad, sweep=list(tried.values()))
        bound = f"{bad} failed" if bad is not None else f"none failed up to {args.sweep_max}"
        print(
            f"largest number of sessions with next p95 <= {args.target} s and nothing lost: "
            f"{good} ({bound}; {len(tried)} runs, think {args.think} s)"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
