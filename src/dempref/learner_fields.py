"""What each field of a :class:`~dempref.learner_spec.LearnerSpec` means, and how the front
ends name it: one row per field, read by the CLI's flags and the app's request schema.

:data:`FIELD_INFO` is the one declaration of a field's help text, its flag, how the
command line reads it and the flags it replaced. It is written without NumPy (and the
engine) so that ``dempref --help`` can read it; :mod:`dempref.learner_spec` holds the
field's name, default, constraint and rules, and ``tests/test_learner_fields.py`` keeps
the two tables over the same names. A field added to the spec adds its row here, and
every command that takes the spec's settings offers it with no other edit.

Names of one concept, across the CLI, the spec's JSON and the app (also in
``docs/quickstart.md``):

- the choice model is ``--choice`` / ``choice`` (``--query`` and the app's ``query_type``
  are its former names);
- the question budget is ``--max-queries`` / ``max_queries`` (``simulate --queries``,
  ``experiment --queries``);
- the size of a query set is ``--query-set-size`` (``ask --queries``, ``serve --queries``).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FIELD_INFO", "GROUPS", "Alias", "FieldInfo"]


@dataclass(frozen=True)
class Alias:
    """A former flag of a field, accepted for one release with a deprecation warning.

    Attributes:
        flag: the former flag (``--query``).
        value: for a former flag that took no value and stood for one (``--learn-delta``
            for ``--learn delta``): that value; ``None`` for a flag that takes the same
            value as the new one.
    """

    flag: str
    value: str | None = None


@dataclass(frozen=True)
class FieldInfo:
    """How the front ends present one field of the spec.

    Attributes:
        help: what the field is, in words, for ``--help`` and the request schema.
        group: the part of the learner it belongs to (a key of :data:`GROUPS`); a command
            takes the fields of the groups it uses.
        default: the spec's default in words, for ``--help`` (a test holds it to the
            spec's default).
        flag: its flag; ``""``: ``--`` and the field's name with dashes.
        metavar: the placeholder of its value in ``--help``.
        range: for a number, its row of :data:`dempref.ranges.RANGES`.
        choices: for a name (or, with ``many``, a list of names), the registry it is one
            of (a key of :data:`dempref.cli._names.CHOICES`).
        words: words a number field also takes (``median``).
        many: a comma-separated list of names of ``choices``.
        switch: true or false, as ``--flag`` / ``--no-flag``.
        aliases: its former flags (:class:`Alias`).
    """

    help: str
    group: str
    default: str
    flag: str = ""
    metavar: str | None = None
    range: str | None = None
    choices: str | None = None
    words: tuple[str, ...] = ()
    many: bool = False
    switch: bool = False
    aliases: tuple[Alias, ...] = ()


GROUPS = {
    "reward": "reward model",
    "choice": "choice model of the answers",
    "acquisition": "how a query is chosen, and its cost",
    "demonstrations": "demonstrations",
    "learned": "human-model parameters learned with the weights",
    "sampler": "belief sampler",
    "batch": "batch queries",
}
"""The parts of a learner, as ``--help`` titles them."""

FIELD_INFO: dict[str, FieldInfo] = {
    "reward": FieldInfo(
        "the reward model: linear, w . Phi on the unit ball; gp, a Gaussian-process reward "
        "over standardized features (random Fourier features)",
        "reward",
        "linear",
        choices="rewards",
    ),
    "gp_kernel": FieldInfo("a GP reward's kernel", "reward", "rbf", choices="kernels"),
    "gp_features": FieldInfo(
        "a GP reward's random Fourier features, even",
        "reward",
        "200",
        metavar="D",
        range="gp_features",
    ),  # fmt: skip
    "gp_lengthscale": FieldInfo(
        "a GP reward's lengthscale, in standardized feature units, or 'median' (the median "
        "distance between standardized trajectories)",
        "reward",
        "median",
        metavar="L",
        range="gp_scale",
        words=("median",),
    ),
    "gp_signal": FieldInfo(
        "a GP reward's signal scale: the prior standard deviation of a trajectory's reward",
        "reward",
        "1",
        metavar="S",
        range="gp_scale",
    ),
    "gp_seed": FieldInfo(
        "the seed of a GP reward's random frequencies", "reward", "0", metavar="S", range="seed"
    ),
    "gp_linear": FieldInfo(
        "the prior scale of a linear part added to a GP reward (0: none)",
        "reward",
        "0",
        metavar="S",
        range="gp_linear",
    ),
    "choice": FieldInfo(
        "the choice model of the answers: strict (pick one), weak (with About Equal), rank "
        "(full ranking), ...",
        "choice",
        "weak",
        choices="choice_models",
        aliases=(Alias("--query"),),
    ),
    "beta": FieldInfo(
        "rationality in the learner's model of the answers (1 is the paper's choice model)",
        "choice",
        "1",
        metavar="B",
        range="beta",
    ),
    "delta": FieldInfo(
        "the minimum perceivable difference of weak queries",
        "choice",
        "1",
        metavar="D",
        range="delta",
    ),
    "acquisition": FieldInfo(
        "how a query is chosen: an acquisition function, or random",
        "acquisition",
        "information",
        choices="acquisitions",
    ),
    "cost": FieldInfo(
        "epsilon of the query cost, in bits; with information gain the learner stops when no "
        "query is worth its cost",
        "acquisition",
        "none: no cost, no stopping rule",
        metavar="EPS",
        range="cost",
    ),
    "cost_kind": FieldInfo("the kind of query cost", "acquisition", "constant", choices="costs"),
    "cost_scale": FieldInfo(
        "the interpretability cost's scale of the feature gaps",
        "acquisition",
        "measured on the query set",
        metavar="S",
        range="cost_scale",
    ),
    "demo_likelihood": FieldInfo(
        "demonstrations compared with trajectories of the query set, the demonstration among "
        "them (inclusive) or not (normalized), or the paper's unnormalized term",
        "demonstrations",
        "inclusive",
        choices="demo_likelihoods",
    ),
    "beta_demo": FieldInfo(
        "rationality of demonstrations",
        "demonstrations",
        "the likelihood's: learned inclusive, 5 normalized, 1 paper",
        metavar="BD",
        range="beta_demo",
    ),
    "demo_normalizer_size": FieldInfo(
        "trajectories of the query set a demonstration is compared with",
        "demonstrations",
        "1000",
        metavar="N",
        range="normalizer",
    ),
    "learn": FieldInfo(
        "human-model parameters sampled jointly with the weights, comma-separated",
        "learned",
        "none",
        metavar="NAMES",
        choices="learnable",
        many=True,
        aliases=(Alias("--learn-delta", "delta"),),
    ),
    "delta_max": FieldInfo(
        "the upper end of delta's uniform prior (with --learn delta)",
        "learned",
        "5",
        metavar="X",
        range="prior_max",
    ),
    "beta_max": FieldInfo(
        "the upper end of beta's uniform prior (with --learn beta)",
        "learned",
        "10",
        metavar="X",
        range="prior_max",
    ),
    "beta_demo_max": FieldInfo(
        "the upper end of the demonstrations' beta's uniform prior (with --learn beta_demo, "
        "or a learned beta_demo)",
        "learned",
        "10",
        metavar="X",
        range="prior_max",
    ),
    "n_samples": FieldInfo(
        "belief samples kept", "sampler", "100", flag="--samples", metavar="M", range="samples"
    ),
    "n_chains": FieldInfo(
        "sampler chains (--samples must be a multiple of them)",
        "sampler",
        "the reward's: linear, the largest divisor of the samples up to 100; gp, one chain "
        "per sample",
        flag="--chains",
        metavar="C",
        range="chains",
    ),
    "burn_in": FieldInfo(
        "sampler steps of every chain before the first kept sample",
        "sampler",
        "the reward's, 300 for a linear reward",
        metavar="N",
        range="burn_in",
    ),
    "thin": FieldInfo(
        "sampler steps between kept samples of a chain; raise it when the effective sample "
        "size is low",
        "sampler",
        "the reward's, 10 for a linear reward",
        metavar="N",
        range="thin",
    ),
    "proposal_scale": FieldInfo(
        "the Metropolis-Hastings proposal's scale (unused by a GP reward)",
        "sampler",
        "0.1",
        metavar="S",
        range="proposal",
    ),
    "adapt": FieldInfo(
        "adapt the Metropolis-Hastings proposal during burn-in (unused by a GP reward)",
        "sampler",
        "on",
        switch=True,
    ),
    "exclude_asked": FieldInfo("never ask the same query twice", "acquisition", "on", switch=True),
    "batch_size": FieldInfo(
        "queries asked per belief update", "batch", "1", metavar="B", range="batch_size"
    ),
    "batch_method": FieldInfo(
        "how a batch is picked among the best candidates",
        "batch",
        "greedy",
        choices="batch_methods",
    ),
}
"""How the front ends present each field of :class:`~dempref.learner_spec.LearnerSpec`,
in the spec's order."""


def flag_of(name: str) -> str:
    """The flag of field ``name`` (``n_samples``: ``--samples``, ``gp_kernel``:
    ``--gp-kernel``)."""
    return FIELD_INFO[name].flag or "--" + name.replace("_", "-")
