"""The simulated learning run shared by the experiments, as rows of a long table.

A run draws a user from its seeds, demonstrates, and asks queries, writing
one row before any query (``query`` 0) and one row after each query.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dempref.belief import Belief, SamplerSettings
from dempref.choice import ABOUT_EQUAL, make_choice_model
from dempref.experiments.spec import RunSpec, Settings
from dempref.learner import DEFAULT_NORMALIZER_SIZE, NORMALIZER_SEED, Learner
from dempref.metrics import alignment
from dempref.queries import QuerySet
from dempref.seeding import unit_sphere
from dempref.stopping import make_cost, typical_gap
from dempref.users import SimulatedUser

COLUMNS = (
    "experiment",
    "domain",
    "variant",
    "run",
    "query",
    "query_index",
    "alignment",
    "answer",
    "wrong",
    "about_equal",
    "objective",
    "cost",
    "seconds",
)
"""The columns of ``results.csv``, in order (experiments may add more after these)."""

FIXED_WEIGHTS = {
    "driver": (0.5, -0.2, 0.2, -0.7),
    "lunar_lander": (-0.4, 0.4, -0.2, -0.7),
    "fetch": (-0.9, -0.3, 0.6),
}
"""Hand-tuned true weights of the paper's demonstration runs (the authors' code)."""


@functools.lru_cache(maxsize=8)
def _query_set(domain: str, n: int, seed: int, cache_dir: str | None) -> QuerySet:
    from dempref.generation import cached_query_set

    return cached_query_set(
        domain, n, seed=seed, jobs=1, cache_dir=Path(cache_dir) if cache_dir else None
    )


def query_set_for(domain: str, settings: Settings) -> QuerySet:
    """The domain's discrete query set of the sweep (cached per process)."""
    cache = str(settings.cache_dir) if settings.cache_dir else None
    return _query_set(domain, settings.query_set_size, settings.seed, cache)


def sampler_for(settings: Settings) -> SamplerSettings:
    """Sampler settings keeping ``settings.samples`` samples."""
    n = settings.samples
    chains = max(k for k in range(1, min(n, 25) + 1) if n % k == 0)
    return SamplerSettings(n_samples=n, n_chains=chains)


@dataclass
class User:
    """The simulated user of a run, with the demonstrations it gives."""

    person: SimulatedUser
    demonstrations: np.ndarray


def make_user(
    spec: RunSpec,
    settings: Settings,
    query_set: QuerySet,
    *,
    query: str,
    beta: float | None = None,
    delta: float = 1.0,
    fixed_weights: bool = False,
    random_delta: tuple[float, float] | None = None,
    n_demos: int = 0,
    demo_source: str = "optimize",
) -> User:
    """The user of run ``spec.run``: the same for every variant of a domain."""
    user_seed, answer_seed, _, demo_seed = spec.seeds(settings.seed)
    user_rng = np.random.default_rng(user_seed)
    d = query_set.d
    if fixed_weights:
        weights = np.asarray(FIXED_WEIGHTS[spec.domain], dtype=float)
        weights = weights / np.linalg.norm(weights)
    else:
        weights = unit_sphere(1, d, rng=user_rng)[0]
    true_delta = delta if random_delta is None else float(user_rng.uniform(*random_delta))
    beta = settings.beta if beta is None else beta
    choice = make_choice_model(query, beta=beta, delta=true_delta)
    person = SimulatedUser(weights, choice, np.random.default_rng(answer_seed))
    demos = np.zeros((0, d))
    if n_demos:
        demos = demonstrations(
            spec.domain, person, n_demos, demo_source, query_set, demo_seed, settings.cache_dir
        )
    return User(person, demos)


def demonstrations(
    domain: str,
    person: SimulatedUser,
    n: int,
    source: str,
    query_set: QuerySet,
    seed: np.random.SeedSequence,
    cache_dir: Path | None = None,
) -> np.ndarray:
    """``n`` demonstrations ``(n, d)``: optimized trajectories, or the best of the set.

    Demonstration ``i`` is optimized from child seed ``i`` of ``seed``, so a user
    who gives 1 or 3 demonstrations gives the same first one; optimized
    demonstrations are cached on disk (in ``cache_dir``) because variants and
    experiments share users.
    """
    if source == "best-in-set":
        trajectories = query_set.trajectory_features
        return trajectories[person.best_trajectories(trajectories, n)]
    return np.stack(
        [_optimized_demo(domain, person.weights, child, cache_dir) for child in seed.spawn(n)]
    )


def _optimized_demo(
    domain: str, weights: np.ndarray, seed: np.random.SeedSequence, cache_dir: Path | None
) -> np.ndarray:
    from dempref.domains import make
    from dempref.trajopt import budget_for, optimize_trajectory

    identity = [domain, np.round(weights, 12).tolist(), seed.entropy, list(seed.spawn_key)]
    key = hashlib.sha256(json.dumps(identity).encode()).hexdigest()[:24]
    path = (cache_dir or _default_cache()) / "demonstrations" / f"{domain}-{key}.npy"
    if path.is_file():
        return np.load(path)
    env = make(domain)
    try:
        rng = np.random.default_rng(seed)
        features = optimize_trajectory(
            env, weights, rng=rng, max_evaluations=budget_for(env)
        ).features
    finally:
        env.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npy")
    np.save(tmp, features)
    os.replace(tmp, path)
    return features


def _default_cache() -> Path:
    return Path(os.environ.get("DEMPREF_CACHE", Path.home() / ".cache" / "dempref"))


def make_row(spec: RunSpec, query: int, **values: Any) -> dict[str, Any]:
    """One row of ``results.csv`` for query number ``query`` of a run (0: before any)."""
    row = {
        "experiment": spec.experiment,
        "domain": spec.domain,
        "variant": spec.variant,
        "run": spec.run,
        "query": query,
        "query_index": "",
        "answer": "",
        "wrong": 0,
        "about_equal": 0,
        "objective": "",
        "cost": "",
        "seconds": 0.0,
    }
    row.update(values)
    return row


@dataclass
class Taught:
    """A finished run: its rows, the final belief samples and the user."""

    rows: list[dict[str, Any]]
    samples: Any
    user: User


def learning_rows(spec: RunSpec, settings: Settings, **options: Any) -> list[dict[str, Any]]:
    """The rows of :func:`teach`."""
    return teach(spec, settings, **options).rows


def teach(
    spec: RunSpec,
    settings: Settings,
    *,
    acquisition: str = "information",
    query: str = "weak",
    beta: float | None = None,
    delta: float = 1.0,
    beta_demo: float | None = None,
    demo_likelihood: str | None = None,
    n_demos: int = 0,
    demo_source: str = "optimize",
    fixed_weights: bool = False,
    random_delta: tuple[float, float] | None = None,
    learn: tuple[str, ...] = (),
    delta_max: float | None = None,
    cost: float | None = None,
    cost_kind: str = "constant",
    cost_scale: float | str | None = None,
    demo_after: bool = False,
    drop_about_equal: bool = False,
    continuous: bool = False,
    known_delta: bool = False,
) -> Taught:
    """Teach the run's user under one variant; the rows, final samples and user.

    Every run asks each query at most once.

    Args:
        spec: the run.
        settings: the sweep's settings.
        acquisition, query, beta, delta: the learner's acquisition function and
            assumed choice model; ``beta`` (default ``settings.beta``) is also
            the simulated user's.
        beta_demo, demo_likelihood, n_demos, demo_source: demonstrations
            (defaults: the settings').
        fixed_weights: use the paper's hand-tuned weights of the domain.
        random_delta: the user's true delta is uniform on this range.
        learn: human-model parameters learned jointly with ``w``; ``delta_max``
            the upper end of delta's prior (default the belief's).
        cost, cost_kind, cost_scale: the query cost (the rows record ``objective``
            and ``cost``; the run does not stop early, so that stopping can be
            evaluated afterwards on the whole curve). ``cost_scale`` divides the
            feature gaps of the interpretability cost; ``"typical"``: the median
            largest gap of the domain's query set (:func:`~dempref.stopping.typical_gap`).
        demo_after: choose queries from a belief without the demonstrations,
            but evaluate a belief that has them (Theorem 2's other order). The
            evaluated belief is sampled from the same seed as the learner of the
            "demonstrations first" order (common random numbers), so the two
            orders agree exactly before any query.
        drop_about_equal: an About Equal answer is not used, and its query is
            removed from the set.
        continuous: optimize each query instead of searching the discrete set.
        known_delta: the learner assumes the user's own (random) delta.
    """
    _, _, learner_seed, _ = spec.seeds(settings.seed)
    beta = settings.beta if beta is None else beta
    beta_demo = settings.beta_demo if beta_demo is None else beta_demo
    demo_likelihood = demo_likelihood or settings.demo_likelihood
    source = _query_source(spec.domain, settings, continuous)
    discrete = query_set_for(spec.domain, settings)
    user = make_user(
        spec,
        settings,
        discrete,
        query=query,
        beta=beta,
        delta=delta,
        fixed_weights=fixed_weights,
        random_delta=random_delta,
        n_demos=n_demos,
        demo_source=demo_source,
    )
    person = user.person
    assumed_delta = getattr(person.choice, "delta", delta) if known_delta else delta
    choice = make_choice_model(query, beta=beta, delta=assumed_delta)
    sampler = sampler_for(settings)
    if cost_scale == "typical":
        cost_scale = typical_gap(discrete.take(np.arange(min(len(discrete), 100_000))))
    evaluation_rng = np.random.default_rng(learner_seed)
    learner_rng = np.random.default_rng(learner_seed.spawn(1)[0]) if demo_after else evaluation_rng
    belief_options: dict[str, Any] = {"learn": learn}
    if delta_max is not None:
        belief_options["delta_max"] = delta_max
    learner = Learner(
        source,
        choice,
        acquisition=acquisition,
        cost=None if cost is None else make_cost(cost_kind, cost, scale=cost_scale),
        demonstrations=None if demo_after else user.demonstrations,
        beta_demo=beta_demo,
        demo_likelihood=demo_likelihood,
        sampler=sampler,
        rng=learner_rng,
        exclude_asked=True,
        **belief_options,
    )
    evaluation = None
    if demo_after and len(user.demonstrations):
        normalizer = None
        if demo_likelihood == "normalized":
            normalizer = source.reference_trajectories(DEFAULT_NORMALIZER_SIZE, rng=NORMALIZER_SEED)
        evaluation = Belief(
            source.d,
            choice,
            beta_demo=beta_demo,
            demo_likelihood=demo_likelihood,
            demo_normalizer=normalizer,
            **belief_options,
        )
        evaluation = evaluation.with_demonstrations(user.demonstrations)
        eval_samples = evaluation.sample(sampler, rng=evaluation_rng)
    else:
        eval_samples = learner.samples

    def row(query_number: int, **values: Any) -> dict[str, Any]:
        return make_row(spec, query_number, **values)

    rows = [row(0, alignment=alignment(person.weights, eval_samples))]
    for number in range(1, spec.n_queries + 1):
        start = time.perf_counter()
        selection = learner.select()
        features = source.query(selection.index)
        answer = int(person(features))
        use = not (drop_about_equal and answer == ABOUT_EQUAL and query == "weak")
        learner.update(selection.index, answer, use=use)
        if evaluation is not None:
            if use:
                evaluation = evaluation.with_answer(features, answer)
            eval_samples = evaluation.sample(sampler, rng=evaluation_rng, init=eval_samples)
        else:
            eval_samples = learner.samples
        rows.append(
            row(
                number,
                query_index=int(selection.index),
                alignment=alignment(person.weights, eval_samples),
                answer=answer,
                wrong=int(person.is_wrong(features, answer)),
                about_equal=int(query == "weak" and answer == ABOUT_EQUAL),
                objective=selection.objective,
                cost=selection.cost,
                seconds=time.perf_counter() - start,
            )
        )
    if random_delta is not None and query == "weak":
        rows[-1]["true_delta"] = float(person.choice.delta)
        if eval_samples.delta is not None:
            rows[-1]["delta_mean"] = float(np.mean(eval_samples.delta))
    return Taught(rows, eval_samples, user)


def _query_source(domain: str, settings: Settings, continuous: bool) -> Any:
    if not continuous:
        return query_set_for(domain, settings)
    from dempref.continuous import DEFAULT_QUERY_EVALUATIONS, ContinuousQueries
    from dempref.domains import make
    from dempref.trajopt import budget_for

    env = make(domain)
    # A continuous query costs about as much as a trajectory optimization.
    return ContinuousQueries(env, max_evaluations=min(budget_for(env), DEFAULT_QUERY_EVALUATIONS))
