"""The learner configuration of a session: defaults, request model, checks, the learner.

A session's configuration is a JSON dict (stored with the session, replayed
after a restart). This module is the only place that knows its fields: their
defaults (:func:`default_config`), the HTTP body that asks for one
(:class:`SessionRequest`, whose learner settings are made from the spec's metadata,
:data:`~dempref.learner_spec.FIELD_INFO`), the checks that complete and validate a request
(:func:`check_config`), and the construction of the session's
:class:`~dempref.learner.Learner` from it (:func:`new_learner`).
"""

from __future__ import annotations

import math
import re
import secrets
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    AliasChoices,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    create_model,
)

from dempref.app.errors import BadRequest, NotFound
from dempref.app.facts import UPLOAD_PREFIX, default_cost, domain_facts, offered_domains
from dempref.app.preparation import query_stages
from dempref.app.store import Store
from dempref.core.belief import DEMO_LIKELIHOODS, LEARNABLE
from dempref.core.choice import CHOICE_MODELS, make_choice_model
from dempref.core.stopping import COSTS
from dempref.core.strategies import STRATEGY_NAMES
from dempref.errors import InputError
from dempref.learner import Learner
from dempref.learner_spec import FIELD_INFO, REWARDS, LearnerSpec
from dempref.queries.batch import BATCH_METHODS
from dempref.queries.sets import QuerySet
from dempref.ranges import RANGES
from dempref.rewards.gp.kernels import KERNELS
from dempref.util.registry import LiveNames

_PAGE_ANSWERS = (0, 1, "about_equal")
"""The answers the question page has buttons for: A, B and About Equal."""


def _answered_by_buttons(name: str) -> bool:
    """Whether a person answers the model's two-option queries by the page's buttons (an
    option, or About Equal); a ranking or a graded answer is not such an answer."""
    model = make_choice_model(name)
    if getattr(model, "same_question_as", None) is not None:
        return False  # the same question as another model: that one is offered
    return all(type(v) in (int, str) and v in _PAGE_ANSWERS for v in model.answer_values(2))


def query_types() -> tuple[str, ...]:
    """The choice models a session offers now: those of the library's registry (plugins
    included) answered by a button (a model that asks the same question as another is
    offered as that one)."""
    return tuple(name for name in CHOICE_MODELS if _answered_by_buttons(name))


QUERY_TYPES = LiveNames(query_types)
"""The choice models a session offers (a live view of :func:`query_types`)."""
ACQUISITION_NAMES = STRATEGY_NAMES
"""How a session may choose its questions: every acquisition of the library's (a live
view: plugins included), or random."""


def live_choice(field: str, names: Callable[[], Sequence[str]]) -> Any:
    """A request field naming one of ``names()`` as they are when the request comes (a
    live registry's): checked by a validator, listed as an ``enum`` in the schema."""

    def check(value: str) -> str:
        allowed = tuple(names())
        if value not in allowed:
            raise ValueError(
                f"`{field}` must be one of {', '.join(map(repr, sorted(allowed)))}; got {value!r}"
            )
        return value

    def schema(json_schema: dict[str, Any]) -> None:
        json_schema["enum"] = list(names())

    return Annotated[str, AfterValidator(check), Field(json_schema_extra=schema)]


QueryType = live_choice("query_type", query_types)
Acquisition = live_choice("acquisition", lambda: tuple(STRATEGY_NAMES))
DemoLikelihood = Literal[DEMO_LIKELIHOODS]  # type: ignore[valid-type]


class Strict(BaseModel):
    """Request bodies: no unknown fields, no type coercion, no NaN or infinity."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


def integral(value: Any) -> Any:
    """A whole float (``53.0``, which JSON Schema counts as an integer) as an int; a bool
    is refused (``true`` is no answer and no count)."""
    if isinstance(value, bool):
        raise ValueError("expected an integer, not true or false")
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    return value


Integer = Annotated[int, BeforeValidator(integral)]
"""An integer of a request body: an int, or a float with no fraction (JSON's ``53.0``);
never a string or a bool."""


def domain_pattern() -> str:
    """The names a request's ``domain`` may take: an offered domain or ``upload:<set id>``."""
    return "^(?:" + "|".join(offered_domains()) + ")$|^" + UPLOAD_PREFIX + "[0-9a-f]{16}$"


DOMAIN_DESCRIPTION = "an offered domain, or 'upload:<set id>' of an uploaded trajectory set"


def _check_domain(value: str) -> str:
    if not re.fullmatch(domain_pattern(), value):
        raise ValueError(
            f"`domain` must be one of {', '.join(offered_domains())} or 'upload:<set id>'; "
            f"got {value!r}"
        )
    return value


def _domain_schema(json_schema: dict[str, Any]) -> None:
    json_schema["pattern"] = domain_pattern()


DomainName = Annotated[
    str,
    Field(max_length=80, description=DOMAIN_DESCRIPTION, json_schema_extra=_domain_schema),
    AfterValidator(_check_domain),
]
"""A request's ``domain``: a registered domain as the registry is when the request comes
(a domain registered after import, or by a plugin, included), or an uploaded set."""

GP_RULES = {
    "if": {"properties": {"reward": {"const": "gp"}}, "required": ["reward"]},
    "then": {
        "properties": {
            "cost_kind": {"const": "constant"},
            "demo_likelihood": {"const": "normalized"},
        }
    },
}
"""What a GP reward needs of a session request, in the schema (JSON Schema ``if``/``then``):
a constant query cost and the normalized demonstration likelihood."""


APP_FIELDS = (
    "choice",
    "acquisition",
    "cost",
    "cost_kind",
    "demo_likelihood",
    "beta_demo",
    "reward",
)
"""The learner's settings a session request may give (:class:`~dempref.learner_spec.LearnerSpec`
fields; the others keep the spec's defaults)."""

APP_ALIASES = {"choice": "query_type"}
"""Former names of request fields, still accepted (the page's form says ``query_type``)."""

APP_DEFAULTS = {"cost": ("the domain's tuned value", None)}
"""Where a session's default is not the spec's: the default in words, and its value."""

_OFFERED = {"choice": QUERY_TYPES, "acquisition": STRATEGY_NAMES}
"""Fields whose names a session offers now (a live registry, or part of one)."""

_REGISTRIES: dict[str, Any] = {
    "rewards": REWARDS,
    "kernels": KERNELS,
    "choice_models": CHOICE_MODELS,
    "acquisitions": STRATEGY_NAMES,
    "costs": COSTS,
    "demo_likelihoods": DEMO_LIKELIHOODS,
    "learnable": LEARNABLE,
    "batch_methods": BATCH_METHODS,
}
"""The library's registry each :data:`~dempref.learner_fields.FieldInfo.choices` names."""


def request_field(name: str) -> tuple[Any, Any]:
    """The ``(annotation, Field)`` of spec field ``name`` in a session request, from the
    spec's metadata (:data:`~dempref.learner_spec.FIELD_INFO`): its description, its default,
    and what it accepts (a number of its declared range, or a name of its registry as the
    registry is when the request comes)."""
    info = FIELD_INFO[name]
    words, default = APP_DEFAULTS.get(name, (info.default, getattr(_SPEC_DEFAULTS, name)))
    extra: dict[str, Any] = {"description": f"{info.help} (default {words})"}
    if name in APP_ALIASES:
        extra["validation_alias"] = AliasChoices(name, APP_ALIASES[name])
    optional = default is None
    if info.switch:
        annotation: Any = bool
    elif info.choices is not None and not info.many:
        names = _OFFERED.get(name, _REGISTRIES[info.choices])
        annotation = live_choice(name, lambda names=names: tuple(names))
    elif info.range is not None:
        entry = RANGES[info.range]
        annotation = Integer if entry.integer else float
        extra["gt" if entry.above else "ge"] = entry.low
        extra["le"] = entry.high
        if info.words:
            annotation = annotation | Literal[info.words]  # type: ignore[valid-type]
    else:
        annotation = list[str]
    return (annotation | None if optional else annotation), Field(default, **extra)


_SPEC_DEFAULTS = LearnerSpec()


class _SessionRequest(Strict):
    model_config = ConfigDict(
        extra="forbid", strict=True, allow_inf_nan=False, json_schema_extra=GP_RULES
    )


SessionRequest = create_model(
    "SessionRequest",
    __base__=_SessionRequest,
    __doc__="A new session.",
    domain=(DomainName, "driver"),
    max_queries=(
        Integer,
        Field(20, ge=1, le=500, description="the question budget: questions asked at most"),
    ),
    **{name: request_field(name) for name in APP_FIELDS},
)
"""The body of a new session: its domain, its question budget and the learner's settings
of :data:`APP_FIELDS`, each made from the spec's metadata (``/openapi.json`` lists them
with their descriptions)."""


def default_config() -> dict[str, Any]:
    """Defaults of a session's configuration."""
    return {
        "domain": "driver",
        "choice": "weak",
        "acquisition": "information",
        "cost": None,  # the domain's default_cost for the reward
        "cost_kind": "constant",
        "max_queries": 20,
        "demo_likelihood": DEMO_LIKELIHOODS[0],
        "beta_demo": None,
        "reward": "linear",
        "n_samples": 100,
    }


@dataclass(frozen=True)
class Offer:
    """What new sessions of a server may use, and the query sets they get.

    Attributes:
        domains: the domains new sessions may use.
        n_queries: size of a domain's generated query set (slow domains: at most this
            many pairs of their trajectories).
        sim_queries: slow domains (``Domain.speed == "slow"``, whose rollouts step a
            simulator) simulate ``2 * sim_queries`` trajectories, in stages
            (:func:`~dempref.app.preparation.query_stages`).
        query_seed: seed of the generated query sets.
    """

    domains: tuple[str, ...]
    n_queries: int = 100_000
    sim_queries: int = 2000
    query_seed: int = 0


def check_config(request: dict[str, Any], offer: Offer, store: Store) -> dict[str, Any]:
    """A complete, validated configuration from a (partial) request.

    Args:
        request: fields of :func:`default_config`; None or missing takes the default.
        offer: the server's domains and query-set sizes.
        store: the app's store (uploaded trajectory sets).

    Raises:
        BadRequest: a field names something the server does not offer.
    """
    config = default_config()
    config.update({k: v for k, v in request.items() if v is not None})
    for name, former in APP_ALIASES.items():  # a request in the former names
        if former in config:
            config[name] = config.pop(former)
    domain = config["domain"]
    if domain.startswith(UPLOAD_PREFIX):
        if store.trajectory_set(domain[len(UPLOAD_PREFIX) :]) is None:
            raise NotFound(f"`domain` {domain!r}: no such uploaded trajectory set.")
    elif domain not in offer.domains:
        raise BadRequest(
            f"`domain` must be one of {', '.join(offer.domains)} or 'upload:<set id>'; "
            f"got {domain!r}."
        )
    for key, table in (
        ("choice", QUERY_TYPES),
        ("acquisition", STRATEGY_NAMES),
        ("cost_kind", COSTS),
        ("demo_likelihood", DEMO_LIKELIHOODS),
        ("reward", REWARDS),
    ):
        if config[key] not in table:
            raise BadRequest(
                f"`{key}` must be one of {', '.join(sorted(table))}; got {config[key]!r}."
            )
    if config["cost"] is None:
        config["cost"] = default_cost(domain, config["reward"])
    try:
        config["learner"] = learner_spec(config).to_json()
    except InputError as exc:
        raise BadRequest(str(exc)) from None
    fast = domain.startswith(UPLOAD_PREFIX) or domain_facts(domain).speed == "fast"
    if fast:
        config.setdefault("n_queries", offer.n_queries)
    elif "n_queries" not in config:
        # A simulator's candidates grow in stages: a session starts on the first
        # (dempref.app.resources). Sessions stored before stages have one set of
        # n_queries independent queries, and keep it.
        config["stages"] = query_stages(
            offer.n_queries,
            offer.sim_queries,
            rollout_seconds=domain_facts(domain).rollout_seconds,
        )
        config["n_queries"] = config["stages"][-1]["queries"]
    config.setdefault("query_seed", offer.query_seed)
    config.setdefault("seed", secrets.randbelow(2**31))
    return config


LEGACY_CHAINS = {"linear": 25}
"""Sampler chains of a session stored before specifications, by its reward (a GP reward
had one chain per sample, its default)."""


def learner_spec(config: dict[str, Any]) -> LearnerSpec:
    """The learner specification of a session: the one it stored (``config["learner"]``),
    or, for a session stored before specifications, the one its fields describe."""
    if "learner" in config:
        return LearnerSpec.from_json(config["learner"])
    reward = config.get("reward", "linear")
    return LearnerSpec(
        reward=reward,
        choice=config.get("choice", config.get("query_type")),
        acquisition=config["acquisition"],
        cost=float(config["cost"]),
        cost_kind=config["cost_kind"],
        # A person's demonstration is compared with the trajectories of the session's
        # query set. Sessions stored before the choice existed replay with the paper's form.
        demo_likelihood=config.get("demo_likelihood", "paper"),
        beta_demo=None if config["beta_demo"] is None else float(config["beta_demo"]),
        n_samples=int(config["n_samples"]),
        n_chains=LEGACY_CHAINS.get(reward),  # None: the reward's default
    )


def new_learner(config: dict[str, Any], query_set: QuerySet, *, n_threads: int | None) -> Learner:
    """The learner of a session with ``config`` over its query set, before any event.

    Args:
        config: a configuration from :func:`check_config` (or stored by one).
        query_set: the session's query set.
        n_threads: threads one query selection may use (None: the learner's default).
    """
    return Learner.from_spec(
        learner_spec(config),
        query_set,
        np.random.default_rng([config["seed"], 0]),
        n_threads=n_threads,
    )
