"""Load test of the web app: many people answering questions at once.

Starts ``dempref serve`` on 127.0.0.1 itself (a free port, a temporary
database), runs ``--sessions`` concurrent sessions on Driver that each answer
``--answers`` questions, then counts the answers in the database (none lost,
none duplicated) and prints latency percentiles. Bounded in count and time:
the whole run stops after ``--timeout`` seconds.

    python benchmarks/load_app.py                       # 50 sessions x 10 answers, 100,000 queries
    python benchmarks/load_app.py --think 2             # with 2 s of "watching" per question

Latencies: ``query`` is GET /query (the next question, already chosen),
``answer`` is POST /answers (stores the answer, updates the belief, chooses the
next question), ``next`` is their sum: from sending an answer to holding the
next question.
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

import httpx
import numpy as np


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


def one_session(url, n_answers, think, deadline, rng_seed):
    rng = np.random.default_rng(rng_seed)
    times = {"query": [], "answer": [], "next": []}
    with httpx.Client(base_url=url, timeout=120) as http:
        created = http.post("/api/sessions", json={"max_queries": n_answers, "cost": 0.0})
        created.raise_for_status()
        body = created.json()
        http.cookies.clear()
        headers = {"Authorization": f"Bearer {body['token']}"}
        answered = 0
        last_answer = None
        while answered < n_answers and time.monotonic() < deadline:
            start = time.perf_counter()
            query = http.get(f"/api/sessions/{body['id']}/query", headers=headers)
            query.raise_for_status()
            elapsed = time.perf_counter() - start
            times["query"].append(elapsed)
            if last_answer is not None:
                times["next"].append(last_answer + elapsed)
            query = query.json()
            if query["done"]:
                break
            if think:
                time.sleep(rng.uniform(0.5, 1.5) * think)
            start = time.perf_counter()
            response = http.post(
                f"/api/sessions/{body['id']}/answers",
                headers=headers,
                json={"query_id": query["query_id"], "answer": int(rng.integers(0, 2))},
            )
            response.raise_for_status()
            last_answer = time.perf_counter() - start
            times["answer"].append(last_answer)
            answered += 1
        if last_answer is not None:  # the question after the last answer (or "done")
            start = time.perf_counter()
            http.get(f"/api/sessions/{body['id']}/query", headers=headers).raise_for_status()
            times["next"].append(last_answer + time.perf_counter() - start)
    return body["id"], answered, times


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=50)
    parser.add_argument("--answers", type=int, default=10)
    parser.add_argument("--queries", type=int, default=100_000)
    parser.add_argument("--think", type=float, default=0.0, help="mean seconds per question")
    parser.add_argument("--timeout", type=float, default=900.0, help="bound on the whole run (s)")
    parser.add_argument("--cache-dir", default=None, help="query-set cache (default dempref's)")
    parser.add_argument(
        "--selection-threads", type=int, default=None, help="passed to dempref serve"
    )
    args = parser.parse_args()
    if not (1 <= args.sessions <= 200 and 1 <= args.answers <= 100):
        raise SystemExit("--sessions must be 1..200 and --answers 1..100")

    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "load.sqlite"
        port = free_port()
        url = f"http://127.0.0.1:{port}"
        command = [sys.executable, "-m", "dempref", "serve", "--host", "127.0.0.1",
                   "--port", str(port), "--db", str(db),
                   "--queries", str(args.queries)]  # fmt: skip
        if args.cache_dir:
            command += ["--cache-dir", args.cache_dir]
        if args.selection_threads:
            command += ["--selection-threads", str(args.selection_threads)]
        started = time.monotonic()
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, env=dict(os.environ))
        try:
            wait_ready(url, process, timeout=min(args.timeout, 600))
            print(f"server ready in {time.monotonic() - started:.1f} s "
                  f"({args.queries} Driver queries)")  # fmt: skip
            deadline = time.monotonic() + args.timeout
            begin = time.perf_counter()
            results = []
            lock = threading.Lock()
            with ThreadPoolExecutor(max_workers=args.sessions) as pool:
                futures = [
                    pool.submit(one_session, url, args.answers, args.think, deadline, seed)
                    for seed in range(args.sessions)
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
            "sessions": args.sessions,
            "answers_sent": sum(sent.values()),
            "answers_in_db": sum(c for c, _ in stored.values()),
            "lost": lost,
            "duplicated": duplicated,
            "unexpected": extra,
            "wall_seconds": round(wall, 1),
            "answers_per_second": round(sum(sent.values()) / wall, 2),
        }
        for key in ("query", "answer", "next"):
            values = np.concatenate([np.asarray(t[key]) for _, _, t in results])
            summary[f"{key}_p50_s"] = round(float(np.percentile(values, 50)), 3)
            summary[f"{key}_p95_s"] = round(float(np.percentile(values, 95)), 3)
        print(json.dumps(summary, indent=2))
        return 0 if lost == duplicated == extra == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
