"""Named protocols: the same experiment as the authors' code ran it, as the paper's text
describes it, and with our own stronger learners.

A protocol fixes everything about an experiment but its variants: the simulated users
(their rationality and true weights), the learners' likelihoods, ``beta`` and ``beta_D``,
the domains' feature maps, where demonstrations and queries come from, and the scale
(runs, queries, query-set size). Each setting carries the place it comes from, so that a
report can say, line by line, why a number is what it is:

- ``authors``: what the authors' public code did, quirks included. Their DemPref code
  (github.com/malayandi/DemPrefCode, with its saved runs) ran the demonstrations
  experiment; their easy-questions code (github.com/Stanford-ILIAD/easy-active-learning,
  whose simulated users survive in its history) ran the information-gain experiments.
- ``paper``: what the paper's text says, where it differs from the code.
- ``ours``: our own learners at their strongest, on noisier users with random weights.

An experiment module declares ``PROTOCOLS`` (name -> :class:`Protocol`) and takes the
protocol's name in ``variants(protocol)``. A protocol that cannot be run (neither code
base holds the experiment) says why in ``unavailable``; the report states it instead.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

from dempref.errors import InputError
from dempref.experiments.spec import PAPER_QUERY_SET_SIZE, PROTOCOLS, Settings

SCALE_FIELDS = ("runs", "queries", "query_set_size")
"""Settings a protocol scales but a command line may override."""

MODEL_FIELDS = ("beta", "user_beta", "demo_likelihood", "beta_demo", "domain_features")
"""(Also the flags of :data:`dempref.cli.experiment.MODEL_FLAGS`.)"""
"""Settings a protocol fixes; giving them as well leaves the protocol (a custom sweep)."""


@dataclass(frozen=True)
class Source:
    """One setting of a protocol, its value, and where that value comes from."""

    setting: str
    value: str
    source: str


@dataclass(frozen=True)
class Scale:
    """How large a protocol's sweep is, at our default scale and at the paper's.

    Attributes:
        runs, queries, query_set_size: the default scale.
        paper_runs, paper_query_set_size: the paper's (or the authors') scale; the
            query-set size may be capped per domain by ``paper_set_cap`` where a
            500,000-query set does not fit in the time budget (the report says so).
        report_queries: the query counts the report's tables use.
    """

    runs: int = 16
    queries: int = 25
    query_set_size: int = 20_000
    paper_runs: int = 100
    paper_query_set_size: int = PAPER_QUERY_SET_SIZE
    paper_set_cap: Mapping[str, int] = field(default_factory=dict)

    @classmethod
    def fitted(cls, **kw: Any) -> Scale:
        """A scale whose paper-scale sets are :data:`FITTED_SET_SIZE` queries, capped at
        :data:`FITTED_SET_CAPS` for the simulators."""
        return cls(paper_query_set_size=FITTED_SET_SIZE, paper_set_cap=FITTED_SET_CAPS, **kw)

    report_queries: tuple[int, ...] = (0, 5, 10, 25)


@dataclass(frozen=True)
class Protocol:
    """A named protocol of one experiment.

    Attributes:
        name: ``"authors"``, ``"paper"`` or ``"ours"``.
        summary: one sentence on what it is.
        settings: values of :class:`~dempref.experiments.spec.Settings` fields
            (:data:`MODEL_FIELDS`) it fixes.
        options: options every variant gets (a variant's own options win): the
            learner (``query``, ``acquisition``, ``exclude_asked``, sampler settings),
            ``weights``, ``demo_source``, ``query_source``.
        scale: its default and paper scale.
        table: every setting with its value and source, for the report.
        quirks: what the protocol does that a reader of the paper would not expect.
        unavailable: why the protocol cannot be run, or ``None``.
        same_as: another protocol of the experiment this one coincides with (it is not
            run twice; the report says so), or ``None``.
    """

    name: str
    summary: str
    settings: Mapping[str, Any] = field(default_factory=dict)
    options: Mapping[str, Any] = field(default_factory=dict)
    scale: Scale = field(default_factory=Scale)
    table: tuple[Source, ...] = ()
    quirks: tuple[str, ...] = ()
    unavailable: str | None = None
    same_as: str | None = None

    def __post_init__(self) -> None:
        if self.name not in PROTOCOLS:
            raise InputError(f"a protocol is one of {', '.join(PROTOCOLS)}; got {self.name!r}.")
        unknown = sorted(set(self.settings) - set(MODEL_FIELDS))
        if unknown:
            raise InputError(f"protocol {self.name!r} sets unknown settings {unknown}.")
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))
        object.__setattr__(self, "options", MappingProxyType(dict(self.options)))

    def apply(
        self,
        base: Settings,
        *,
        explicit: frozenset[str] = frozenset(),
        paper_scale: bool = False,
    ) -> Settings:
        """``base`` under this protocol: its model settings, and its scale for the
        :data:`SCALE_FIELDS` not in ``explicit`` (given on the command line).

        Raises:
            InputError: the protocol cannot be run, or ``explicit`` names a model setting.
        """
        if self.unavailable or self.same_as:
            why = self.unavailable or f"it is the {self.same_as!r} protocol"
            raise InputError(f"the {self.name!r} protocol is not run on its own: {why}")
        fixed = sorted(set(explicit) & set(MODEL_FIELDS))
        if fixed:
            raise InputError(
                f"the {self.name!r} protocol fixes {', '.join(fixed)}; drop them, or run a "
                "custom sweep (--protocol custom) with your own settings."
            )
        scale = {
            "runs": self.scale.paper_runs if paper_scale else self.scale.runs,
            "queries": self.scale.queries,
            "query_set_size": (
                self.scale.paper_query_set_size if paper_scale else self.scale.query_set_size
            ),
        }
        chosen = {k: v for k, v in scale.items() if k not in explicit}
        if paper_scale and "query_set_size" not in explicit:
            chosen["query_set_caps"] = tuple(sorted(self.scale.paper_set_cap.items()))
        return replace(base, protocol=self.name, **dict(self.settings), **chosen)

    def describe(self) -> dict[str, Any]:
        """A JSON-ready dict of the protocol."""
        return {
            "name": self.name,
            "summary": self.summary,
            "settings": {k: _plain(v) for k, v in self.settings.items()},
            "options": {k: _plain(v) for k, v in self.options.items()},
            "table": [s.__dict__ for s in self.table],
            "quirks": list(self.quirks),
            "unavailable": self.unavailable,
            "same_as": self.same_as,
        }

    def markdown(self) -> str:
        """The protocol as the top of a report: what it is, each setting and its source."""
        lines = [f"**Protocol `{self.name}`**: {self.summary}", ""]
        if self.unavailable:
            return "\n".join([*lines, f"Not run: {self.unavailable}", ""])
        if self.same_as:
            return "\n".join(
                [
                    *lines,
                    f"The same runs as the [`{self.same_as}` protocol](../{self.same_as}/"
                    "report.md): every setting agrees, so they are not run twice.",
                    "",
                ]
            )
        if self.table:
            lines += ["| setting | value | source |", "|---|---|---|"]
            lines += [f"| {s.setting} | {s.value} | {s.source} |" for s in self.table]
            lines.append("")
        if self.quirks:
            lines += ["What this protocol does that the paper's text does not say:", ""]
            lines += [f"- {q}" for q in self.quirks]
            lines.append("")
        return "\n".join(lines)


def _plain(value: Any) -> Any:
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    if isinstance(value, tuple):
        return list(value)
    return value


def protocols_of(module: Any) -> dict[str, Protocol]:
    """The protocols an experiment module declares (``PROTOCOLS``); empty if it has none."""
    return dict(getattr(module, "PROTOCOLS", {}))


def protocol_of(module: Any, name: str) -> Protocol:
    """Protocol ``name`` of an experiment module.

    Raises:
        InputError: the experiment does not declare it.
    """
    declared = protocols_of(module)
    if name not in declared:
        raise InputError(
            f"experiment {module.NAME!r} has no {name!r} protocol; it has "
            f"{', '.join(declared) or 'none (run it as a custom sweep)'}."
        )
    return declared[name]


# ----- sources that several experiments share -------------------------------------------------

DP = "the authors' DemPref code (github.com/malayandi/DemPrefCode)"
"""Where the demonstrations experiment's code and saved runs are."""
EAL = "the authors' easy-questions code (github.com/Stanford-ILIAD/easy-active-learning)"
"""Where the information-gain experiments' code is (its simulated users in its history)."""
PAPER = "the paper's text"
OURS = "our choice"

FITTED_SET_SIZE = 100_000
"""The query-set size of our paper-scale runs. The paper's 500,000-query sets do not fit in
the time budget of a 2-core machine (an information-gain selection over 500,000 queries
takes about 0.3 s idle and 0.9 s busy, against 0.06 and 0.15 s over 100,000)."""

FITTED_SET_CAPS = {"tosser": 20_000, "fetch": 20_000, "lunar_lander": 20_000}
"""The simulators whose sets are smaller still at paper scale: their trajectories are
rolled out one by one (a 20,000-query Fetch set took 72 minutes of two busy cores)."""


EAL_LDS = {"lds": "paper"}
"""The easy-questions code's feature maps: its own LDS (one scalar input per step); its
Driver and Tosser are ours; its Fetch is not reproduced (see :data:`EAL_FETCH`)."""

EAL_FETCH = (
    "Fetch uses our feature map: the released easy-questions code averages the last "
    "step's four features (they are collinear), and its earlier version moved the arm "
    "with 7-D actions and had a fourth, movement feature."
)


def easy_authors(summary: str, *, runs: int = 30, queries: int = 25, **extra: Any) -> Protocol:
    """The easy-questions authors' protocol: softmax users and learner with beta = 1,
    delta = 1 for weak queries, true weights uniform on ``[0, 1)^d`` and normalized,
    queries that may be asked again, their LDS."""
    table = (
        Source(
            "simulated user",
            "softmax (strict) or weak model, β = 1, δ = 1 (weak)",
            f"{EAL}: `simulation_utils.py` at d28a6d8",
        ),
        Source(
            "true weights",
            "uniform on [0, 1)^d, normalized (positive orthant)",
            f"{EAL}: `demos.py` at d28a6d8",
        ),
        Source("learner", "the users' model, δ known", f"{EAL}: `sampling.py`"),
        Source(
            "features",
            "their LDS (one scalar input per step, steps 15–24 without "
            "input); Driver and Tosser as ours",
            f"{EAL}: `models.py`, `simulator.py`",
        ),
        Source(
            "query set",
            "random queries, each option's controls uniform in the bounds",
            f"{EAL}: `input_sampler.py`",
        ),
        Source("repeats", "a query may be asked again", f"{EAL}: `algos.py`"),
        Source(
            "sampler",
            "our Metropolis–Hastings on the same posterior (100 samples, one per chain)",
            f"{OURS}: theirs ran one chain from 0, σ = 0.1, thin 50",
        ),
    )
    return Protocol(
        "authors",
        summary,
        settings={"beta": 1.0, "domain_features": EAL_LDS},
        options={"weights": "orthant", "exclude_asked": False, **extra},
        scale=Scale.fitted(runs=runs, queries=queries, paper_runs=100),
        table=table,
        quirks=(
            "Every true weight vector lies in the positive orthant.",
            "A query may be asked again.",
            EAL_FETCH,
        ),
    )


def easy_paper(summary: str, *, runs: int = 30, queries: int = 25, **extra: Any) -> Protocol:
    """The paper's text for the easy-questions experiments: softmax users and learner
    (beta = 1, delta = 1), random true weights, a query asked at most once."""
    table = (
        Source(
            "simulated user",
            "softmax (strict) or weak model, β = 1, δ = 1 (weak)",
            f"{PAPER}: eqs. (1), (2) and 'δ = 1'",
        ),
        Source("true weights", "uniform on the unit sphere ('randomly generated')", PAPER),
        Source("learner", "the users' model", PAPER),
        Source(
            "features",
            "our feature maps (the paper's LDS features are its raw "
            "states; ours are scaled distances and speeds)",
            OURS,
        ),
        Source("query set", "random queries, each option's controls uniform in the bounds", PAPER),
        Source("repeats", "a query is asked at most once", OURS),
    )
    return Protocol(
        "paper",
        summary,
        settings={"beta": 1.0},
        options={"weights": "sphere", **extra},
        scale=Scale.fitted(runs=runs, queries=queries, paper_runs=100),
        table=table,
    )


def same_as_paper(summary: str) -> Protocol:
    """``ours`` where it coincides with ``paper``: where the paper is silent we already fill
    in our own choices."""
    return Protocol("ours", summary, same_as="paper")
