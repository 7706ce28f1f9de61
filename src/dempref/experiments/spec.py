"""What a sweep runs: its settings, and the independent runs it is made of."""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from dempref.core.belief import DEMO_LIKELIHOODS
from dempref.domains.base import FEATURE_MAPS, resolve_key
from dempref.learner_spec import REWARDS
from dempref.users import DEFAULT_BETA, check_user_beta
from dempref.util._checks import check_choice, check_nonnegative, check_positive_int
from dempref.util.parallel import BACKENDS

PROTOCOLS = ("authors", "paper", "ours")
"""The named protocols an experiment runs (:mod:`dempref.experiments.protocols`): what the
authors' code did, what the paper's text says, and our own stronger learners."""

PAPER_RUNS = 100
PAPER_QUERY_SET_SIZE = 500_000


@dataclass(frozen=True)
class Settings:
    """Settings of a sweep (the options of ``dempref experiment``).

    Attributes:
        runs: simulated users per (domain, variant); ``None``: the
            experiment's default (8).
        queries: queries per run; ``None``: the experiment's default.
        query_set_size: queries of each domain's discrete set.
        samples: belief samples ``M``.
        seed: seed of the whole sweep; run ``r`` of every variant of a
            domain gets the same user (true weights, demonstrations) from it.
        domains: domains to run; ``None``: the experiment's.
        jobs: worker processes (default: all cores).
        backend: ``"local"`` (processes) or ``"ray"``.
        address: address of an existing Ray cluster.
        cache_dir: where query sets are cached (default: dempref's cache).
        beta: the learners' model of the answers' rationality (also the simulated users'
            unless ``user_beta`` is given).
        user_beta: the simulated users' rationality (``math.inf``: always the better
            option); ``None``: ``beta``.
        domain_features: the domains' feature maps: ``"default"`` or ``"paper"`` (the
            authors' code's) for every domain, or ``(domain, name)`` pairs (domains not
            named use the default).
        query_set_caps: ``(domain, size)`` pairs: the most queries of a domain's set,
            where the sweep's size does not fit in its time budget.
        protocol: the named protocol these settings were made for (:data:`PROTOCOLS`), or
            ``None`` for settings given one by one.
        demo_likelihood: demonstration likelihood of the learners
            (``"normalized"`` or ``"paper"``) unless a variant sets it.
        beta_demo: ``beta_D`` unless a variant sets it; ``None``: the
            likelihood's default.
        reward: the learners' reward model, ``"linear"`` (default) or ``"gp"`` (with
            the GP's defaults); an experiment with a variant a GP reward cannot take
            is refused before it runs (:func:`dempref.experiments.common.check_variant`).
    """

    runs: int | None = None
    queries: int | None = None
    query_set_size: int = 20_000
    samples: int = 100
    seed: int = 0
    domains: tuple[str, ...] | None = None
    jobs: int | None = None
    backend: str = "local"
    address: str | None = None
    cache_dir: Path | None = None
    beta: float = DEFAULT_BETA
    demo_likelihood: str = "normalized"
    beta_demo: float | None = None
    reward: str = "linear"
    user_beta: float | None = None
    domain_features: str | tuple[tuple[str, str], ...] = "default"
    protocol: str | None = None
    query_set_caps: tuple[tuple[str, int], ...] = ()

    def __post_init__(self) -> None:
        if self.runs is not None:
            check_positive_int("runs", self.runs)
        if self.queries is not None:
            check_positive_int("queries", self.queries)
        check_positive_int("query_set_size", self.query_set_size)
        check_positive_int("samples", self.samples)
        check_positive_int("seed", self.seed, minimum=0)
        if self.jobs is not None:
            check_positive_int("jobs", self.jobs)
        check_choice("backend", self.backend, BACKENDS)
        check_nonnegative("beta", self.beta)
        check_choice("demo_likelihood", self.demo_likelihood, DEMO_LIKELIHOODS)
        if self.beta_demo is not None:
            check_nonnegative("beta_demo", self.beta_demo)
        check_choice("reward", self.reward, REWARDS)
        check_user_beta(self.user_beta)
        features = self.domain_features
        if isinstance(features, dict | list):
            features = tuple(sorted(dict(features).items()))
            object.__setattr__(self, "domain_features", features)
        for value in [features] if isinstance(features, str) else [v for _, v in features]:
            check_choice("domain_features", value, FEATURE_MAPS)
        if self.protocol is not None:
            check_choice("protocol", self.protocol, PROTOCOLS)

    def features_for(self, domain: str) -> str:
        """The feature map of ``domain`` in this sweep."""
        if isinstance(self.domain_features, str):
            return self.domain_features
        return dict(self.domain_features).get(domain, "default")

    def query_set_size_for(self, domain: str) -> int:
        """The size of ``domain``'s query set: the sweep's, or its cap if smaller."""
        cap = dict(self.query_set_caps).get(domain)
        return min(self.query_set_size, cap) if cap else self.query_set_size

    def domain_key(self, domain: str) -> str:
        """The registry key of ``domain`` with the sweep's feature map for it (``"driver"``
        or ``"driver@paper"``); raises :class:`~dempref.errors.InputError` for a domain
        without that map."""
        return resolve_key(domain, self.features_for(domain))

    def paper_scale(self, paper_runs: int = PAPER_RUNS) -> Settings:
        """The paper's numbers: ``paper_runs`` runs and 500,000-query sets."""
        return replace(self, runs=paper_runs, query_set_size=PAPER_QUERY_SET_SIZE)

    def describe(self) -> dict[str, Any]:
        """A JSON-ready dict of the settings (an infinite ``user_beta`` as ``"inf"``)."""

        def plain(value: Any) -> Any:
            if isinstance(value, Path) or (isinstance(value, float) and math.isinf(value)):
                return str(value)
            return value

        return {k: plain(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class RunSpec:
    """One independent run: a simulated user taught under one variant.

    Attributes:
        experiment: the experiment's name.
        domain: the domain.
        variant: the variant's label (as plotted).
        run: the user's number, 0-based.
        n_queries: queries to ask.
        options: the variant's settings, as sorted ``(key, value)`` pairs.
    """

    experiment: str
    domain: str
    variant: str
    run: int
    n_queries: int
    options: tuple[tuple[str, Any], ...] = field(default=())

    @property
    def option_dict(self) -> dict[str, Any]:
        """The variant's options as a dict."""
        return dict(self.options)

    @property
    def filename(self) -> str:
        """Where the run's rows are stored, relative to the sweep's folder."""
        slug = "".join(c if c.isalnum() else "-" for c in self.variant.lower()).strip("-")
        return f"runs/{self.experiment}/{self.domain}/{slug}/run-{self.run:04d}.json"

    def seeds(self, sweep_seed: int) -> list[np.random.SeedSequence]:
        """Independent seeds (user, answers, learner, demonstrations) of this run.

        They depend on the sweep's seed, the domain and the run number only,
        so every variant teaches the same users: comparisons are paired.
        """
        domain_key = zlib.crc32(self.domain.encode())
        return np.random.SeedSequence([sweep_seed, domain_key, self.run]).spawn(4)
