"""Terminal mode, driven through a pseudo-terminal: answers typed at the prompt."""

import os
import re
import select
import sqlite3
import subprocess
import sys
import time

import pytest

pytest.importorskip("fastapi")


class Terminal:
    def __init__(self, argv, env):
        self.master, slave = os.openpty()
        self.process = subprocess.Popen(
            argv, stdin=slave, stdout=slave, stderr=slave, env=env, close_fds=True
        )
        os.close(slave)
        self.output = ""

    def expect(self, pattern, timeout=60):
        deadline = time.monotonic() + timeout
        while not re.search(pattern, self.output):
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"{pattern!r} not seen in:\n{self.output}")
            ready, _, _ = select.select([self.master], [], [], left)
            if ready:
                try:
                    chunk = os.read(self.master, 4096).decode(errors="replace")
                except OSError:  # the child closed the terminal
                    chunk = ""
                if not chunk and self.process.poll() is not None:
                    raise AssertionError(f"exited before {pattern!r}:\n{self.output}")
                self.output += chunk
        return self.output

    def type(self, text):
        os.write(self.master, text.encode())

    def close(self):
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait(10)
        os.close(self.master)


def test_ask_in_a_pseudo_terminal(tmp_path, cache_dir, n_queries):
    db = tmp_path / "ask.sqlite"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    argv = [sys.executable, "-m", "dempref", "ask", "--domain", "driver", "--db", str(db),
            "--query-set-size", str(n_queries), "--cache-dir", str(cache_dir), "--max-queries", "3",
            "--out", str(tmp_path / "media"), "--no-open"]  # fmt: skip
    terminal = Terminal(argv, env)
    try:
        terminal.expect(r"Which do you prefer\? \[1 = A, 2 = B, 0 = About Equal")
        session_id = re.search(r"session ([0-9a-f]{16})", terminal.output).group(1)
        files = sorted(p.name for p in (tmp_path / "media").iterdir())
        assert files == [f"{session_id}-q1-A.gif", f"{session_id}-q1-B.gif"]
        assert (tmp_path / "media" / files[0]).read_bytes().startswith(b"GIF8")
        terminal.type("1\n")
        terminal.expect(r"Question 2:")
        terminal.expect(r"Which do you prefer\?.*\n?.*$")
        terminal.type("7\n")  # not an answer: asked again
        terminal.expect(r"please type")
        terminal.type("0\n")
        terminal.expect(r"Question 3:")
        terminal.type("2\n")
        terminal.expect(r"You answered the most questions this session asks \(3 answers\)\.")
        terminal.expect(r"The robot is [a-z ]+ of what you want")
        terminal.expect(
            r"closeness to the other car: (keeps further from|comes closer to) the other"
        )
        terminal.expect(r"To teach it more: dempref ask --session [0-9a-f]+ --more 5")
        assert terminal.process.wait(30) == 0
        assert "Done (" not in terminal.output
    finally:
        terminal.close()
    with sqlite3.connect(db) as connection:
        rows = connection.execute(
            "SELECT payload FROM events WHERE session_id = ? ORDER BY seq", (session_id,)
        ).fetchall()
    assert [eval_answer(r[0]) for r in rows] == [0, 2, 1]

    # Resuming a finished session prints the result at once.
    resumed = Terminal(argv + ["--session", session_id], env)
    try:
        resumed.expect(r"You answered the most questions this session asks \(3 answers\)")
        assert resumed.process.wait(30) == 0
    finally:
        resumed.close()

    # Asking more of it: one more question, then the result again.
    more = Terminal(argv + ["--session", session_id, "--more", "1"], env)
    try:
        more.expect(r"Question 4:")
        more.type("1\n")
        more.expect(r"You answered the extra questions you asked for \(4 answers in all\)\.")
        assert more.process.wait(30) == 0
    finally:
        more.close()


def eval_answer(payload):
    import json

    return json.loads(payload)["answer"]
