"""One description of a learner, used by the CLI, the experiments and the app.

A :class:`LearnerSpec` is frozen, JSON-round-trippable data: the reward model
(linear, or a Gaussian process and its settings), the choice model and its
parameters, the acquisition, the query cost, the demonstration likelihood, the
sampler, exclusion and batching. Its constraints are declared once, in
:data:`CONSTRAINTS` and :data:`RULES`, and checked when it is made, so every
front end reports a bad setting with the same message.

:meth:`LearnerSpec.parts` resolves a spec, once, into the :class:`LearnerParts` a
learner is assembled from, and :meth:`dempref.learner.Learner.from_spec` is the one
constructor of a learner from a spec (``make_learner`` is its other name). This module
does not import the learner: the learner imports it.

Front ends differ only in where the values come from: CLI flags, an experiment's
variant (``dataclasses.replace(spec, ...)``), or the JSON a session stored.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from dempref import learner_fields
from dempref.core.acquisition import ACQUISITIONS
from dempref.core.belief import (
    BETA_DEMO_MAX,
    BETA_MAX,
    DELTA_MAX,
    DEMO_LIKELIHOODS,
    LEARNABLE,
    SamplerSettings,
)
from dempref.core.choice import CHOICE_MODELS, ChoiceModel, make_choice_model, model_parameters
from dempref.core.stopping import COSTS, CostFunction, make_cost
from dempref.core.strategies import STRATEGY_NAMES, Strategy, query_strategy
from dempref.errors import InputError, InputTypeError
from dempref.queries.batch import BATCH_METHODS
from dempref.rewards import REWARDS, reward_class
from dempref.rewards.base import DEFAULT_NORMALIZER_SIZE, BeliefOptions, Reward
from dempref.rewards.gp import GPReward
from dempref.rewards.gp.features import MEDIAN
from dempref.rewards.gp.kernels import KERNELS
from dempref.rewards.linear import LINEAR_SAMPLER, MAX_CHAINS
from dempref.util._checks import MAX_RATIONALITY

__all__ = [  # REWARDS, MAX_CHAINS and LINEAR_SAMPLER live with the rewards
    "CONSTRAINTS",
    "FIELD_INFO",
    "LINEAR_SAMPLER",
    "MAX_CHAINS",
    "REWARDS",
    "RULES",
    "LearnerParts",
    "LearnerSpec",
    "describe_learner",
]

_GP_DEFAULTS = GPReward()


@dataclass(frozen=True)
class Constraint:
    """What one field accepts, and what to tell a person who gave something else."""

    check: Callable[[Any], bool]
    expected: str | Callable[[], str]
    """What it accepts in words; a function of nothing for a live registry's names."""

    def describe(self) -> str:
        """What the field accepts, in words (a registry's names as they are now)."""
        return self.expected if isinstance(self.expected, str) else self.expected()


def _number(low: float, high: float = math.inf, *, optional: bool = False) -> Constraint:
    def check(value: Any) -> bool:
        if value is None:
            return optional
        return (
            isinstance(value, int | float)
            and not isinstance(value, bool)
            and math.isfinite(value)
            and low <= value <= high
        )

    bound = f"a finite number >= {low:g}"
    if high != math.inf:
        bound = f"a number in [{low:g}, {high:g}]"
    return Constraint(check, bound + (" or null" if optional else ""))


def _integer(low: int, *, optional: bool = False) -> Constraint:
    def check(value: Any) -> bool:
        if value is None:
            return optional
        return isinstance(value, int | np.integer) and not isinstance(value, bool) and value >= low

    return Constraint(check, f"an integer >= {low}" + (" or null" if optional else ""))


def _one_of(options: Any, *, optional: bool = False) -> Constraint:
    """One of ``options``, which may be a live registry: asked when a value is checked."""

    def check(value: Any) -> bool:
        return (value is None and optional) or (isinstance(value, str) and value in options)

    return Constraint(check, lambda: "one of " + ", ".join(repr(n) for n in sorted(options)))


def _flag() -> Constraint:
    return Constraint(lambda value: isinstance(value, bool), "true or false")


def _subset(options: tuple[str, ...]) -> Constraint:
    def check(value: Any) -> bool:
        return isinstance(value, tuple) and all(v in options for v in value)

    return Constraint(check, "a list of names among " + ", ".join(repr(o) for o in options))


@dataclass(frozen=True)
class LearnerParts:
    """What a :class:`LearnerSpec` resolves into (:meth:`LearnerSpec.parts`): the objects a
    :class:`~dempref.learner.Learner` is assembled from, before they meet its query source.

    Attributes:
        strategy: how a query is chosen (:func:`~dempref.core.strategies.query_strategy`).
        reward: the reward model's description; the learner binds it to its source.
        sampler: the belief's sampler settings; ``None``: the bound reward's.
        belief: the belief's options (:class:`~dempref.rewards.base.BeliefOptions`).
        choice: the choice model of the answers.
        cost: the query cost, or ``None`` (no cost, no stopping rule).
        exclude_asked, batch_size, batch_method: as in the spec.
    """

    strategy: Strategy
    reward: Reward
    sampler: SamplerSettings | None
    belief: BeliefOptions
    choice: ChoiceModel
    cost: CostFunction | None
    exclude_asked: bool = True
    batch_size: int = 1
    batch_method: str = "greedy"


@dataclass(frozen=True)
class LearnerSpec:
    """Everything that decides how a learner learns (not what it learns from).

    Attributes:
        reward: the reward model (:data:`REWARDS`): ``"linear"`` (default) or ``"gp"``.
        gp_kernel: a GP reward's kernel (:data:`dempref.rewards.gp.kernels.KERNELS`).
        gp_features: ``D``, its random Fourier features (even).
        gp_lengthscale: its lengthscale in standardized feature units, or ``"median"``
            (the median distance between standardized trajectories).
        gp_signal: its signal scale, the prior standard deviation of a trajectory's reward.
        gp_seed: the seed of its random frequencies.
        gp_linear: the prior scale of a linear part added to it (0: none).
        choice: the choice model of the answers (:data:`~dempref.core.choice.CHOICE_MODELS`).
        beta: its rationality; for simulated runs also the user's.
        delta: the weak model's minimum perceivable difference.
        acquisition: how a query is chosen: an acquisition of
            :data:`~dempref.core.acquisition.ACQUISITIONS`, or ``"random"``
            (:data:`~dempref.core.strategies.STRATEGY_NAMES`).
        cost: epsilon of the query cost; ``None``: no cost, no stopping rule.
        cost_kind: ``"constant"`` or ``"interpretability"``.
        cost_scale: the interpretability cost's scale of the feature gaps.
        demo_likelihood: ``"inclusive"``, ``"normalized"`` or ``"paper"``.
        beta_demo: rationality of demonstrations; ``None``: the likelihood's default
            (:data:`dempref.core.belief.DEFAULT_BETA_DEMO`; for the inclusive likelihood,
            learned jointly with ``w``).
        demo_normalizer_size: trajectories a demonstration is compared with.
        learn: human-model parameters sampled with ``w`` (``"delta"``, ``"beta"``,
            ``"beta_demo"``).
        delta_max, beta_max, beta_demo_max: upper ends of their uniform priors.
        n_samples: belief samples kept.
        n_chains: sampler chains; ``None``: the reward's default (linear: the largest
            divisor of ``n_samples`` up to :data:`MAX_CHAINS`; GP: one chain per sample).
        burn_in, thin: steps of the sampler before the first kept sample and between
            kept samples; ``None``: the reward's default (linear: Metropolis–Hastings,
            :data:`LINEAR_SAMPLER`; GP: elliptical slice sampling warm-started from the
            previous samples, :data:`dempref.rewards.gp.GP_SAMPLER`).
        proposal_scale, adapt: the Metropolis–Hastings proposal (unused by a GP reward).
        exclude_asked: never ask the same query twice.
        batch_size: queries asked per belief update.
        batch_method: how a batch is picked (:data:`~dempref.queries.batch.BATCH_METHODS`).
    """

    reward: str = "linear"
    gp_kernel: str = _GP_DEFAULTS.kernel
    gp_features: int = _GP_DEFAULTS.n_features
    gp_lengthscale: float | str = MEDIAN
    gp_signal: float = _GP_DEFAULTS.signal
    gp_seed: int = _GP_DEFAULTS.seed
    gp_linear: float = _GP_DEFAULTS.linear
    choice: str = "weak"
    beta: float = 1.0
    delta: float = 1.0
    acquisition: str = "information"
    cost: float | None = None
    cost_kind: str = "constant"
    cost_scale: float | None = None
    demo_likelihood: str = DEMO_LIKELIHOODS[0]
    beta_demo: float | None = None
    demo_normalizer_size: int = DEFAULT_NORMALIZER_SIZE
    learn: tuple[str, ...] = ()
    delta_max: float = DELTA_MAX
    beta_max: float = BETA_MAX
    beta_demo_max: float = BETA_DEMO_MAX
    n_samples: int = 100
    n_chains: int | None = None
    burn_in: int | None = None
    thin: int | None = None
    proposal_scale: float = 0.1
    adapt: bool = True
    exclude_asked: bool = True
    batch_size: int = 1
    batch_method: str = "greedy"

    def __post_init__(self) -> None:
        if isinstance(self.learn, list):
            object.__setattr__(self, "learn", tuple(self.learn))
        for name, constraint in CONSTRAINTS.items():
            value = getattr(self, name)
            if not constraint.check(value):
                raise InputError(f"`{name}` must be {constraint.describe()}; got {value!r}.")
        for applies, message in RULES:
            if applies(self):
                raise InputError(message)
        problem = _reward_problem(self)
        if problem is not None:
            raise InputError(problem)

    # ----- what the spec builds ---------------------------------------------------------------
    def choice_model(self) -> ChoiceModel:
        """The choice model, with this spec's ``beta`` (and ``delta`` for weak queries)."""
        params = {"beta": self.beta}
        if "delta" in model_parameters(self.choice):
            params["delta"] = self.delta
        return make_choice_model(self.choice, **params)

    def strategy(self) -> Strategy:
        """How a query is chosen: the acquisition named by ``acquisition``, maximized, or a
        uniform pick for ``"random"`` (:func:`~dempref.core.strategies.query_strategy`)."""
        return query_strategy(self.acquisition)

    def cost_function(self, *, scale: float | None = None) -> CostFunction | None:
        """The query cost, or ``None`` without one; ``scale`` overrides ``cost_scale``."""
        if self.cost is None:
            return None
        scale = self.cost_scale if scale is None else scale
        return make_cost(self.cost_kind, self.cost, scale=scale)

    def reward_class(self) -> type[Reward]:
        """The class of the reward model named by ``reward`` (:data:`REWARDS`)."""
        return reward_class(self.reward)

    def reward_model(self) -> Reward:
        """What :class:`~dempref.learner.Learner` takes as ``reward``: the reward this spec
        describes (a :class:`~dempref.rewards.linear.LinearReward`, a
        :class:`~dempref.rewards.gp.GPReward` from the ``gp_*`` fields, ...)."""
        return self.reward_class().from_spec(self)

    def sampler(self) -> SamplerSettings:
        """The sampler's settings (the reward's defaults where a field is ``None``)."""
        reward = self.reward_class()
        defaults = reward.sampler_defaults
        return SamplerSettings(
            self.n_samples,
            defaults.burn_in if self.burn_in is None else self.burn_in,
            defaults.thin if self.thin is None else self.thin,
            self.n_chains or reward.default_chains(self.n_samples),
            self.proposal_scale,
            self.adapt,
        )

    def parts(self) -> LearnerParts:
        """This spec resolved, once, into the parts of a learner (what
        :meth:`dempref.learner.Learner.from_spec` assembles): the strategy, the reward,
        the sampler, the belief's options, the choice model and the cost, in the order of
        the layers they come from."""
        return LearnerParts(
            strategy=self.strategy(),
            reward=self.reward_model(),
            sampler=self.sampler(),
            belief=BeliefOptions(
                demo_likelihood=self.demo_likelihood,
                beta_demo=self.beta_demo,
                demo_normalizer_size=self.demo_normalizer_size,
                learn=self.learn,
                delta_max=self.delta_max,
                beta_max=self.beta_max,
                beta_demo_max=self.beta_demo_max,
            ),
            choice=self.choice_model(),
            cost=self.cost_function(),
            exclude_asked=self.exclude_asked,
            batch_size=self.batch_size,
            batch_method=self.batch_method,
        )

    # ----- as data ------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict of every field."""
        data = asdict(self)
        data["learn"] = list(self.learn)
        return data

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> LearnerSpec:
        """The spec a :meth:`to_json` dict (or part of one) describes; missing fields take
        their defaults, unknown ones are refused."""
        if not isinstance(data, Mapping):
            raise InputError(f"a learner specification is a JSON object; got {data!r}.")
        _refuse_unknown(data)
        values = dict(data)
        if isinstance(values.get("learn"), list):
            values["learn"] = tuple(values["learn"])
        return cls(**values)

    def replace(self, **changes: Any) -> LearnerSpec:
        """A copy with ``changes`` (checked like a new spec; unknown names are refused)."""
        _refuse_unknown(changes)
        return replace(self, **changes)


def _even(low: int) -> Constraint:
    integer = _integer(low)
    return Constraint(lambda v: integer.check(v) and v % 2 == 0, f"an even integer >= {low}")


def _positive() -> Constraint:
    return Constraint(lambda v: _number(0.0).check(v) and v > 0, "a finite number > 0")


CONSTRAINTS: dict[str, Constraint] = {
    "reward": Constraint(
        lambda v: isinstance(v, str) and v in REWARDS,
        lambda: "one of " + ", ".join(repr(n) for n in REWARDS),
    ),
    "gp_kernel": _one_of(KERNELS),
    "gp_features": _even(2),
    "gp_lengthscale": Constraint(
        lambda v: v == MEDIAN or _positive().check(v), f"a finite number > 0 or {MEDIAN!r}"
    ),
    "gp_signal": _positive(),
    "gp_seed": _integer(0),
    "gp_linear": _number(0.0),
    "choice": _one_of(CHOICE_MODELS),
    "beta": _number(0.0, MAX_RATIONALITY),
    "delta": _number(0.0, MAX_RATIONALITY),
    "acquisition": _one_of(STRATEGY_NAMES),
    "cost": _number(0.0, optional=True),
    "cost_kind": _one_of(COSTS),
    "cost_scale": Constraint(
        lambda v: v is None or (_number(0.0).check(v) and v > 0), "a finite number > 0 or null"
    ),
    "demo_likelihood": _one_of(DEMO_LIKELIHOODS),
    "beta_demo": _number(0.0, MAX_RATIONALITY, optional=True),
    "demo_normalizer_size": _integer(1),
    "learn": _subset(LEARNABLE),
    "delta_max": Constraint(lambda v: _number(0.0).check(v) and v > 0, "a finite number > 0"),
    "beta_max": Constraint(lambda v: _number(0.0).check(v) and v > 0, "a finite number > 0"),
    "beta_demo_max": Constraint(lambda v: _number(0.0).check(v) and v > 0, "a finite number > 0"),
    "n_samples": _integer(1),
    "n_chains": _integer(1, optional=True),
    "burn_in": _integer(0, optional=True),
    "thin": _integer(1, optional=True),
    "proposal_scale": Constraint(lambda v: _number(0.0).check(v) and v > 0, "a finite number > 0"),
    "adapt": _flag(),
    "exclude_asked": _flag(),
    "batch_size": _integer(1),
    "batch_method": _one_of(BATCH_METHODS),
}
"""What each field accepts, checked when a spec is made."""

FIELD_INFO = learner_fields.FIELD_INFO
"""How the front ends present each field: its help text, flag and former flags, one row per
field in :mod:`dempref.learner_fields` (written without NumPy, for ``dempref --help``)."""

GP_FIELDS = GPReward.spec_fields
"""The fields that only a GP reward reads."""


def _reward_problem(spec: LearnerSpec) -> str | None:
    """What in ``spec`` its reward cannot take, with the fix; ``None`` if nothing. The
    rules follow from the capabilities declared on the reward classes."""
    reward = spec.reward_class()
    why = reward.refusals
    for name in REWARDS:
        other = REWARDS[name]
        if other is not reward and any(
            getattr(spec, f) != _DEFAULTS_BY_FIELD[f] for f in other.spec_fields
        ):
            return (
                f"the {', '.join(f'`{f}`' for f in other.spec_fields)} settings describe "
                f"{other.title}; set reward={name!r} or drop them."
            )
    refused = [n for n in spec.learn if n not in reward.learnable]
    if refused:
        return (
            why.get("learnable", f"{reward.title}'s belief does not learn {refused!r}")
            + "; drop them from `learn` (only "
            + ", ".join(repr(n) for n in reward.learnable)
            + " can be learned) or use reward='linear'."
        )
    if spec.demo_likelihood not in reward.demo_likelihoods:
        return (
            why.get("demo_likelihoods", f"{reward.title} refuses demo_likelihood")
            + f"; use demo_likelihood={reward.demo_likelihoods[0]!r}"
            + "".join(f" (or {n!r})" for n in reward.demo_likelihoods[1:])
            + " or reward='linear'."
        )
    if spec.cost is not None and spec.cost_kind not in reward.costs:
        return (
            why.get("costs", f"{reward.title} refuses cost_kind={spec.cost_kind!r}")
            + f"; use cost_kind={reward.costs[0]!r} or reward='linear'."
        )
    if spec.batch_method in reward.refused_batch_methods:
        return (
            why.get("refused_batch_methods", f"{reward.title} refuses {spec.batch_method}")
            + "; use greedy, medoids, dpp or successive-elimination."
        )
    return None


RULES: tuple[tuple[Callable[[LearnerSpec], bool], str], ...] = (
    (
        # what a model can learn is its own declaration (ChoiceModel.learnable)
        lambda s: "delta" in s.learn and "delta" not in CHOICE_MODELS[s.choice].learnable,
        "`learn` names 'delta', which only weak queries (with About Equal) have; "
        "use choice='weak' or drop 'delta' from `learn`.",
    ),
    (
        lambda s: "beta_demo" in s.learn and s.demo_likelihood == "paper",
        "`learn` names 'beta_demo', which the paper's demonstration term cannot learn (it "
        "grows without bound in beta_D); use demo_likelihood='inclusive' or drop "
        "'beta_demo' from `learn`.",
    ),
    (
        lambda s: len(set(s.learn)) != len(s.learn),
        "`learn` names a parameter twice; name each at most once.",
    ),
    (
        lambda s: s.cost_scale is not None and s.cost_kind != "interpretability",
        "`cost_scale` scales the interpretability cost's feature gaps; "
        "set cost_kind='interpretability' or drop `cost_scale`.",
    ),
    (
        lambda s: s.n_chains is not None and s.n_samples % s.n_chains != 0,
        "`n_samples` must be a multiple of `n_chains`; drop `n_chains` to use the largest "
        "divisor of `n_samples` up to 100.",
    ),
)
"""Settings that are valid alone but not together, with the fix."""

FIELDS = frozenset(f.name for f in fields(LearnerSpec))
_DEFAULTS_BY_FIELD = {f.name: f.default for f in fields(LearnerSpec)}


def _refuse_unknown(names: Any) -> None:
    unknown = sorted(set(names) - FIELDS)
    if unknown:
        raise InputError(
            f"unknown learner setting(s) {', '.join(map(repr, unknown))}; expected some of "
            + ", ".join(sorted(FIELDS))
            + "."
        )


# ----- the deprecated keyword form of the learner ----------------------------------------------
def describe_learner(
    *,
    choice: Any,
    acquisition: Any,
    cost: Any,
    reward: Any,
    sampler: Any,
    **settings: Any,
) -> tuple[LearnerSpec, dict[str, Any]]:
    """The spec that describes a learner given by objects (the deprecated keyword form of
    :class:`~dempref.learner.Learner`), and the parts it cannot describe, which replace
    the spec's in its :meth:`LearnerSpec.parts`.

    An object is described when the spec's resolution gives it back equal: a registered
    choice model by its name, ``beta`` and ``delta``; an acquisition by its registered name;
    a constant or interpretability cost by ``cost``, ``cost_kind`` and ``cost_scale``; a
    reward of the registry by its ``spec_values()``; sampler settings by their fields. Any
    other object (an unregistered choice model, a custom acquisition) is kept as a part.

    Args:
        choice, acquisition, cost, reward, sampler: the objects (or names) given.
        settings: spec fields as given (``learn``, ``beta_demo``, ``batch_size``, ...);
            ``delta_max`` or ``beta_max`` ``None`` is the bound the choice model declares.

    Raises:
        InputError: a setting the spec refuses (the spec's message).
        InputTypeError: ``choice`` is no choice model, or ``sampler`` is neither ``None``
            nor sampler settings.
    """
    overrides: dict[str, Any] = {}
    values: dict[str, Any] = {}

    described = _choice_fields(choice)
    if described is None:
        overrides["choice"] = _checked_choice(choice)
    values.update(described or {})

    if isinstance(acquisition, str):
        values["acquisition"] = acquisition
    else:
        name = getattr(acquisition, "name", None)
        if isinstance(name, str) and name in ACQUISITIONS and ACQUISITIONS[name] == acquisition:
            values["acquisition"] = name
        else:
            overrides["strategy"] = query_strategy(acquisition)

    if cost is not None:
        described = _cost_fields(cost)
        if described is None:
            overrides["cost"] = cost
        values.update(described or {})

    reward_fields = _reward_fields(reward)
    if reward_fields is None:
        overrides["reward"] = reward
        overrides["sampler"] = sampler  # None: the bound reward's own
    else:
        values.update(reward_fields)
        described = _sampler_fields(sampler, reward_fields)
        if described is None:
            overrides["sampler"] = sampler
        values.update(described or {})
    if overrides.get("sampler") is not None and not isinstance(sampler, SamplerSettings):
        raise InputTypeError(
            "`sampler` must be None (the reward's default) or a "
            f"dempref.core.belief.SamplerSettings; got {type(sampler).__name__} {sampler!r}."
        )

    learnable = getattr(choice, "learnable", None)
    for name, default in (("delta_max", DELTA_MAX), ("beta_max", BETA_MAX)):
        if name in settings and settings[name] is None:
            bound = learnable.get(name[: -len("_max")]) if isinstance(learnable, Mapping) else None
            settings[name] = default if bound is None else bound
    values.update({name: _plain(value) for name, value in settings.items()})
    _refuse_unknown(values)
    return LearnerSpec(**values), overrides


def _checked_choice(choice: Any) -> ChoiceModel:
    """``choice`` if it is a choice model; else a refusal that says how to make one (it
    would fail deep inside with an AttributeError)."""
    if isinstance(choice, str) or not all(
        hasattr(choice, name) for name in ("log_probs", "check_options", "n_answers", "name")
    ):
        raise InputTypeError(
            "`choice` must be a choice model such as dempref.core.choice.Weak() or Strict(); got "
            f"{type(choice).__name__} {choice!r}. Make one by name with "
            "dempref.core.choice.make_choice_model('weak')."
        )
    return choice


def _plain(value: Any) -> Any:
    """A NumPy scalar as the Python number a spec takes (other values as they are)."""
    return value.item() if isinstance(value, np.generic) else value


def _round_trip(values: dict[str, Any], resolve: Callable[[LearnerSpec], Any], given: Any) -> bool:
    """Whether the spec of ``values`` resolves to ``given`` (a refused field: no)."""
    try:
        return bool(resolve(LearnerSpec(**values)) == given)
    except (TypeError, ValueError):  # InputError is a ValueError
        return False


def _choice_fields(choice: Any) -> dict[str, Any] | None:
    name = getattr(choice, "name", None)
    if not (isinstance(name, str) and name in CHOICE_MODELS):
        return None
    if type(choice) is not CHOICE_MODELS[name]:
        return None
    parameters = model_parameters(name)
    if not set(parameters) <= {"beta", "delta"}:
        return None
    described = {"choice": name, **{p: _plain(getattr(choice, p)) for p in parameters}}
    return described if _round_trip(described, LearnerSpec.choice_model, choice) else None


def _cost_fields(cost: Any) -> dict[str, Any] | None:
    kind = next((k for k, c in COSTS.items() if type(cost) is c), None)
    if kind is None:
        return None
    described = {
        "cost": _plain(cost.epsilon),
        "cost_kind": kind,
        "cost_scale": _plain(cost.scale) if kind == "interpretability" else None,
    }
    return described if _round_trip(described, LearnerSpec.cost_function, cost) else None


def _reward_fields(reward: Any) -> dict[str, Any] | None:
    name = getattr(reward, "name", None)
    spec_values = getattr(reward, "spec_values", None)
    if spec_values is None or not isinstance(name, str) or name not in REWARDS:
        return None
    if REWARDS[name] is not type(reward):
        return None
    described = {"reward": name, **{k: _plain(v) for k, v in spec_values().items()}}
    return described if _round_trip(described, LearnerSpec.reward_model, reward) else None


def _sampler_fields(sampler: Any, reward_fields: dict[str, Any]) -> dict[str, Any] | None:
    if sampler is None:
        return {}
    if not isinstance(sampler, SamplerSettings):
        return None
    described = {
        "n_samples": sampler.n_samples,
        "burn_in": sampler.burn_in,
        "thin": sampler.thin,
        "n_chains": sampler.n_chains,
        "proposal_scale": sampler.proposal_scale,
        "adapt": sampler.adapt,
    }
    described = {k: _plain(v) for k, v in described.items()}
    everything = {**reward_fields, **described}
    return described if _round_trip(everything, LearnerSpec.sampler, sampler) else None
