"""First use, as a newcomer meets it: seconds from choosing a robot to its first question
playable, on a fresh cache, per robot; and how soon ``dempref serve`` answers.

For each robot: a new ``dempref serve`` on 127.0.0.1 with an empty cache and a
new database (a fresh machine, every query set built from nothing), timed from
its start to the first TCP connection and to the first answer of ``GET
/api/domains``. Then Debian's Chromium (Playwright) opens the start page,
chooses the robot, clicks Start and, on the demonstration page, goes straight
to the questions (no demonstration); the time is the page's own clock from the
click on Start to both animations of the first question loaded and drawn
(``window.demprefPlayable``), with the moment the demonstration page showed.

``--busy`` also runs the same measurements while a CPU burner spins on each
core (processes started and stopped by this script), the first-use case of a
shared machine.

    python benchmarks/first_use.py                       # every robot, idle
    python benchmarks/first_use.py --busy                # then again with both cores busy
    python benchmarks/first_use.py --robots fetch --repeat 3
"""

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx2 as httpx
import numpy as np

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
]
ROBOTS = ("driver", "lds", "lunar_lander", "tosser", "fetch")
BURNER = "while True: pass"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def load():
    return Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"


def start_server(tmp, extra):
    """A fresh server; ``(process, url, seconds to connect, seconds to first answer)``."""
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    db, cache = Path(tmp) / "first.sqlite", Path(tmp) / "cache"
    command = [sys.executable, "-m", "dempref", "serve", "--port", str(port),
               "--db", str(db), "--cache-dir", str(cache), *extra]  # fmt: skip
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    log = open(Path(tmp) / "server.log", "w")  # noqa: SIM115 - closed with the process
    started = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=log, env=env)
    process.log = log
    while True:
        if process.poll() is not None:
            raise SystemExit(f"the server exited:\n{(Path(tmp) / 'server.log').read_text()}")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            break
        except OSError:
            time.sleep(0.01)
    connected = time.perf_counter() - started
    httpx.get(url + "/api/domains", timeout=120).raise_for_status()
    return process, url, connected, time.perf_counter() - started


def stop(process):
    process.terminate()
    try:
        process.wait(20)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(20)
    process.log.close()


def first_question(browser, url, robot):
    """Seconds from the click on Start to the demonstration page, and to the first question
    playable (the page's clock)."""
    page = browser.new_page(bypass_csp=True, viewport={"width": 1280, "height": 900})
    marks = {}  # the last response of each kind, seconds after the click on Start

    def seen(response):
        if "startedAt" not in marks:
            return
        path = response.url.split("127.0.0.1", 1)[-1].split(":", 1)[-1].partition("/")[2]
        kind = (
            "set ready" if path.startswith("api/preparations")
            else "session created" if path == "api/sessions"
            else "question chosen" if path.endswith("/query")
            else "options rendered" if "/media/t" in path
            else None
        )  # fmt: skip
        if kind is not None:
            marks[kind] = time.perf_counter() - marks["startedAt"]

    page.on("response", seen)
    try:
        page.goto(url + "/")
        page.wait_for_selector("[data-testid=start]")
        page.select_option("select[name=domain]", robot)
        page.evaluate(
            "document.querySelector('[data-testid=start]').addEventListener('click',"
            " () => { window.startedAt = performance.now(); }, { capture: true })"
        )
        marks["startedAt"] = time.perf_counter()
        page.click("[data-testid=start]")
        page.wait_for_selector("[data-testid=to-questions]", timeout=600_000)
        demo = page.evaluate("(performance.now() - window.startedAt) / 1000")
        page.click("[data-testid=to-questions]")
        page.wait_for_function(
            "window.demprefPlayable && window.demprefPlayable.number === 1", timeout=600_000
        )
        playable = page.evaluate("(window.demprefPlayable.at - window.startedAt) / 1000")
        del marks["startedAt"]
        return demo, playable, marks
    finally:
        page.close()


def measure(args, label):
    from playwright.sync_api import sync_playwright

    rows = []
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            for robot in args.robots:
                for _ in range(args.repeat):
                    with tempfile.TemporaryDirectory() as tmp:
                        before = load()
                        process, url, connected, answered = start_server(tmp, args.serve)
                        try:
                            demo, playable, marks = first_question(browser, url, robot)
                        finally:
                            stop(process)
                    row = {
                        "robot": robot,
                        "connect": connected,
                        "first_answer": answered,
                        "demo_page": demo,
                        "playable": playable,
                        "marks": marks,
                        "load": (before, load()),
                    }
                    rows.append(row)
                    print(
                        f"{label:<5} {robot:<13} serve connects {connected:5.2f} s, answers "
                        f"{answered:5.2f} s; Start -> demonstration page {demo:5.2f} s, -> first "
                        f"question playable {playable:6.2f} s   load {row['load'][0]} -> "
                        f"{row['load'][1]}\n{'':<19}"
                        + ", ".join(
                            f"{k} {v:.2f} s" for k, v in sorted(marks.items(), key=lambda x: x[1])
                        ),
                        flush=True,
                    )
        finally:
            browser.close()
    return rows


def summary(label, rows, robots):
    print(f"\n{label}: seconds to the first playable question on a fresh cache (median, max)")
    for robot in robots:
        seconds = np.array([r["playable"] for r in rows if r["robot"] == robot])
        print(f"  {robot:<13} {np.median(seconds):6.2f} s  (max {seconds.max():6.2f} s)")
    answers = np.array([r["first_answer"] for r in rows])
    connects = np.array([r["connect"] for r in rows])
    print(
        f"  dempref serve: connects after {np.median(connects):.2f} s (max {connects.max():.2f}), "
        f"first answer after {np.median(answers):.2f} s (max {answers.max():.2f})"
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", default=",".join(ROBOTS), help="comma-separated robots")
    parser.add_argument("--repeat", type=int, default=1, help="fresh runs per robot")
    parser.add_argument("--busy", action="store_true", help="also with a CPU burner per core")
    parser.add_argument("--only-busy", action="store_true", help="only with the burners")
    parser.add_argument("--serve", default="", help="more `dempref serve` options, one string")
    parser.add_argument("--json", default=None, help="write the figures here")
    args = parser.parse_args()
    args.robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    args.serve = args.serve.split()
    if not os.path.exists(CHROMIUM):
        raise SystemExit(f"{CHROMIUM} is missing (apt-get install chromium)")
    print(f"{os.cpu_count()} CPUs, load average {load()} at the start", flush=True)
    figures = {}
    if not args.only_busy:
        figures["as is"] = measure(args, "as is")
    if args.busy or args.only_busy:
        burners = [
            subprocess.Popen([sys.executable, "-c", BURNER]) for _ in range(os.cpu_count() or 2)
        ]
        try:
            time.sleep(2)  # let the load show
            figures["busy"] = measure(args, "busy")
        finally:
            for burner in burners:
                burner.kill()
                burner.wait()
    for label, rows in figures.items():
        summary(
            f"{label} ({'a burner per core' if label == 'busy' else 'no burner'})",
            rows,
            args.robots,
        )
    print(f"load average {load()} at the end")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
