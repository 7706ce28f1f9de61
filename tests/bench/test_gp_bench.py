"""``dempref bench --reward gp`` runs and prints its figures (speed is not checked here)."""

import json
import subprocess
import sys


def test_gp_bench_runs_next_to_its_references(tmp_path):
    out = tmp_path / "bench.json"
    done = subprocess.run(
        [sys.executable, "-m", "dempref", "bench", "--reward", "gp", "--queries", "2000",
         "--json", str(out)],
        capture_output=True,
        text=True,
        check=True,
    )  # fmt: skip
    assert "select information weak, GP reward" in done.stdout
    rows = json.loads(out.read_text())
    selections = [r for r in rows if r["operation"].startswith("select")]
    assert len(selections) == 2 and all(r["same_choice"] for r in selections)
    assert all(r["n_queries"] == 2000 for r in selections)
    update = rows[-1]
    assert update["operation"].startswith("belief update, GP") and update["reference_seconds"] > 0
