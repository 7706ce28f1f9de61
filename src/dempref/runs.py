"""Simulated users and their demonstrations, built from one tree of seeds.

``dempref simulate``, the experiments and the benchmarks draw a simulated user
the same way: its true weights (and, when it is random, its delta) from one
seed, its answers from another, its demonstrations from a third; the learner
gets a fourth. The roots differ (a run's seed, or a sweep's seed with the
domain and the run number), the tree does not.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dempref import files
from dempref._checks import as_float_array
from dempref.errors import InputError
from dempref.learner_spec import LearnerSpec
from dempref.queries import QuerySet
from dempref.seeding import unit_sphere
from dempref.users import SimulatedUser

DEMO_SOURCES = ("optimize", "best-in-set", "authors")
"""Where a simulated user's demonstrations come from: trajectory optimization under its
true weights, its best trajectories of the query set, or the authors' procedures
(a domain with ``features="paper"``; :func:`dempref.trajopt.authors_demonstrations`)."""


@dataclass(frozen=True)
class SeedTree:
    """The independent seeds of one simulated run.

    Attributes:
        user: the true weights (then a random delta).
        answers: the user's answers.
        learner: the learner's sampler and choices.
        demonstrations: demonstration ``i`` is optimized from its child ``i``, so a
            user who gives 1 or 3 demonstrations gives the same first one.
    """

    user: np.random.SeedSequence
    answers: np.random.SeedSequence
    learner: np.random.SeedSequence
    demonstrations: np.random.SeedSequence

    @classmethod
    def of_run(cls, seed: int) -> SeedTree:
        """The seeds of a ``dempref simulate`` run of seed ``seed``."""
        user, learner, answers = np.random.SeedSequence(seed).spawn(3)
        return cls(user, answers, learner, np.random.SeedSequence([seed, 1]))


def simulated_user(
    spec: LearnerSpec,
    d: int,
    seeds: SeedTree,
    *,
    weights: Any = None,
    random_delta: tuple[float, float] | None = None,
    beta: float | None = None,
) -> SimulatedUser:
    """A simulated user who answers by ``spec``'s choice model, beta and delta.

    Args:
        spec: the choice model, its ``beta`` and ``delta``.
        d: feature dimension.
        seeds: the run's seeds.
        weights: true weights ``(d,)``; default uniform on the unit sphere.
        random_delta: the user's delta is uniform on this range instead.
        beta: the user's own rationality (``math.inf``: noiseless) instead of ``spec``'s.
    """
    rng = np.random.default_rng(seeds.user)
    if weights is None:
        weights = unit_sphere(1, d, rng=rng)[0]
    else:
        weights = as_float_array("true_weights", weights, ndim=1, shape_hint="(d,)")
    if len(weights) != d:
        raise InputError(
            f"`true_weights` has {len(weights)} values but the query set has d = {d} features."
        )
    if random_delta is not None:
        spec = spec.replace(delta=float(rng.uniform(*random_delta)))
    return SimulatedUser(
        weights, spec.choice_model(), np.random.default_rng(seeds.answers), beta=beta
    )


def demonstrations(
    person: SimulatedUser,
    n: int,
    *,
    source: str,
    query_set: QuerySet,
    seed: np.random.SeedSequence,
    domain: str | None = None,
    cache_dir: Path | None = None,
) -> np.ndarray:
    """``n`` demonstrations ``(n, d)`` of ``person``: optimized trajectories of ``domain``,
    the person's best trajectories of the query set, or the authors' demonstrations.

    ``domain`` is a registry key (``"driver"``, or ``"driver@paper"`` for the authors'
    feature map). The authors' demonstrations need a domain with ``features="paper"``;
    they may hold fewer rows than ``n`` (Fetch's single recorded demonstration).
    Optimized and authors' demonstrations are cached on disk (in ``cache_dir``), keyed
    by the domain, the weights and the seed, because runs and experiments share users.
    """
    if source not in DEMO_SOURCES:
        raise InputError(f"`demo_source` must be one of {', '.join(DEMO_SOURCES)}; got {source!r}.")
    if source == "authors":
        return _authors_demos(domain, person.weights, n, seed, cache_dir)
    if not n:
        return np.zeros((0, query_set.d))
    if source == "best-in-set" or domain is None:
        trajectories = query_set.trajectory_features
        return trajectories[person.best_trajectories(trajectories, n)]
    # The children that seed.spawn(n) would give, without changing `seed`.
    children = [
        np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, i)) for i in range(n)
    ]
    return np.stack([_optimized_demo(domain, person.weights, c, cache_dir) for c in children])


def _optimized_demo(
    domain: str, weights: np.ndarray, seed: np.random.SeedSequence, cache_dir: Path | None
) -> np.ndarray:
    from dempref.domains import make
    from dempref.trajopt import budget_for, optimize_trajectory

    identity = [domain, np.round(weights, 12).tolist(), seed.entropy, list(seed.spawn_key)]
    key = hashlib.sha256(json.dumps(identity).encode()).hexdigest()[:24]
    path = (cache_dir or files.cache_dir()) / "demonstrations" / f"{domain}-{key}.npy"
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
    files.atomic_write(path, lambda tmp: np.save(tmp, features))
    return features


def _authors_demos(
    domain: str | None,
    weights: np.ndarray,
    n: int,
    seed: np.random.SeedSequence,
    cache_dir: Path | None,
) -> np.ndarray:
    from dempref.domains import domain_class, make
    from dempref.trajopt import authors_demonstrations

    if domain is None or domain_class(domain).authors_demos is None:
        raise InputError(
            f"the authors' demonstrations (demo source 'authors') exist for driver, "
            f"lunar_lander and fetch with their feature map (--domain-features paper); "
            f"got domain {domain!r}."
        )
    env = make(domain)
    if not n:
        return np.zeros((0, env.d))
    folder = (cache_dir or files.cache_dir()) / "demonstrations"

    def demonstrate(i: int, _: np.random.Generator) -> Any:
        from dempref.domains import AuthorsDemo

        child = np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, i))
        identity: list[Any] = ["authors", domain, np.round(weights, 12).tolist()]
        if env.authors_demos == "independent":  # the others do not use their seed
            identity += [child.entropy, list(child.spawn_key)]
        key = hashlib.sha256(json.dumps(identity).encode()).hexdigest()[:24]
        path = folder / f"{domain}-authors-{key}.npy"
        if path.is_file():
            return AuthorsDemo(np.load(path))
        demo = env.authors_demonstration(weights, rng=np.random.default_rng(child))
        folder.mkdir(parents=True, exist_ok=True)
        files.atomic_write(path, lambda tmp: np.save(tmp, demo.features))
        return demo

    try:
        return authors_demonstrations(env, weights, n, demonstrate=demonstrate).features
    finally:
        env.close()
