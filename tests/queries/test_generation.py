"""Query-set generation: determinism across jobs and backends, resuming, the cache, the CLI."""

import json
import multiprocessing
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dempref.cli import main
from dempref.domains import make
from dempref.errors import DependencyNotInstalled, InputError
from dempref.queries import generation
from dempref.queries.generation import (
    cache_path,
    cached_query_set,
    chunk_path,
    generate_query_set,
    iter_generation,
)
from dempref.queries.sets import QuerySet
from dempref.util.files import cache_dir

N, CHUNK = 2_500, 1_000  # three chunks, the last one short
REAL_GENERATE_CHUNK = generation.generate_chunk


def assert_same_set(a, b):
    np.testing.assert_array_equal(a.features, b.features, strict=True)
    np.testing.assert_array_equal(a.params, b.params, strict=True)
    assert a.names == b.names and a.metadata == b.metadata


@pytest.fixture(scope="module")
def reference():
    """The uninterrupted, single-process run everything else must reproduce exactly."""
    return {
        domain: generate_query_set(domain, N, seed=7, jobs=1, chunk_size=CHUNK)
        for domain in ("lds", "driver")
    }


class CountingChunks:
    """Stands in for `generate_chunk` in this process (jobs=1), counting and optionally failing."""

    def __init__(self, monkeypatch, fail_after=None):
        self.calls = []
        self.fail_after = fail_after
        real = REAL_GENERATE_CHUNK

        def counted(domain, seed, index, count, **kwargs):
            if self.fail_after is not None and len(self.calls) >= self.fail_after:
                raise KeyboardInterrupt  # as if the user pressed Ctrl-C
            self.calls.append(index)
            return real(domain, seed, index, count, **kwargs)

        monkeypatch.setattr(generation, "generate_chunk", counted)


# ----- determinism -----------------------------------------------------------------------------
@pytest.mark.parametrize("domain", ["lds", "driver"])
def test_same_seed_gives_identical_arrays_whatever_the_number_of_jobs(domain, reference):
    two_jobs = generate_query_set(domain, N, seed=7, jobs=2, chunk_size=CHUNK)
    assert_same_set(two_jobs, reference[domain])


def test_many_more_chunks_than_workers_arrive_complete_and_in_place():
    # 25 chunks for 2 workers: the queue of chunks is refilled as chunks finish.
    one = generate_query_set("lds", N, seed=5, jobs=1, chunk_size=100)
    two = generate_query_set("lds", N, seed=5, jobs=2, chunk_size=100)
    assert_same_set(two, one)
    first = np.random.default_rng(np.random.SeedSequence(5, spawn_key=(24,)))
    np.testing.assert_array_equal(
        two.params[2400:].reshape(-1, 15), make("lds").sample_params(200, rng=first)
    )


def test_different_seeds_give_different_sets(reference):
    other = generate_query_set("lds", N, seed=8, jobs=1, chunk_size=CHUNK)
    assert not np.any(np.all(other.params == reference["lds"].params, axis=-1))


def test_chunk_c_uses_child_c_of_the_seed_sequence(reference):
    domain = make("lds")
    children = np.random.SeedSequence(7).spawn(3)
    expected = domain.sample_params(2 * 500, rng=np.random.default_rng(children[2]))
    np.testing.assert_array_equal(reference["lds"].params[2000:].reshape(-1, 15), expected)
    # so a smaller set of the same seed is a prefix of a larger one
    small = generate_query_set("lds", 1_500, seed=7, jobs=1, chunk_size=CHUNK)
    np.testing.assert_array_equal(small.features, reference["lds"].features[:1_500])


@pytest.mark.parametrize("domain", ["lds", "driver"])
def test_set_has_documented_shapes_metadata_and_features(domain, reference):
    query_set, model = reference[domain], make(domain)
    assert query_set.features.shape == (N, 2, model.d)
    assert query_set.params.shape == (N, 2, model.n_params)
    assert query_set.names == model.feature_names
    assert query_set.metadata == {
        "format": generation.FORMAT_VERSION,
        "domain": domain,
        "n": str(N),
        "seed": "7",
        "chunk_size": str(CHUNK),
        "version": generation.dempref_version(),
    }
    low, high = model.bounds
    assert np.all((query_set.params >= low) & (query_set.params <= high))
    # Features of all 5,000 trajectories in one batch, not in chunks: equal up
    # to the last bits (SIMD kernels may round a block's tail differently).
    recomputed = model.batch_features(query_set.params.reshape(-1, model.n_params))
    np.testing.assert_allclose(query_set.trajectory_features, recomputed, rtol=1e-12, atol=1e-12)


def test_saved_file_has_the_documented_keys(reference, tmp_path):
    path = generation.save_query_set(reference["driver"], tmp_path / "sub" / "driver.npz")
    with np.load(path) as archive:
        assert set(archive.files) == {
            "queries",
            "params",
            "names",
            *(f"meta_{k}" for k in ["format", "domain", "n", "seed", "chunk_size", "version"]),
        }
        assert archive["queries"].shape == (N, 2, 4) and archive["params"].shape == (N, 2, 10)
        assert str(archive["meta_domain"]) == "driver" and str(archive["meta_seed"]) == "7"
    assert_same_set(QuerySet.load(path), reference["driver"])
    assert [p.name for p in path.parent.iterdir()] == ["driver.npz"]  # no temporary left


def test_progress_reports_every_chunk_in_queries():
    calls = []
    record = lambda done, total: calls.append((done, total))  # noqa: E731
    generate_query_set("lds", N, seed=7, jobs=1, chunk_size=CHUNK, on_chunk=record)
    assert calls == [(1000, N), (2000, N), (2500, N)]


@pytest.mark.parametrize("domain", ["lds", "driver", "lunar_lander", "tosser", "fetch"])
def test_progress_within_a_chunk_leaves_the_set_unchanged(domain, monkeypatch):
    """``on_progress`` reports every PROGRESS_BATCH queries inside a chunk; simulating in
    those batches gives the same features, bit for bit."""
    if domain in ("lunar_lander", "tosser", "fetch"):
        pytest.importorskip("mujoco" if domain != "lunar_lander" else "Box2D")
    monkeypatch.setattr(generation, "PROGRESS_BATCH", 10)  # small batches, few rollouts
    monkeypatch.setattr(generation, "FAST_PROGRESS_BATCH", 10)
    n = generation.PROGRESS_BATCH + 5
    calls = []
    with_progress = generate_query_set(
        domain, n, seed=4, jobs=1, on_progress=lambda done, total: calls.append((done, total))
    )
    assert calls == [(generation.PROGRESS_BATCH, n), (n, n)]
    plain = generate_query_set(domain, n, seed=4, jobs=1)
    np.testing.assert_array_equal(with_progress.features, plain.features)
    np.testing.assert_array_equal(with_progress.params, plain.params)


# ----- resuming --------------------------------------------------------------------------------
def test_interrupted_run_resumes_without_redoing_finished_chunks(monkeypatch, tmp_path, reference):
    work = tmp_path / "parts"
    first = CountingChunks(monkeypatch, fail_after=1)
    with pytest.raises(KeyboardInterrupt):
        generate_query_set("lds", N, seed=7, jobs=1, chunk_size=CHUNK, work_dir=work)
    assert first.calls == [0]
    assert sorted(p.name for p in work.iterdir()) == ["chunk-00000.npz"]
    finished = chunk_path(work, 0).stat()

    second = CountingChunks(monkeypatch)
    events = list(iter_generation("lds", N, seed=7, jobs=1, chunk_size=CHUNK, work_dir=work))
    assert second.calls == [1, 2]  # chunk 0 was read back, not recomputed
    assert [(e.index, e.resumed) for e in events[:-1]] == [(0, True), (1, False), (2, False)]
    assert chunk_path(work, 0).stat().st_mtime_ns == finished.st_mtime_ns
    assert_same_set(events[-1], reference["lds"])


def test_interrupting_a_process_pool_keeps_finished_chunks_and_stops_workers(tmp_path, reference):
    work = tmp_path / "parts"
    before = set(multiprocessing.active_children())

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_query_set(
            "driver", N, seed=7, jobs=2, chunk_size=CHUNK, work_dir=work, on_chunk=stop
        )
    deadline = time.monotonic() + 30  # generous: other jobs may load the machine
    while (left := set(multiprocessing.active_children()) - before) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not left, [(p.pid, p.exitcode) for p in left]
    written = sorted(work.glob("chunk-*.npz"))
    assert 1 <= len(written) <= 3
    resumed = generate_query_set("driver", N, seed=7, jobs=2, chunk_size=CHUNK, work_dir=work)
    assert_same_set(resumed, reference["driver"])


def test_chunks_of_another_run_or_unreadable_ones_are_recomputed(monkeypatch, tmp_path, reference):
    work = tmp_path / "parts"
    generate_query_set("lds", N, seed=99, jobs=1, chunk_size=CHUNK, work_dir=work)  # other seed
    chunk_path(work, 1).write_bytes(b"not an npz archive")
    counter = CountingChunks(monkeypatch)
    again = generate_query_set("lds", N, seed=7, jobs=1, chunk_size=CHUNK, work_dir=work)
    assert counter.calls == [0, 1, 2]
    assert_same_set(again, reference["lds"])
    counter.calls.clear()
    generate_query_set("lds", N, seed=7, jobs=1, chunk_size=CHUNK, work_dir=work)
    assert counter.calls == []  # now every chunk is this run's


def test_remove_work_dir_keeps_other_files_and_files_being_written(tmp_path):
    work = tmp_path / "parts"
    generate_query_set("lds", N, seed=7, jobs=1, chunk_size=CHUNK, work_dir=work)
    (work / "notes.txt").write_text("mine")
    (work / ".chunk-00001.npz.999999999-0badf00d.tmp").write_bytes(b"left by a killed run")
    writing = work / f".chunk-00002.npz.{os.getpid()}-0123abcd.tmp"  # a live run writes it
    writing.write_bytes(b"half")
    generation.remove_work_dir(work)
    assert sorted(p.name for p in work.iterdir()) == [writing.name, "notes.txt"]
    (work / "notes.txt").unlink()
    writing.unlink()
    generation.remove_work_dir(work)
    assert not work.exists()


# ----- cache -----------------------------------------------------------------------------------
def test_cache_generates_once_then_reuses(monkeypatch, tmp_path):
    counter = CountingChunks(monkeypatch)
    first = cached_query_set("driver", N, seed=3, jobs=1, cache_dir=tmp_path)
    path = tmp_path / "query-sets" / f"driver-n{N}-seed3.npz"
    assert counter.calls == [0] and path.is_file()
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]  # parts removed
    counter.fail_after = 0  # any computation now fails
    second = cached_query_set("driver", N, seed=3, jobs=1, cache_dir=tmp_path)
    assert_same_set(second, first)
    assert first.metadata["chunk_size"] == str(generation.DEFAULT_CHUNK_SIZE)


@pytest.mark.parametrize(
    "tamper",
    [
        lambda path, qs: path.write_bytes(b"garbage"),
        lambda path, qs: QuerySet.from_queries(
            qs.features, params=qs.params, names=qs.names, metadata={**qs.metadata, "version": "0"}
        ).save(path),
        lambda path, qs: QuerySet.from_queries(
            qs.features[:-1], params=qs.params[:-1], names=qs.names, metadata=qs.metadata
        ).save(path),
        lambda path, qs: QuerySet.from_queries(qs.features, metadata=qs.metadata).save(path),
    ],
    ids=["unreadable", "other-version", "wrong-shape", "no-params"],
)
def test_stale_cache_is_regenerated(monkeypatch, tmp_path, tamper):
    good = cached_query_set("lds", N, seed=3, jobs=1, cache_dir=tmp_path)
    path = cache_path("lds", N, seed=3, cache_dir=tmp_path)
    tamper(path, good)
    counter = CountingChunks(monkeypatch)
    again = cached_query_set("lds", N, seed=3, jobs=1, cache_dir=tmp_path)
    assert counter.calls == [0]
    assert_same_set(again, good)
    assert_same_set(QuerySet.load(path), good)  # the file was rewritten


def count_rollouts(monkeypatch, domain_class):
    """Trajectories simulated through ``domain_class.batch_features`` (a list of counts)."""
    counts = []
    real = domain_class.batch_features

    def counted(self, params):
        counts.append(len(params))
        return real(self, params)

    monkeypatch.setattr(domain_class, "batch_features", counted)
    return counts


def test_a_larger_set_simulates_only_what_a_smaller_cached_one_lacks(monkeypatch, tmp_path):
    from dempref.domains.lds import LDS

    small = cached_query_set("lds", 150, seed=2, jobs=1, cache_dir=tmp_path / "a")
    counts = count_rollouts(monkeypatch, LDS)
    large = cached_query_set("lds", 400, seed=2, jobs=1, cache_dir=tmp_path / "a")
    assert sum(counts) == 2 * (400 - 150)  # two trajectories per query beyond the 150
    counts.clear()
    scratch = cached_query_set("lds", 400, seed=2, jobs=1, cache_dir=tmp_path / "b")
    assert sum(counts) == 2 * 400
    assert_same_set(large, scratch)
    np.testing.assert_array_equal(small.features, large.features[:150], strict=True)


def test_whole_chunks_of_a_smaller_cached_set_are_taken_as_they_are(monkeypatch, tmp_path):
    size = generation.DEFAULT_CHUNK_SIZE
    cached_query_set("lds", size, seed=2, jobs=1, cache_dir=tmp_path / "a")
    counter = CountingChunks(monkeypatch)
    large = cached_query_set("lds", 2 * size + 10, seed=2, jobs=1, cache_dir=tmp_path / "a")
    assert counter.calls == [1, 2]  # chunk 0 came from the cached set
    scratch = cached_query_set("lds", 2 * size + 10, seed=2, jobs=1, cache_dir=tmp_path / "b")
    assert_same_set(large, scratch)


def test_a_smaller_set_is_cut_from_a_larger_cached_one_without_simulating(monkeypatch, tmp_path):
    cached_query_set("driver", 500, seed=5, jobs=1, cache_dir=tmp_path / "a")
    counter = CountingChunks(monkeypatch, fail_after=0)  # any simulation fails the test
    cut = cached_query_set("driver", 120, seed=5, jobs=1, cache_dir=tmp_path / "a")
    assert (
        cut.metadata["n"] == "120"
        and cache_path("driver", 120, seed=5, cache_dir=tmp_path / "a").is_file()
    )
    monkeypatch.undo()
    scratch = generate_query_set("driver", 120, seed=5, jobs=1)
    assert_same_set(cut, scratch)
    assert counter.calls == []


# Run in two processes at once by the tests below: build one uncached set, counting the
# trajectories this process simulated; `slow` seconds of sleep per batch of rollouts.
_BUILDER = """
import json, sys, time
from pathlib import Path
import numpy as np
from dempref.queries import generation
from dempref.domains import domain_class
domain, n, cache, barrier = sys.argv[1], int(sys.argv[2]), sys.argv[3], Path(sys.argv[4])
slow = float(sys.argv[5])
cls = domain_class(domain)
real, simulated, seen = cls.batch_features, [0], []
def counted(self, params):
    simulated[0] += len(params)
    time.sleep(slow)
    return real(self, params)
cls.batch_features = counted
Path(str(barrier) + f".{sys.argv[6]}").touch()
while not barrier.exists():
    time.sleep(0.01)
def report(done, total):
    if not seen:  # the first report says whether it had simulated anything by then
        written = Path(str(barrier) + f".reported.{sys.argv[6]}.part")
        written.write_text(str(simulated[0]))
        written.rename(written.with_suffix(""))  # whole, or not there
    seen.append(done)
query_set = generation.cached_query_set(domain, n, seed=0, jobs=1, cache_dir=cache,
                                        on_progress=report)
print(json.dumps({"simulated": simulated[0], "sum": float(query_set.features.sum()),
                  "progress": seen}))
"""


def _start_builders(tmp_path, domain, n, slows, cache=None):
    """Start one builder per entry of ``slows``; they ask for the set at the same moment."""
    tmp_path.mkdir(exist_ok=True)
    barrier = tmp_path / "go"
    cache = cache or tmp_path / "cache"
    processes = []
    for k, slow in enumerate(slows):
        argv = [_BUILDER, domain, str(n), str(cache), str(barrier), str(slow), str(k)]
        processes.append(
            subprocess.Popen(
                [sys.executable, "-c", *argv],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        )
    deadline = time.monotonic() + 120
    while not all(Path(f"{barrier}.{k}").exists() for k in range(len(slows))):
        assert time.monotonic() < deadline, [p.stderr.read() for p in processes if p.poll()]
        time.sleep(0.05)
    barrier.touch()
    return processes


def test_two_processes_asking_for_one_uncached_set_build_it_once(tmp_path):
    n = 2 * generation.FAST_PROGRESS_BATCH  # two batches of rollouts (LDS is vectorized)
    processes = _start_builders(tmp_path, "lds", n, [0.5, 0.5])
    results = []
    for process in processes:
        out, err = process.communicate(timeout=300)
        assert process.returncode == 0, err
        results.append(json.loads(out))
    assert sorted(r["simulated"] for r in results) == [0, 2 * n]  # one built, one waited
    assert results[0]["sum"] == results[1]["sum"]
    waiter = next(r for r in results if r["simulated"] == 0)
    assert waiter["progress"][0] == generation.FAST_PROGRESS_BATCH  # the builder's progress
    assert sorted(p.name for p in (tmp_path / "cache" / "query-sets").iterdir()) == [
        f"lds-n{n}-seed0.npz"
    ]  # no lock, progress or parts left


def test_a_waiting_process_builds_the_set_itself_when_the_builder_dies(tmp_path):
    n = 2 * generation.FAST_PROGRESS_BATCH
    (builder,) = _start_builders(tmp_path / "a", "lds", n, [5.0], cache=tmp_path / "cache")
    progress = tmp_path / "cache" / "query-sets" / f"lds-n{n}-seed0.npz.progress"
    deadline = time.monotonic() + 120
    while not progress.exists():  # it holds the lock and has simulated one batch
        assert time.monotonic() < deadline and builder.poll() is None, builder.stderr.read()
        time.sleep(0.05)
    (waiter,) = _start_builders(tmp_path / "b", "lds", n, [0.0], cache=tmp_path / "cache")
    reported = tmp_path / "b" / "go.reported.0"
    deadline = time.monotonic() + 120
    while not reported.exists():  # its first progress report: the holder's, or its own
        assert time.monotonic() < deadline and waiter.poll() is None, waiter.stderr.read()
        time.sleep(0.05)
    assert reported.read_text() == "0"  # it found the lock held and reports the builder's
    assert waiter.poll() is None  # and waits on while the builder lives
    builder.kill()
    builder.wait(30)
    out, err = waiter.communicate(timeout=300)
    assert waiter.returncode == 0, err
    result = json.loads(out)
    assert result["progress"][0] == generation.FAST_PROGRESS_BATCH  # the builder's, waiting
    assert result["simulated"] == 2 * n  # then it built the set itself
    scratch = generate_query_set("lds", n, seed=0, jobs=1)
    assert result["sum"] == float(scratch.features.sum())


def test_cache_directory_from_env_var_then_home(monkeypatch, tmp_path):
    monkeypatch.setenv("DEMPREF_CACHE", str(tmp_path / "env-cache"))
    assert cache_dir() == tmp_path / "env-cache"
    cached_query_set("lds", 10, seed=1, jobs=1)
    assert (tmp_path / "env-cache" / "query-sets" / "lds-n10-seed1.npz").is_file()
    monkeypatch.delenv("DEMPREF_CACHE")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "dempref"


# ----- errors ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"domain": "walker"}, "unknown domain 'walker'; expected one of"),
        ({"n": 0}, "`n` must be an integer >= 1; got 0"),
        ({"n": 2.5}, "`n` must be an integer >= 1; got 2.5"),
        ({"jobs": 0}, "`jobs` must be an integer >= 1; got 0"),
        ({"seed": -1}, "`seed` must be an integer >= 0; got -1"),
        ({"chunk_size": 0}, "`chunk_size` must be an integer >= 1"),
        ({"backend": "dask"}, "`backend` must be one of 'local', 'ray'; got 'dask'"),
        ({"address": "10.0.0.1:6379"}, "needs backend='ray'"),
    ],
)
def test_bad_arguments_raise_clear_input_errors_before_any_work(kwargs, message, tmp_path):
    arguments = {"domain": "lds", "n": 10, "work_dir": tmp_path / "parts", **kwargs}
    with pytest.raises(InputError, match=re.escape(message)):
        iter_generation(arguments.pop("domain"), arguments.pop("n"), **arguments)
    assert not (tmp_path / "parts").exists()


def test_cached_query_set_checks_its_arguments(tmp_path):
    with pytest.raises(InputError, match="unknown domain"):
        cached_query_set("walker", 10, cache_dir=tmp_path)
    with pytest.raises(InputError, match="`jobs` must be"):
        cached_query_set("lds", 10, jobs=0, cache_dir=tmp_path)


def test_ray_backend_without_ray_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` fail
    with pytest.raises(DependencyNotInstalled, match=r'pip install "dempref\[ray\]"'):
        generate_query_set("lds", 10, backend="ray")


# ----- command line ----------------------------------------------------------------------------
def test_cli_writes_the_set_and_a_summary(tmp_path, capsys, reference):
    out = tmp_path / "lds.npz"
    args = ["sample-queries", "--domain", "lds", "-n", str(N), "--seed", "7", "--out", str(out)]
    assert main([*args, "--jobs", "2", "--chunk-size", str(CHUNK), "--quiet"]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"wrote 2,500 lds queries (d = 6) to {out} in ") and "queries/s" in line
    assert_same_set(QuerySet.load(out), reference["lds"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lds.npz"]  # OUT.parts/ removed


def test_cli_resumes_from_the_default_work_dir(tmp_path, capsys, reference):
    out = tmp_path / "driver.npz"
    parts = tmp_path / "driver.npz.parts"
    generate_query_set("driver", N, seed=7, jobs=1, chunk_size=CHUNK, work_dir=parts)
    chunk_path(parts, 2).unlink()  # as if interrupted before the last chunk
    args = ["--domain", "driver", "-n", str(N), "--seed", "7", "--chunk-size", str(CHUNK)]
    assert main(["sample-queries", *args, "--out", str(out), "--jobs", "1", "--quiet"]) == 0
    assert "2,000 resumed from earlier chunks" in capsys.readouterr().out
    assert_same_set(QuerySet.load(out), reference["driver"])
    assert not parts.exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--domain", "walker", "-n", "10"], "unknown domain 'walker'"),
        (["--domain", "lds", "-n", "0"], "-n: must be an integer in [1, 10000000]"),
        (["--domain", "lds", "-n", "10", "--jobs", "0"], "--jobs: must be an integer in [1, 1024]"),
        (["--domain", "lds", "-n", "10", "--seed", "-3"], "--seed: must be an integer in [0, "),
        (["--domain", "lds", "-n", "10", "--address", "h:1"], "needs backend='ray'"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(args, message, tmp_path, capsys):
    out = tmp_path / "set.npz"
    assert main(["sample-queries", *args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith("dempref sample-queries:")
    assert not os.listdir(tmp_path)


# ----- Ray -------------------------------------------------------------------------------------
def test_ray_backend_gives_the_same_set_and_shuts_down_its_ray(tmp_path):
    ray = pytest.importorskip("ray")
    was_running = ray.is_initialized()  # e.g. left by another test: then it is used as is
    local = generate_query_set("driver", N, seed=7, jobs=1, chunk_size=250)
    work = tmp_path / "parts"
    # Chunks 0 and 1 are there already: Ray computes the other eight, two at a time.
    generate_query_set("driver", 500, seed=7, jobs=1, chunk_size=250, work_dir=work)
    events = []
    on_ray = generate_query_set(
        "driver",
        N,
        seed=7,
        jobs=2,
        backend="ray",
        chunk_size=250,
        work_dir=work,
        on_chunk=lambda done, total: events.append(done),
    )
    assert_same_set(on_ray, local)
    assert events == list(range(250, N + 1, 250))
    assert len(list(work.glob("chunk-*.npz"))) == 10
    assert ray.is_initialized() == was_running  # shut down only if generation started it


def test_a_set_built_in_a_child_process_is_the_same_and_reports_its_progress_here(tmp_path):
    n = 3 * generation.FAST_PROGRESS_BATCH
    seen = []
    generation.cache_in_subprocess(
        "lds", n, seed=6, cache_dir=tmp_path, on_progress=lambda done, total: seen.append(done)
    )
    assert seen[-1] == n and seen == sorted(seen)
    cached = QuerySet.load(cache_path("lds", n, seed=6, cache_dir=tmp_path))
    assert_same_set(cached, generate_query_set("lds", n, seed=6, jobs=1))
    with pytest.raises(InputError, match="unknown domain"):
        generation.cache_in_subprocess("walker", 10, cache_dir=tmp_path)
