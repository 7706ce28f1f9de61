"""The simulated learning run shared by the experiments, as rows of a long table.

A run draws a user from its seeds, demonstrates, and asks queries through the run
driver (:class:`dempref.runs.SimulatedRun`), writing one row before any query
(``query`` 0) and one row after each query.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dempref.core.belief import SamplerSettings
from dempref.core.stopping import typical_gap
from dempref.domains import domain_class
from dempref.errors import InputError
from dempref.experiments.spec import RunSpec, Settings
from dempref.learner_spec import LearnerSpec
from dempref.queries.sets import QuerySet
from dempref.runs import RunRecord, SeedTree, SimulatedRun, demonstrations, simulated_user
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


@functools.lru_cache(maxsize=8)
def _query_set(key: str, n: int, seed: int, cache_dir: str | None) -> QuerySet:
    from dempref.queries.generation import cached_query_set

    return cached_query_set(
        key, n, seed=seed, jobs=1, cache_dir=Path(cache_dir) if cache_dir else None
    )


def query_set_for(domain: str, settings: Settings) -> QuerySet:
    """The domain's discrete query set of the sweep (cached per process), with the sweep's
    feature map and size for that domain."""
    cache = str(settings.cache_dir) if settings.cache_dir else None
    return _query_set(
        settings.domain_key(domain), settings.query_set_size_for(domain), settings.seed, cache
    )


LEARNER_OPTIONS = {
    "acquisition": "acquisition",
    "query": "choice",
    "beta": "beta",
    "delta": "delta",
    "beta_demo": "beta_demo",
    "demo_likelihood": "demo_likelihood",
    "learn": "learn",
    "delta_max": "delta_max",
    "cost": "cost",
    "cost_kind": "cost_kind",
    "exclude_asked": "exclude_asked",
    "burn_in": "burn_in",
    "thin": "thin",
    "proposal_scale": "proposal_scale",
    "n_chains": "n_chains",
    "adapt": "adapt",
}
"""A variant's options that describe the learner, by the field of
:class:`~dempref.learner_spec.LearnerSpec` they set."""

WEIGHTS = ("sphere", "orthant", "fixed")
"""How a run's true weights are drawn: uniform on the unit sphere; uniform on ``[0, 1)^d``
and normalized (the easy-questions authors' users, all in the positive orthant); or the
domain's hand-tuned ``reference_weights`` (the demonstrations experiment's)."""


def learner_spec(settings: Settings, **options: Any) -> LearnerSpec:
    """The learner of a variant: the sweep's settings, then the variant's options
    (``None`` keeps the sweep's value)."""
    unknown = sorted(set(options) - set(LEARNER_OPTIONS))
    if unknown:
        raise ValueError(f"not learner options: {', '.join(unknown)}")
    base = LearnerSpec(
        reward=settings.reward,
        beta=settings.beta,
        demo_likelihood=settings.demo_likelihood,
        beta_demo=settings.beta_demo,
        n_samples=settings.samples,
    )
    changes = {LEARNER_OPTIONS[k]: v for k, v in options.items() if v is not None}
    return base.replace(**changes)


NEEDS = {
    "demo_after": (
        "linear_in_features",
        "evaluates a second, linear belief beside the learner's",
    ),
    "continuous": (
        "continuous_queries",
        "optimizes each query over the features, which this reward's search does not",
    ),
}
"""The run options of :func:`teach` that need a capability of the reward
(:class:`~dempref.rewards.base.Reward`), and why."""


def check_variant(settings: Settings, label: str, options: dict[str, Any]) -> None:
    """Raise :class:`InputError` naming variant ``label`` if its learner (the sweep's
    settings, then its options) is not a valid :class:`LearnerSpec`, or it asks for a
    run option the sweep's reward cannot take."""
    learner = {k: v for k, v in options.items() if k in LEARNER_OPTIONS}
    try:
        reward = learner_spec(settings, **learner).reward_class()
        for key, (capability, why) in NEEDS.items():
            if options.get(key) and not getattr(reward, capability):
                raise InputError(f"it sets {key}, which {why}.")
    except InputError as exc:
        raise InputError(
            f"variant {label!r} cannot run with reward {settings.reward!r}: {exc} "
            "Run it with --reward linear."
        ) from None


def sampler_for(settings: Settings) -> SamplerSettings:
    """Sampler settings keeping ``settings.samples`` samples."""
    return learner_spec(settings).sampler()


def run_seeds(spec: RunSpec, settings: Settings) -> SeedTree:
    """The seeds of run ``spec.run``: they depend on the sweep's seed, the domain and the
    run number only, so every variant of a domain teaches the same users (paired)."""
    return SeedTree(*spec.seeds(settings.seed))


@dataclass
class User:
    """The simulated user of a run, with the demonstrations it gives."""

    person: SimulatedUser
    demonstrations: np.ndarray


def make_user(
    spec: RunSpec,
    settings: Settings,
    query_set: QuerySet,
    learner: LearnerSpec,
    *,
    fixed_weights: bool = False,
    weights: str = "sphere",
    random_delta: tuple[float, float] | None = None,
    n_demos: int = 0,
    demo_source: str = "optimize",
) -> User:
    """The user of run ``spec.run``, answering by ``learner``'s choice model and delta and
    the sweep's ``user_beta`` (default the learner's beta): the same for every variant of a
    domain."""
    seeds = run_seeds(spec, settings)
    if fixed_weights:
        weights = "fixed"
    if weights not in WEIGHTS:
        raise InputError(f"`weights` must be one of {', '.join(WEIGHTS)}; got {weights!r}.")
    true_weights = None
    if weights == "fixed":
        reference = domain_class(spec.domain).reference_weights
        if reference is None:
            raise InputError(
                f"domain {spec.domain!r} has no reference weights for `fixed_weights`; "
                "use random users (fixed_weights=False)."
            )
        true_weights = np.asarray(reference, dtype=float)
        true_weights = true_weights / np.linalg.norm(true_weights)
    elif weights == "orthant":
        orthant = np.random.default_rng(seeds.user.spawn(1)[0]).uniform(0, 1, query_set.d)
        true_weights = orthant / np.linalg.norm(orthant)
    person = simulated_user(
        learner,
        query_set.d,
        seeds,
        weights=true_weights,
        random_delta=random_delta,
        beta=settings.user_beta,
    )
    demos = demonstrations(
        person,
        n_demos,
        source=demo_source,
        query_set=query_set,
        seed=seeds.demonstrations,
        domain=settings.domain_key(spec.domain),
        cache_dir=settings.cache_dir,
    )
    return User(person, demos)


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


def record_row(spec: RunSpec, record: RunRecord, **values: Any) -> dict[str, Any]:
    """The row of ``results.csv`` of one record of the run driver
    (:class:`~dempref.runs.SimulatedRun`), with an experiment's own ``values``."""
    if record.query is None:
        return make_row(spec, 0, alignment=record.alignment, **values)
    return make_row(
        spec,
        record.number,
        query_index=int(record.query.index),
        alignment=record.alignment,
        answer=record.query.answer,
        wrong=int(record.wrong),
        about_equal=int(record.about_equal),
        objective=record.query.objective,
        cost=record.query.cost,
        seconds=record.seconds,
        **values,
    )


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
    n_demos: int = 0,
    demo_source: str = "optimize",
    fixed_weights: bool = False,
    weights: str = "sphere",
    random_delta: tuple[float, float] | None = None,
    cost_scale: float | str | None = None,
    demo_after: bool = False,
    drop_about_equal: bool = False,
    continuous: bool = False,
    query_source: str = "set",
    known_delta: bool = False,
    **learner_options: Any,
) -> Taught:
    """Teach the run's user under one variant; the rows, final samples and user.

    The rows are a view of the run driver's records (:class:`~dempref.runs.SimulatedRun`,
    seeded by :func:`run_seeds`): one row per record. Every run asks each query at most
    once, and none ends early: the rows record each query's ``objective`` and ``cost``, so
    that stopping can be evaluated afterwards on the whole curve.

    Args:
        spec: the run.
        settings: the sweep's settings.
        n_demos, demo_source: the user's demonstrations.
        fixed_weights: use the domain's ``reference_weights`` (the paper's hand-tuned ones);
            the same as ``weights="fixed"``.
        weights: how the true weights are drawn (:data:`WEIGHTS`).
        random_delta: the user's true delta is uniform on this range.
        cost_scale: divides the feature gaps of the interpretability cost;
            ``"typical"``: the median largest gap of the domain's query set
            (:func:`~dempref.core.stopping.typical_gap`).
        demo_after: choose queries from a belief without the demonstrations,
            but evaluate a belief that has them (Theorem 2's other order). The
            evaluated belief is sampled from the same seed as the learner of the
            "demonstrations first" order (common random numbers), so the two
            orders agree exactly before any query.
        drop_about_equal: an About Equal answer is not used, and its query is
            removed from the set.
        continuous: optimize each query instead of searching the discrete set (the same
            as ``query_source="continuous"``).
        query_source: where queries come from (:data:`QUERY_SOURCES`): the domain's
            discrete set, continuous optimization, or the authors' own query generation.
        known_delta: the learner assumes the user's own (random) delta.
        learner_options: the learner (:data:`LEARNER_OPTIONS`: ``acquisition``,
            ``query``, ``beta`` — also the user's —, ``delta``, ``beta_demo``,
            ``demo_likelihood``, ``learn``, ``delta_max``, ``cost``, ``cost_kind``).
    """
    seeds = run_seeds(spec, settings)
    learning = learner_spec(settings, **learner_options)
    if continuous:
        query_source = "continuous"
    source = _query_source(spec.domain, settings, query_source)
    # The discrete set also gives best-in-set demonstrations and the typical feature gap;
    # a run on another source that needs neither does not generate it.
    needs_set = query_source == "set" or demo_source == "best-in-set" or cost_scale == "typical"
    discrete = query_set_for(spec.domain, settings) if needs_set else source
    user = make_user(
        spec,
        settings,
        discrete,
        learning,
        fixed_weights=fixed_weights,
        weights=weights,
        random_delta=random_delta,
        n_demos=n_demos,
        demo_source=demo_source,
    )
    person = user.person
    if known_delta and hasattr(person.choice, "delta"):
        learning = learning.replace(delta=person.choice.delta)
    if cost_scale == "typical":
        cost_scale = typical_gap(discrete.take(np.arange(min(len(discrete), 100_000))))
    cost = None
    if learning.cost is not None:
        cost = learning.cost_function(scale=cost_scale)
    run = SimulatedRun(
        learning,
        source,
        person,
        seeds=seeds,
        demonstrations=user.demonstrations,
        order="demonstrations-after" if demo_after else "demonstrations-first",
        cost=cost,
    )
    records = run.iterate(
        max_queries=spec.n_queries, stopping=False, drop_about_equal=drop_about_equal
    )
    rows = [record_row(spec, record) for record in records]
    about_equal = person.choice.about_equal
    if random_delta is not None and about_equal is not None:
        rows[-1]["true_delta"] = float(person.choice.delta)
        if run.samples.delta is not None:
            rows[-1]["delta_mean"] = float(np.mean(run.samples.delta))
    return Taught(rows, run.samples, user)


QUERY_SOURCES = ("set", "continuous", "authors")
"""Where a run's queries come from: the domain's discrete query set (searched whole),
continuous optimization of each query's controls, or the authors' own query generation for
the demonstrations experiment (:func:`dempref.queries.authors.authors_queries`)."""


def _query_source(domain: str, settings: Settings, name: str) -> Any:
    if name not in QUERY_SOURCES:
        raise InputError(f"`query_source` must be one of {', '.join(QUERY_SOURCES)}; got {name!r}.")
    if name == "set":
        return query_set_for(domain, settings)
    from dempref.domains import make
    from dempref.domains.trajopt import budget_for
    from dempref.queries.continuous import DEFAULT_QUERY_EVALUATIONS, ContinuousQueries

    env = make(settings.domain_key(domain))
    if name == "authors":
        from dempref.queries.authors import authors_queries

        return authors_queries(env)
    # A continuous query costs about as much as a trajectory optimization.
    return ContinuousQueries(env, max_evaluations=min(budget_for(env), DEFAULT_QUERY_EVALUATIONS))
