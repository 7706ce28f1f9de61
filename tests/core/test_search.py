import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dempref.core.acquisition import get_acquisition
from dempref.core.belief import BeliefSamples
from dempref.core.choice import Strict, Weak
from dempref.core.objective import Objective
from dempref.core.search import select_query, select_random
from dempref.core.stopping import ConstantCost, InterpretabilityCost
from dempref.errors import InputError
from dempref.queries.sets import QuerySet


def brute_force(features, weights, model, acquisition, cost):
    p = np.exp(model.log_probs(weights, features))
    values = get_acquisition(acquisition).score(p, None)
    objective = values - cost(features)
    return int(np.argmax(objective)), objective.max()


@given(
    st.integers(0, 10_000),
    st.sampled_from(["information", "volume"]),
    st.sampled_from([Strict(beta=2.0), Weak(delta=0.7)]),
    st.integers(1, 64),
    st.sampled_from([ConstantCost(0.1), InterpretabilityCost(0.5)]),
)
def test_selection_is_the_brute_force_argmax(seed, acquisition, model, chunk, cost):
    rng = np.random.default_rng(seed)
    trajectories = rng.normal(size=(25, 3))
    qs = QuerySet.from_features(trajectories)
    samples = BeliefSamples(rng.normal(size=(30, 3)) * 0.5)
    sel = select_query(
        qs, Objective(samples, model, get_acquisition(acquisition), cost), chunk_size=chunk
    )
    index, best = brute_force(
        qs.take(np.arange(qs.n_queries)), samples.weights, model, acquisition, cost
    )
    assert sel.objective == pytest.approx(best, abs=1e-12)
    assert sel.index == index
    assert sel.value - sel.cost == pytest.approx(sel.objective)


def test_threads_and_chunks_do_not_change_the_choice():
    rng = np.random.default_rng(1)
    qs = QuerySet.from_queries(rng.normal(size=(20_000, 2, 4)))
    samples = BeliefSamples(rng.normal(size=(100, 4)) * 0.5)
    picks = {
        select_query(
            qs,
            Objective(samples, Weak(), get_acquisition("information")),
            chunk_size=c,
            n_threads=t,
        ).index
        for c in (333, 1024, 20_000)
        for t in (1, 2)
    }
    assert len(picks) == 1


@pytest.mark.parametrize("bad", [0, -1, 2.5])
def test_bad_thread_count_is_rejected_by_name(bad):
    rng = np.random.default_rng(3)
    qs = QuerySet.from_queries(rng.normal(size=(50, 2, 3)))
    samples = BeliefSamples(rng.normal(size=(10, 3)))
    with pytest.raises(InputError, match="n_threads"):
        select_query(qs, Objective(samples, Weak(), get_acquisition("information")), n_threads=bad)


def test_exclusion_and_random_baseline():
    rng = np.random.default_rng(2)
    qs = QuerySet.from_queries(rng.normal(size=(50, 2, 2)))
    samples = BeliefSamples(rng.normal(size=(20, 2)) * 0.5)
    best = select_query(qs, Objective(samples, Strict(), get_acquisition("information"))).index
    second = select_query(
        qs, Objective(samples, Strict(), get_acquisition("information")), exclude=[best]
    )
    assert second.index != best
    picks = {select_random(qs, rng=s, exclude=range(1, 50)).index for s in range(5)}
    assert picks == {0}
    spread = {select_random(qs, rng=s).index for s in range(40)}
    assert len(spread) > 20
    with pytest.raises(InputError, match="every query"):
        select_query(
            qs, Objective(samples, Strict(), get_acquisition("information")), exclude=range(50)
        )


def test_mismatched_inputs_give_clear_errors():
    qs = QuerySet.from_queries(np.zeros((3, 3, 2)))
    with pytest.raises(InputError, match="K = 2"):
        select_query(
            qs, Objective(BeliefSamples(np.zeros((4, 2))), Weak(), get_acquisition("volume"))
        )
    qs2 = QuerySet.from_queries(np.zeros((3, 2, 5)))
    with pytest.raises(InputError, match="d = 2"):
        select_query(
            qs2, Objective(BeliefSamples(np.zeros((4, 2))), Weak(), get_acquisition("volume"))
        )


def test_without_numba_the_numpy_path_chooses_and_a_kernel_request_names_the_extra():
    code = """
import sys
sys.modules["numba"] = None  # as if numba were not installed
import numpy as np
from dempref.core.acquisition import get_acquisition
from dempref.core.belief import BeliefSamples
from dempref.core.choice import Weak
from dempref.errors import DependencyNotInstalled
from dempref.core.kernels import numba_available
from dempref.queries.sets import QuerySet
from dempref.core.objective import Objective
from dempref.core.search import select_query
rng = np.random.default_rng(0)
qs = QuerySet.from_queries(rng.normal(size=(3000, 2, 4)))
samples = BeliefSamples(rng.normal(size=(50, 4)) * 0.5)
objective = Objective(samples, Weak(), get_acquisition("information"))
print(numba_available(), select_query(qs, objective).index)
try:
    select_query(qs, objective, kernel="numba")
except DependencyNotInstalled as error:
    print(error)
"""
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    available, index = lines[-2].split()
    assert available == "False"
    rng = np.random.default_rng(0)
    qs = QuerySet.from_queries(rng.normal(size=(3000, 2, 4)))
    weights = rng.normal(size=(50, 4)) * 0.5
    expected, _ = brute_force(
        qs.take(np.arange(qs.n_queries)), weights, Weak(), "information", ConstantCost(0.0)
    )
    assert int(index) == expected
    assert lines[-1] == 'numba is not installed; install it with: pip install "dempref[fast]"'


def _select_in_child(queue):
    rng = np.random.default_rng(6)
    qs = QuerySet.from_queries(rng.normal(size=(5000, 2, 3)))
    samples = BeliefSamples(rng.normal(size=(20, 3)) * 0.5)
    queue.put(
        select_query(
            qs, Objective(samples, Weak(), get_acquisition("information")), n_threads=2
        ).index
    )


@pytest.mark.skipif(sys.platform != "linux", reason="fork is the Linux default")
def test_a_forked_child_selects_with_its_own_scanning_threads():
    import multiprocessing

    rng = np.random.default_rng(6)
    qs = QuerySet.from_queries(rng.normal(size=(5000, 2, 3)))
    samples = BeliefSamples(rng.normal(size=(20, 3)) * 0.5)
    here = select_query(
        qs, Objective(samples, Weak(), get_acquisition("information")), n_threads=2
    ).index
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_select_in_child, args=(queue,))
    child.start()
    child.join(60)
    assert child.exitcode == 0
    assert queue.get(timeout=5) == here
