"""Plugins: a choice model, an acquisition and a domain from a separate module
(``plugin_toy``), registered at run time or through entry points, are accepted everywhere
at once — ``simulate`` (Python and CLI), ``learn``, an app session — and refused with a
clear error by ``bench``, whose naive reference has no formula for them."""

import json
import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

import plugin_toy
from dempref.errors import InputError
from dempref.util.registry import Lazy, PluginError, Registry

TESTS = Path(__file__).resolve().parent
SRC = TESTS.parent / "src"


@pytest.fixture
def toy():
    plugin_toy.register()
    try:
        yield plugin_toy
    finally:
        plugin_toy.unregister()


@pytest.fixture
def toy_set(toy):
    from dempref.queries.generation import generate_query_set

    return generate_query_set(toy.DOMAIN, 2000, seed=0, jobs=1)


# ----- the registry ---------------------------------------------------------------------
def test_a_registry_names_what_it_knows_refuses_a_taken_name_and_forgets():
    registry = Registry("thing", argument="thing", group="dempref.things-of-no-plugin")
    registry.register("a", 1)
    registry.register("b", 2)
    assert registry.names() == ("a", "b") and list(registry) == ["a", "b"]
    assert registry.lookup("b") == 2 and "a" in registry and "c" not in registry
    with pytest.raises(InputError, match=r"`thing` must be one of 'a', 'b'; got 'c'"):
        registry.lookup("c")
    with pytest.raises(InputError, match="registered already"):
        registry.register("a", 3)
    registry.register("a", 3, replace=True)
    registry.unregister("a")
    assert registry.names() == ("b",)
    with pytest.raises(InputError, match="no thing named 'a'"):
        registry.unregister("a")


def test_a_lazy_entry_is_imported_on_its_first_lookup_and_checked_then(tmp_path, monkeypatch):
    (tmp_path / "lazy_thing_module.py").write_text("THING = 41\nNOT_A_THING = 'x'\n")
    monkeypatch.syspath_prepend(str(tmp_path))

    def check(name, entry):
        if not isinstance(entry, int):
            raise InputError(f"{name} is no thing")

    registry = Registry("thing", argument="thing", group="dempref.things-of-no-plugin", check=check)
    registry.register("lazy", Lazy("lazy_thing_module:THING"))
    registry.register("bad", Lazy("lazy_thing_module:NOT_A_THING"))
    assert registry.names() == ("lazy", "bad")
    assert "lazy_thing_module" not in sys.modules  # naming does not import
    assert registry["lazy"] == 41 and registry.lookup("lazy") == 41
    assert "lazy_thing_module" in sys.modules
    with pytest.raises(InputError, match="bad is no thing"):
        registry.lookup("bad")
    with pytest.raises(InputError, match="'module:attribute'"):
        Lazy("no_colon_here")


def test_rewards_are_one_registry_with_the_others():
    from dempref.rewards import REWARDS, register_reward
    from dempref.rewards.linear import LinearReward

    assert isinstance(REWARDS, Registry) and REWARDS.group == "dempref.rewards"
    assert REWARDS.names()[:2] == ("linear", "gp") and REWARDS["linear"] is LinearReward
    with pytest.raises(InputError, match="must be a class with `bind` and `from_spec`"):
        REWARDS.register("number", 3)
    register_reward("linear-again", "dempref.rewards.linear:LinearReward")
    try:
        assert REWARDS.lookup("linear-again") is LinearReward
    finally:
        REWARDS.unregister("linear-again")


def _entry_points(found):
    def entry_points(*, group):
        return [p for p in found if p.group == group]

    return entry_points


def test_entry_points_are_loaded_on_the_first_lookup_not_before(monkeypatch):
    group = "dempref.choice_models"
    points = [metadata.EntryPoint("toy-logit", "plugin_toy:ToyLogit", group)]
    calls = []

    def entry_points(*, group):
        calls.append(group)
        return _entry_points(points)(group=group)

    monkeypatch.setattr(metadata, "entry_points", entry_points)
    from dempref.core.choice import _check_model

    registry = Registry("choice model", argument="query", group=group, check=_check_model)
    assert calls == []  # made, not yet looked up
    assert registry.lookup("toy-logit") is plugin_toy.ToyLogit
    assert registry.names() == ("toy-logit",) and calls == [group]  # loaded once


def test_a_plugin_that_fails_to_load_or_is_no_entry_is_named(monkeypatch):
    from dempref.core.choice import _check_model

    group = "dempref.choice_models"
    broken = [metadata.EntryPoint("broken", "plugin_toy_missing:Model", group)]
    monkeypatch.setattr(metadata, "entry_points", _entry_points(broken))
    registry = Registry("choice model", argument="query", group=group, check=_check_model)
    with pytest.raises(PluginError, match=r"plugin 'broken' .*plugin_toy_missing:Model.*failed"):
        registry.names()
    wrong = [metadata.EntryPoint("wrong", "plugin_toy:predictive_entropy", group)]
    monkeypatch.setattr(metadata, "entry_points", _entry_points(wrong))
    registry = Registry("choice model", argument="query", group=group, check=_check_model)
    with pytest.raises(PluginError, match="plugin 'wrong' .* is not a choice model"):
        "wrong" in registry  # noqa: B015 - the lookup is the point
    # a plugin may not take a name dempref has (or another plugin took)
    taken = [metadata.EntryPoint("toy-logit", "plugin_toy:ToyLogit", group)]
    monkeypatch.setattr(metadata, "entry_points", _entry_points(taken))

    class Another(plugin_toy.ToyLogit):  # another model of the same name
        pass

    registry = Registry("choice model", argument="query", group=group, check=_check_model)
    registry.register("toy-logit", Another)
    with pytest.raises(PluginError, match="plugin 'toy-logit' .* registered already"):
        registry.lookup("toy-logit")
    with pytest.raises(PluginError):  # and says so again, not half loaded
        registry.names()


def test_the_registries_refuse_what_is_not_an_entry(toy):
    from dempref.core.acquisition import ACQUISITIONS
    from dempref.core.choice import CHOICE_MODELS

    with pytest.raises(InputError, match="registered under its `name`"):
        CHOICE_MODELS.register("other-name", toy.ToyLogit)
    with pytest.raises(InputError, match="ChoiceModel protocol"):
        CHOICE_MODELS.register("number", 3)
    with pytest.raises(InputError, match="random baseline"):
        ACQUISITIONS.register("random", toy.TOY_ENTROPY)


# ----- everywhere at once ---------------------------------------------------------------
def test_names_registered_after_import_are_accepted_where_names_are_checked(toy):
    from dempref.app.config import QUERY_TYPES, SessionRequest, offered_domains
    from dempref.cli import _names
    from dempref.core.strategies import STRATEGY_NAMES, query_strategy
    from dempref.learner_spec import LearnerSpec

    spec = LearnerSpec(choice=toy.CHOICE, acquisition=toy.ACQUISITION)
    assert spec.choice_model() == toy.ToyLogit()
    assert query_strategy(toy.ACQUISITION).acquisition is toy.TOY_ENTROPY
    assert toy.ACQUISITION in STRATEGY_NAMES and toy.CHOICE in QUERY_TYPES
    assert toy.DOMAIN in offered_domains()
    request = SessionRequest(domain=toy.DOMAIN, query_type=toy.CHOICE, acquisition=toy.ACQUISITION)
    assert request.choice == toy.CHOICE
    assert toy.CHOICE in _names.choice_model_choices()  # the CLI's parse-time check
    assert toy.ACQUISITION in list(_names.acquisition_choices())  # and its listing, once loaded
    plugin_toy.unregister()
    try:
        with pytest.raises(InputError, match="`choice` must be one of"):
            LearnerSpec(choice=toy.CHOICE)
        assert toy.ACQUISITION not in STRATEGY_NAMES
    finally:
        plugin_toy.register()


def test_the_belief_takes_a_learned_parameters_bound_from_the_model(toy):
    from dempref.core.belief import Belief
    from dempref.core.choice import Weak
    from dempref.learner import Learner
    from dempref.queries.sets import QuerySet

    belief = Belief(2, toy.ToyLogit(), learn=("beta",))
    assert belief.prior_upper("beta") == toy.TOY_BETA_MAX
    assert Belief(2, toy.ToyLogit(), learn=("beta",), beta_max=7.0).prior_upper("beta") == 7.0
    assert Belief(2, Weak(), learn=("delta", "beta")).prior_upper("delta") == 5.0
    query_set = QuerySet.from_queries(np.random.default_rng(0).standard_normal((50, 2, 2)))
    with pytest.warns(DeprecationWarning, match="Learner.from_spec"):  # the keyword form
        learner = Learner(query_set, toy.ToyLogit(), learn=("beta",), rng=0)
    betas = learner.samples.beta
    assert learner.belief.prior_upper("beta") == toy.TOY_BETA_MAX
    assert 0 <= betas.min() and betas.max() <= toy.TOY_BETA_MAX


def test_simulate_in_python_asks_by_the_toy_acquisition_under_the_toy_model(toy, toy_set):
    from dempref.learner_spec import LearnerSpec
    from dempref.simulation import SimulationConfig, simulate

    spec = LearnerSpec(choice=toy.CHOICE, acquisition=toy.ACQUISITION, n_samples=50)
    result = simulate(toy_set, SimulationConfig(learner=spec, n_queries=4), seed=1)
    assert result.queries_asked == 4 and set(result.answers) <= {0, 1}
    # the predictive entropy of a two-option query is at most 1 bit, and the best of 2000
    # candidates under the prior is close to it (information gain would be far below)
    assert 0.95 < result.objective[0] <= 1.0
    assert all(0.0 <= v <= 1.0 for v in result.objective)


def test_a_toy_batch_method_picks_the_batches_in_python_and_by_the_cli(toy, tmp_path):
    from dempref.cli import main
    from dempref.learner_spec import LearnerSpec
    from dempref.queries.sets import QuerySet
    from dempref.simulation import SimulationConfig, simulate

    toy.BATCH_CALLS.clear()
    query_set = QuerySet.from_queries(np.random.default_rng(0).standard_normal((400, 2, 3)))
    spec = LearnerSpec(choice="strict", batch_size=2, batch_method=toy.BATCH_METHOD, n_samples=50)
    result = simulate(query_set, SimulationConfig(learner=spec, n_queries=4), seed=0)
    assert result.queries_asked == 4 and toy.BATCH_CALLS == [2, 2]  # two batches of two
    path = tmp_path / "set.npz"
    np.savez(path, queries=query_set.features)
    toy.BATCH_CALLS.clear()
    argv = ["simulate", "--features", str(path), "--choice", "strict", "--batch-size", "2",
            "--batch-method", toy.BATCH_METHOD, "--max-queries", "2", "--samples", "50",
            "--quiet"]  # fmt: skip
    assert main(argv) == 0 and toy.BATCH_CALLS == [2]


def test_learn_relearns_a_toy_dataset_in_python_and_by_the_cli(toy, toy_set, tmp_path):
    from dempref.cli import main
    from dempref.datasets import read_dataset, write_dataset
    from dempref.learner_spec import LearnerSpec
    from dempref.simulation import SimulationConfig, simulate

    spec = LearnerSpec(choice=toy.CHOICE, acquisition=toy.ACQUISITION, n_samples=50)
    result = simulate(toy_set, SimulationConfig(learner=spec, n_queries=6), seed=2)
    path = write_dataset(tmp_path / "toy.jsonl", result.to_dataset())
    dataset = read_dataset(path)
    assert dataset.choice["name"] == toy.CHOICE and dataset.n_queries == 6
    assert isinstance(dataset.choice_model(), toy.ToyLogit)
    out = tmp_path / "learned.json"
    assert main(["learn", "--data", str(path), "--samples", "50", "--json", str(out)]) == 0
    learned = json.loads(out.read_text())
    estimate = np.asarray(learned["estimate"])
    assert estimate.shape == (2,) and np.all(np.isfinite(estimate))


def test_the_cli_simulates_a_toy_run_registered_in_this_process(toy, tmp_path, monkeypatch):
    from dempref.cli import main

    monkeypatch.setenv("DEMPREF_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "run.json"
    argv = ["simulate", "--domain", toy.DOMAIN, "--choice", toy.CHOICE, "--acquisition",
            toy.ACQUISITION, "--max-queries", "3", "--query-set-size", "500", "--samples", "50",
            "--quiet", "--json", str(out)]  # fmt: skip
    assert main(argv) == 0
    run = json.loads(out.read_text())
    assert run["queries_asked"] == 3 and set(run["answers"]) <= {0, 1}


def test_the_cli_refuses_an_unregistered_name_and_lists_the_registered(capsys):
    from dempref.cli import main

    assert main(["simulate", "--domain", "lds", "--choice", "toy-logit"]) == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'toy-logit'" in err and "'weak'" in err


def test_an_installed_plugin_is_offered_by_the_command_line(tmp_path):
    """An installed package's entry points (a ``dist-info`` on the path), in a fresh
    process: the help lists the plugins' names without importing NumPy, and a run uses
    them."""
    info = tmp_path / "site" / "dempref_toy-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: dempref-toy\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[dempref.choice_models]\ntoy-logit = plugin_toy:ToyLogit\n\n"
        "[dempref.acquisitions]\ntoy-entropy = plugin_toy:TOY_ENTROPY\n\n"
        "[dempref.domains]\ntoy_line = plugin_toy:ToyLine\n"
    )
    path = os.pathsep.join([str(tmp_path / "site"), str(TESTS), str(SRC)])
    env = {**os.environ, "DEMPREF_CACHE": str(tmp_path / "cache"), "PYTHONPATH": path}

    def run(*argv):
        return subprocess.run(
            [sys.executable, "-m", "dempref", *argv],
            capture_output=True, text=True, env=env, timeout=300, check=False,
        )  # fmt: skip

    shown = run("simulate", "--help")
    assert shown.returncode == 0, shown.stderr
    assert "toy-logit" in shown.stdout and "toy-entropy" in shown.stdout
    out = tmp_path / "run.json"
    done = run("simulate", "--domain", "toy_line", "--choice", "toy-logit", "--acquisition",
               "toy-entropy", "--max-queries", "2", "--query-set-size", "300", "--samples", "40",
               "--quiet", "--json", str(out))  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text())["queries_asked"] == 2


def test_an_app_session_on_the_toy_domain_model_and_acquisition(toy, tmp_path):
    from fastapi.testclient import TestClient

    from dempref.app.server import create_app

    app = create_app(tmp_path / "app.sqlite", n_queries=300, cache_dir=tmp_path, prerender=False)
    with TestClient(app, base_url="http://127.0.0.1") as client:
        try:
            offered = client.get("/api/domains").json()
            assert toy.DOMAIN in offered["domains"]
            assert toy.CHOICE in offered["query_types"]
            assert toy.ACQUISITION in offered["acquisitions"]
            # no cost is tuned for the toy domain: the listing says so, the session has none
            assert toy.DOMAIN in offered["untuned_costs"]["linear"]
            assert "driver" not in offered["untuned_costs"]["linear"]
            assert offered["default_costs"][toy.DOMAIN] == 0.0
            body = {"domain": toy.DOMAIN, "query_type": toy.CHOICE,
                    "acquisition": toy.ACQUISITION}  # fmt: skip
            created = client.post("/api/sessions", json=body)
            assert created.status_code == 201, created.text
            sid = created.json()["id"]
            headers = {"Authorization": f"Bearer {created.json()['token']}"}
            client.cookies.clear()
            state = client.get(f"/api/sessions/{sid}", headers=headers).json()
            assert state["config"]["cost"] == 0.0 and state["live"] is None
            assert state["config"]["choice"] == toy.CHOICE
            query = client.get(f"/api/sessions/{sid}/query", headers=headers).json()
            assert len(query["options"]) == 2
            answered = client.post(
                f"/api/sessions/{sid}/answers",
                headers=headers,
                json={"query_id": query["query_id"], "answer": 1},
            )
            assert answered.status_code == 200, answered.text
            state = client.get(f"/api/sessions/{sid}", headers=headers).json()
            assert state["n_answers"] == 1
        finally:
            app.state.manager.close()
            app.state.manager.store.close()


def test_bench_and_the_naive_reference_refuse_the_toy_model_and_acquisition(toy):
    from dempref.bench import naive
    from dempref.bench.compare import SelectionCase, bench_selection
    from dempref.core.choice import Strict

    toy_case = (SelectionCase("toy", toy.ToyLogit(), "information"),)
    with pytest.raises(InputError, match="no formula for the 'toy-logit' choice model"):
        bench_selection(1000, cases=toy_case, repeat=1)
    with pytest.raises(InputError, match="no formula for the 'toy-entropy' acquisition"):
        bench_selection(1000, cases=(SelectionCase("toy", Strict(), toy.ACQUISITION),), repeat=1)
    features, weights = np.zeros((3, 2, 2)), np.zeros((4, 2))
    with pytest.raises(InputError, match="toy-logit"):
        naive.probabilities(features, weights, toy.ToyLogit())

    # a subclass of a built-in model may compute something else: no reference either
    class Tempered(Strict):
        pass

    with pytest.raises(InputError, match="Tempered"):
        naive.best_query(features, weights, Tempered(), "information")
    # without the reference, bench times the toy selection
    rows = bench_selection(1000, cases=toy_case, repeat=1, reference=False)
    assert rows[0]["operation"] == "select toy" and rows[0]["kernel"] is False


def test_bench_refuses_a_registered_reward_it_has_no_reference_for(capsys):
    from dempref.cli import main
    from dempref.rewards import REWARDS, register_reward

    register_reward("linear-again", "dempref.rewards.linear:LinearReward")
    try:
        assert main(["bench", "--reward", "linear-again", "--no-reference"]) == 2
        error = capsys.readouterr().err
        assert "invalid choice: 'linear-again'" in error and "'linear', 'gp'" in error
    finally:
        REWARDS.unregister("linear-again")
