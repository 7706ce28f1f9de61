"""Time from an answer to the next question with both options playable, per robot, in Chromium.

Starts ``dempref serve`` on 127.0.0.1 itself (a free port, a temporary
database; query sets from ``--cache-dir``, built first with ``--prepare`` so
that first use is not measured), then drives Debian's Chromium with Playwright
as one person would: for each robot, start a session, skip the demonstration,
and answer ``--questions`` questions. The person watches both options play
once, thinks ``--think`` seconds, and answers as someone with fixed reward
weights would (the better option, or About Equal when they are close). The time
measured is the page's own clock from the key press to the moment both
animations of the next question are loaded and drawn (``window.demprefPlayable``).

The same run is repeated with ``--no-prerender`` (no rendering ahead, no
speculative next questions: every answer is computed and rendered when it
comes), the reference; the ratio of the medians is printed.

Each session is run with each reward of ``--rewards`` (linear and the GP
reward by default). After its timed answers the person answers one more
question, the last: the time from that key press to the result page's robot
choice playable is its *first paint* (the best trajectory of the set), and to
the optimized trajectory replacing it.

``--busy`` runs everything again while a CPU burner spins on each core
(processes this script starts and stops).

    python benchmarks/playable.py                      # every robot and reward, both servers
    python benchmarks/playable.py --robots fetch --questions 30 --no-reference
    python benchmarks/playable.py --rewards gp --robots driver --busy
    python benchmarks/playable.py --first-use          # also: each robot's first-use wait

``--first-use`` times building each robot's query set in a fresh cache (the
first visitor's wait, at the server's default sizes); ``benchmarks/first_use.py``
times the first question playable.
"""

import argparse
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx2 as httpx
import numpy as np

from dempref.util.files import cache_dir as default_cache_dir

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
]
ROBOTS = ("driver", "lds", "lunar_lander", "tosser", "fetch")
KEYS = {0: "1", 1: "2", "about_equal": "0"}


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def load():
    return Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"


class Server:
    def __init__(self, db, cache_dir, extra, log):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        command = [sys.executable, "-m", "dempref", "serve", "--port", str(self.port), "--db",
                   str(db), "--cache-dir", str(cache_dir), *extra]  # fmt: skip
        env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
        self.log = log
        with open(log, "w") as out:
            self.process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=out, env=env)

    def wait(self, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise SystemExit(f"the server exited:\n{Path(self.log).read_text()}")
            try:
                httpx.get(self.url + "/api/domains", timeout=2)
                return self
            except httpx.HTTPError:
                time.sleep(0.5)
        raise SystemExit("the server did not start in time")

    def stop(self):
        self.process.terminate()
        try:
            self.process.wait(20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(20)


def person(query, weights):
    """The answer of someone with reward weights ``weights`` (About Equal when close)."""
    features = np.array([list(o["features"].values()) for o in query["options"]])
    gap = float(weights @ (features[0] - features[1]))
    scale = float(np.abs(weights @ features.T).mean()) + 1e-9
    if "about_equal" in query["answers"] and abs(gap) < 0.05 * scale:
        return "about_equal"
    return 0 if gap > 0 else 1


def session(page, url, robot, reward, n_questions, think, seed):
    """Answer ``n_questions`` questions of a new session, then the last one; the latencies
    in seconds, and the result page's first paint and optimized choice (None if none)."""
    page.goto(url + "/")
    page.wait_for_selector("[data-testid=start]")
    page.select_option("select[name=domain]", robot)
    page.select_option("select[name=reward]", reward)
    page.fill("input[name=max_queries]", str(n_questions + 1))
    page.fill("input[name=cost]", "0")  # no stopping: every question is measured
    page.click("[data-testid=start]")
    page.wait_for_selector("[data-testid=to-questions]", timeout=600_000)
    session_id = page.evaluate("location.hash.split('/')[2]")
    page.click("[data-testid=to-questions]")
    rng = np.random.default_rng(seed)
    weights, latencies = None, []
    for number in range(1, n_questions + 1):
        page.wait_for_function(
            f"window.demprefPlayable && window.demprefPlayable.number === {number}",
            timeout=600_000,
        )
        query = page.request.get(f"{url}/api/sessions/{session_id}/query").json()
        if weights is None:
            weights = rng.normal(size=len(query["options"][0]["features"]))
            weights /= np.linalg.norm(weights)
        # Watch both options once (they play from the moment they are playable), then think.
        played = page.evaluate("(performance.now() - window.demprefPlayable.at) / 1000")
        duration = page.evaluate(
            "Math.max(...Array.from(document.querySelectorAll('.option-canvas')).map(c =>"
            " Number(c.dataset.duration || 0)))"
        )
        time.sleep(max(0.0, duration - played) + think)
        answer = person(query, weights)
        start = page.evaluate("performance.now()")
        page.keyboard.press(KEYS[answer])
        page.wait_for_function(
            f"(window.demprefPlayable && window.demprefPlayable.number === {number + 1})",
            timeout=600_000,
        )
        latencies.append((page.evaluate("window.demprefPlayable.at") - start) / 1000)
    # The last question: its answer ends the session, and the result page opens.
    query = page.request.get(f"{url}/api/sessions/{session_id}/query").json()
    start = page.evaluate("performance.now()")
    page.keyboard.press(KEYS[person(query, weights)])
    page.wait_for_function(
        "window.demprefPlayable && window.demprefPlayable.kind === 'result'", timeout=600_000
    )
    first_paint = (page.evaluate("window.demprefPlayable.at") - start) / 1000
    optimized = None
    if page.locator("[data-testid=optimizing]:not([hidden])").count():
        page.wait_for_function(
            "window.demprefPlayable.optimized ||"
            " document.querySelector('[data-testid=optimizing]').hidden",
            timeout=600_000,
        )
        optimized = (page.evaluate("performance.now()") - start) / 1000
    return latencies, first_paint, optimized


def run(args, cache_dir, extra, label):
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        server = Server(
            Path(tmp) / "bench.sqlite",
            cache_dir,
            ["--prepare", ",".join(args.robots), *extra],
            Path(tmp) / "server.log",
        ).wait(args.timeout)
        rows = {}
        try:
            with sync_playwright() as playwright:
                browser = playwright.chromium.launch(executable_path=CHROMIUM, args=ARGS)
                for k, (robot, reward) in enumerate(cases(args)):
                    # The benchmark's own waits evaluate strings, which the app's policy forbids.
                    page = browser.new_page(
                        bypass_csp=True, viewport={"width": 1280, "height": 900}
                    )
                    before = load()
                    latencies, first_paint, optimized = session(
                        page, server.url, robot, reward, args.questions, args.think, k
                    )
                    name = f"{robot}/{reward}"
                    rows[name] = {
                        "latencies": latencies,
                        "result_first_paint": first_paint,
                        "result_optimized": optimized,
                        "load": (before, load()),
                    }
                    page.close()
                    print_row(label, name, rows[name], flush=True)
                browser.close()
        finally:
            server.stop()
    return rows


def cases(args):
    return [(robot, reward) for robot in args.robots for reward in args.rewards]


def print_row(label, name, row, flush=False):
    seconds = np.asarray(row["latencies"])
    p50, p95 = np.percentile(seconds, [50, 95])
    optimized = row.get("result_optimized")
    result = (
        f"   result {row['result_first_paint']:5.2f} s"
        + (f" (optimized {optimized:5.2f} s)" if optimized is not None else "")
        if "result_first_paint" in row
        else ""
    )
    print(
        f"{label:<12} {name:<20} {len(seconds):>3}   p50 {p50:6.3f} s   p95 {p95:6.3f} s   "
        f"max {seconds.max():6.3f} s{result}   load {row['load'][0]} -> {row['load'][1]}",
        flush=flush,
    )


def first_use(args):
    """Seconds to build each robot's query set in a fresh cache, at the server's defaults."""
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for robot in args.robots:
            command = [sys.executable, "-c", (
                "import sys, time; from dempref.app.sessions import SessionManager;"
                "from dempref.app.store import Store; from dempref.cli.serve import _prepare;"
                f"m = SessionManager(Store(':memory:'), cache_dir={str(Path(tmp))!r});"
                f"t = time.perf_counter(); _prepare(m, {robot!r});"
                "print(time.perf_counter() - t); m.close()"
            )]  # fmt: skip
            before = load()
            done = subprocess.run(command, capture_output=True, text=True, check=True)
            times[robot] = {"seconds": float(done.stdout.split()[-1]), "load": (before, load())}
            ready = re.findall(r"ready \(([\d.]+) s\)", done.stderr)
            print(
                f"first use    {robot:<13} {times[robot]['seconds']:7.1f} s   "
                f"(server's own figure {ready[-1] if ready else '?'} s)   "
                f"load {before} -> {load()}",
                flush=True,
            )
    return times


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", default=",".join(ROBOTS), help="comma-separated robots")
    parser.add_argument("--rewards", default="linear,gp", help="comma-separated rewards")
    parser.add_argument("--busy", action="store_true", help="again with a CPU burner per core")
    parser.add_argument("--questions", type=int, default=15, help="answers timed per robot")
    parser.add_argument("--think", type=float, default=1.0, help="seconds after watching")
    parser.add_argument("--cache-dir", default=None, help="query sets (default dempref's cache)")
    parser.add_argument("--queries", type=int, default=None, help="serve's --query-set-size")
    parser.add_argument("--sim-queries", type=int, default=None, help="serve's --sim-queries")
    parser.add_argument("--no-reference", action="store_true", help="skip --no-prerender")
    parser.add_argument("--first-use", action="store_true", help="also time first use")
    parser.add_argument("--timeout", type=float, default=1800, help="server start-up, s")
    parser.add_argument("--json", default=None, help="write the figures here")
    args = parser.parse_args()
    args.robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    args.rewards = [r.strip() for r in args.rewards.split(",") if r.strip()]
    if not os.path.exists(CHROMIUM):
        raise SystemExit(f"{CHROMIUM} is missing (apt-get install chromium)")
    cache_dir = args.cache_dir or str(default_cache_dir())
    print(f"{os.cpu_count()} CPUs, load average {load()} at the start", flush=True)
    sizes = [
        *(["--query-set-size", str(args.queries)] if args.queries else []),
        *(["--sim-queries", str(args.sim_queries)] if args.sim_queries else []),
    ]
    figures = {}
    if args.first_use:
        figures["first_use"] = first_use(args)
    figures["playable"] = run(args, cache_dir, sizes, "ahead")
    if not args.no_reference:
        figures["reference"] = run(args, cache_dir, [*sizes, "--no-prerender"], "on demand")
    if args.busy:
        burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
                   for _ in range(os.cpu_count() or 2)]  # fmt: skip
        try:
            time.sleep(2)
            figures["busy"] = run(args, cache_dir, sizes, "ahead, busy")
        finally:
            for burner in burners:
                burner.kill()
                burner.wait()
    print(f"\nanswer -> next question playable ({args.questions} answers per robot, "
          f"think {args.think} s after watching)")  # fmt: skip
    for robot, reward in cases(args):
        name = f"{robot}/{reward}"
        print_row("ahead", name, figures["playable"][name])
        if "reference" in figures:
            print_row("on demand", name, figures["reference"][name])
            ratio = np.median(figures["reference"][name]["latencies"]) / np.median(
                figures["playable"][name]["latencies"]
            )
            print(f"{'':<12} {name:<20} median on demand / ahead: {ratio:.1f}x")
        if "busy" in figures:
            print_row("ahead, busy", name, figures["busy"][name])
    print(f"load average {load()} at the end")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
