"""Reliability figures of the app and the CLI: hostile input per surface, injected faults.

Everything runs against real processes on 127.0.0.1 (free ports, temporary
databases) and prints one table, the one in docs/reliability.md:

- hostile input: Hypothesis-generated ``.npz`` archives to the upload endpoint,
  JSON values as the body of every state-changing endpoint (on real sessions,
  participants and studies), ``.npz`` files to ``dempref simulate`` and JSON-lines
  files to ``dempref learn``; counted: tried, answered 4xx (or a one-line exit 2),
  5xx or tracebacks;
- SIGKILL during a burst: ``--sessions`` sessions answer at once, the server is
  killed mid-burst and restarted, ``--kills`` times; counted: answers
  acknowledged (HTTP 200 received) and answers stored;
- two workers: ``dempref serve --workers 2``, sessions answering over new
  connections (so over both processes); counted: acknowledged, stored, 409s;
- attacks of the second hostile round, each counted as tried / held / got through:
  wrong experimenter passwords with a new ``X-Forwarded-For`` each, against a
  server that names no trusted proxy; new sessions and study joins from one
  client; live teleoperation episodes from four clients behind a trusted proxy
  (the 33rd: 503 with ``Retry-After``) and from one (the 9th: 429); results
  written to a device, a FIFO, a pipe, through a symbolic link and onto a full
  disk (a small tmpfs, as root); the command-line flags and the library calls
  the round listed.

    python benchmarks/reliability.py                 # the figures of docs/reliability.md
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
             "--query-set-size", "300", "--cache-dir", str(cache), "--no-prerender", *extra],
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
STUDY = {"algorithms": [{"acquisition": "random"}], "password": "pass-word"}


def rotating_guesses(folder, n):
    """Wrong passwords, each with a new X-Forwarded-For; held: every one after the fifth
    answered 429 (the header changed nothing)."""
    server = Served(folder / "guess.sqlite", folder / "cache")
    try:
        study = httpx.post(server.url + "/api/studies", json=STUDY).json()["id"]
        codes = [
            httpx.get(
                f"{server.url}/api/studies/{study}",
                headers={"X-Study-Password": f"guess-{k}", "X-Forwarded-For": f"203.0.113.{k}"},
            ).status_code
            for k in range(n)
        ]
    finally:
        server.stop()
    past = codes[5:]  # the first five are the limit: each a 403 for its wrong password
    return (
        f"wrong passwords, a new X-Forwarded-For each ({n}; limit 5 a minute)",
        len(past),
        sum(c == 429 for c in past),
        sum(c == 403 for c in past),
    )


def per_client_limits(folder, n_sessions, n_joins):
    """New sessions and study joins from one client: each past the 60th is a 429."""
    server = Served(folder / "limits.sqlite", folder / "cache")
    try:
        with httpx.Client(base_url=server.url, timeout=120) as http:
            sessions = [http.post("/api/sessions", json={"max_queries": 3}).status_code
                        for _ in range(n_sessions)]  # fmt: skip
            study = http.post("/api/studies", json=STUDY).json()["id"]
            joins = [http.post(f"/api/studies/{study}/participants").status_code
                     for _ in range(n_joins)]  # fmt: skip
    finally:
        server.stop()
    rows = []
    for name, codes in (("new sessions from one client", sessions),
                        ("study joins from one client", joins)):  # fmt: skip
        over = codes[60:]
        rows.append((f"{name} ({len(codes)}; limit 60 in 10 min)", len(over),
                     sum(c == 429 for c in over), sum(c < 300 for c in over)))  # fmt: skip
    return rows


def teleop_capacity(folder):
    """40 live episodes asked by five clients behind a trusted proxy (the server holds 32,
    8 a client), then a ninth from a client that holds eight."""
    server = Served(
        folder / "teleop.sqlite", folder / "cache",
        extra=["--trusted-proxy", "127.0.0.1", "--sim-queries", "60"],
    )  # fmt: skip
    codes, retry = [], []
    try:
        with httpx.Client(base_url=server.url, timeout=300) as http:
            for k in range(40):
                client = {"X-Forwarded-For": f"198.51.100.{k // 8}"}
                created = http.post("/api/sessions", json={"domain": "lunar_lander"},
                                    headers=client).json()  # fmt: skip
                auth = {**client, "Authorization": f"Bearer {created['token']}"}
                http.cookies.clear()
                response = http.post(f"/api/sessions/{created['id']}/teleop", headers=auth)
                codes.append(response.status_code)
                retry.append(response.headers.get("retry-after"))
            greedy = {"X-Forwarded-For": "198.51.100.0"}  # holds 8 already
            created = http.post("/api/sessions", json={"domain": "lunar_lander"},
                                headers=greedy).json()  # fmt: skip
            http.cookies.clear()
            auth = {**greedy, "Authorization": f"Bearer {created['token']}"}
            ninth = http.post(f"/api/sessions/{created['id']}/teleop", headers=auth)
    finally:
        server.stop()
    over = codes[32:]
    with_retry = sum(c == 503 and r is not None for c, r in zip(over, retry[32:], strict=True))
    return [
        ("live teleoperation episodes past 32 (40 asked, 5 clients; 503 with Retry-After)",
         len(over), with_retry, sum(c < 300 for c in over)),
        ("a 9th episode of one client (429 with Retry-After)", 1, int(ninth.status_code == 429
         and "retry-after" in ninth.headers), int(ninth.status_code < 300)),
    ]  # fmt: skip


def output_targets(folder):
    """--json onto what must not be replaced; held: exit 2, one line, the target intact."""
    import stat

    fifo = folder / "fifo"
    os.mkfifo(fifo)
    target = folder / "real.json"
    target.write_text("{}")
    link = folder / "link.json"
    link.symlink_to(target)
    read, write = os.pipe()
    cases = [("/dev/full", stat.S_ISCHR), (str(fifo), stat.S_ISFIFO),
             (f"/proc/self/fd/{write}", stat.S_ISFIFO)]  # fmt: skip
    held = 0
    for path, kind in cases:
        code, lines = run_cli(["simulate", "--features", SYNTHETIC, "--max-queries", "1",
                               "--samples", "8", "--json", path, "--quiet"])  # fmt: skip
        held += code == 2 and len(lines) == 1 and kind(os.stat(path).st_mode)
    os.close(read)
    os.close(write)
    code, _ = run_cli(["simulate", "--features", SYNTHETIC, "--max-queries", "1", "--samples", "8",
                       "--json", str(link), "--quiet"])  # fmt: skip
    through = (
        code == 0 and link.is_symlink() and json.loads(target.read_text()).get("queries_asked")
    )
    rows = [("--json onto a device, a FIFO, a pipe", len(cases), held, len(cases) - held),
            ("--json through a symbolic link (written to its target)", 1, int(bool(through)),
             0)]  # fmt: skip
    disk = folder / "small-disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)],
                             capture_output=True, check=False).returncode == 0  # fmt: skip
    if mounted:
        try:
            (disk / "result.json").write_text("old")
            with open(disk / "filler", "ab", buffering=0) as filler:
                for size in (1 << 16, 1 << 12, 1 << 8, 1):
                    with contextlib.suppress(OSError):
                        while True:
                            filler.write(b"\0" * size)
            code, lines = run_cli(["simulate", "--features", SYNTHETIC, "--max-queries", "1",
                                   "--samples", "8", "--json", str(disk / "result.json"),
                                   "--quiet"])  # fmt: skip
            full = code == 2 and len(lines) == 1 and "No space left" in lines[0]
            full = full and (disk / "result.json").read_text() == "old"
            rows.append(
                (
                    "--json onto a full disk (a 64 KiB tmpfs; the old file kept)",
                    1,
                    int(full),
                    int(code == 0),
                )
            )
        finally:
            subprocess.run(["umount", "-l", str(disk)], check=False)
    return rows


SYNTHETIC = str(Path(__file__).resolve().parent.parent / "examples" / "synthetic.npz")


def run_cli(argv):
    """``(exit code, stderr lines)`` of ``dempref argv`` in this process."""
    from dempref.cli import main

    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(argv)
    except BaseException:  # noqa: BLE001 - a traceback is what is being counted
        return "traceback", []
    return code, err.getvalue().strip().splitlines()


def hostile_flags(folder):
    """The round's flags: each must end with exit 2 and one line naming the flag."""
    (folder / "dir").mkdir()
    (folder / "notes.sqlite").write_text("notes, not a database")
    (folder / "a-file").write_text("x")
    big = folder / "big.jsonl"
    header = {"format": "dempref-dataset", "version": 1, "d": 2, "choice": {"name": "strict"}}
    big.write_text(json.dumps(header) + "\n" + '{"kind": "query", "options": [[1' + "0" * 400
                   + ', 0.2], [0.3, -0.1]], "answer": 0}\n')  # fmt: skip
    simulate = ["simulate", "--features", SYNTHETIC, "--quiet"]
    render = ["render", "--domain", "lds", "--random", "0", "--out", str(folder / "x.png")]
    queries = ["sample-queries", "--domain", "lds", "-n", "10", "--out", str(folder / "q.npz")]
    cases = [
        ([*simulate, "--beta", "1e308"], "--beta"),
        ([*simulate, "--true-weights", "1e308,1,1"], "--true-weights"),
        ([*simulate, "--data-out", "/dev/full"], "--data-out"),
        (["learn", "--data", str(big)], "options"),
        (["learn", "--data", str(big), "--normalized", "--demo-likelihood", "paper"],
         "--normalized"),
        ([*queries, "--work-dir", str(folder / "a-file")], "--work-dir"),
        ([*queries, "--backend", "ray", "--address", "127.0.0.1:1"], "--address"),
        ([*render, "--fps", "-1"], "--fps"),
        ([*render, "--fps", "nan"], "--fps"),
        ([*render, "--fps", "0"], "--fps"),
        (["bench", "--queries", "-1"], "--queries"),
        (["bench", "--queries", "0"], "--queries"),
        (["ask", "--db", str(folder / "dir"), "--no-open"], "--db"),
        (["ask", "--db", str(folder / "notes.sqlite"), "--no-open"], "--db"),
        (["serve", "--port", "-1"], "--port"),
        (["serve", "--port", "70000"], "--port"),
        (["serve", "--db", "/proc/nonexistent/x"], "--db"),
        (["serve", "--db", str(folder / "dir")], "--db"),
        (["serve", "--db", str(folder / "notes.sqlite")], "--db"),
        (["serve", "--db", str(folder / "s.sqlite"), "--cache-dir", str(folder / "a-file")],
         "--cache-dir"),
    ]  # fmt: skip
    held = 0
    for argv, flag in cases:
        code, lines = run_cli(argv)
        held += code == 2 and len(lines) == 1 and flag in lines[0]
    return [
        (
            "command-line flags of the round (exit 2, one line naming the flag)",
            len(cases),
            held,
            len(cases) - held,
        )
    ]


def hostile_calls():
    """The round's library calls: each must raise the InputError family naming the argument."""
    from dempref.errors import InputError
    from dempref.learner import Learner
    from dempref.queries.sets import QuerySet
    from test_api_hostile import CONSTRUCTION, SPEC

    query_set = QuerySet.from_features(np.random.default_rng(0).normal(size=(12, 4)))
    held = tried = 0
    for call, _, words in CONSTRUCTION.values():
        tried += 1
        try:
            call(query_set)
        except InputError as exc:
            held += all(word in str(exc) for word in words)
    for index in (1.5, True, 2.9, float("nan"), "3"):
        tried += 1
        learner = Learner.from_spec(SPEC, query_set, rng=0)
        try:
            learner.update(index, 0)
        except InputError as exc:
            held += "`index`" in str(exc) and learner.belief.n_answers == 0
    tried += 1
    try:
        Learner.from_spec(SPEC, query_set, rng=0).run(lambda q: None, max_queries=1)
    except InputError as exc:
        held += "`user`" in str(exc)
    return [
        (
            "library calls of the round (the InputError family naming the argument)",
            tried,
            held,
            tried - held,
        )
    ]


import numpy as np  # noqa: E402 - the calls above need it once the round runs


def main():
    global GIF
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small run")
    args = parser.parse_args()
    n = 20 if args.quick else 150
    kills, sessions = (1, 4) if args.quick else (3, 10)
    import numpy as np

    from dempref.util import media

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
            lambda p: ["simulate", "--features", str(p), "--max-queries", "1", "--samples", "4",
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
        attacks = [rotating_guesses(folder, 12 if args.quick else 30)]
        attacks += per_client_limits(folder, 65 if args.quick else 100, 62 if args.quick else 70)
        if not args.quick:
            attacks += teleop_capacity(folder)
        attacks += output_targets(folder)
        attacks += hostile_flags(folder)
        attacks += hostile_calls()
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
    print()
    print("| attack | tried | held | got through |")
    print("|---|---|---|---|")
    for name, tried, held, through in attacks:
        print(f"| {name} | {tried} | {held} | {through} |")
    broken = sum(r[4] for r in rows) + killed[2] + workers[2] + workers[3]
    broken += sum(tried - held for _, tried, held, _ in attacks)
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
