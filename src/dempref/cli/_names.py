"""What the options of the subcommands offer, written out so that ``--help`` needs no library.

The parsers show the names of the library's registries (acquisitions, choice
models, costs, ...) and a few of its defaults. The modules that hold them import
NumPy and the rest of the engine, which took ``dempref --help`` several seconds
on a busy machine; so the parsers read them from here, the commands import the
library only when they run, and ``tests/test_cli_startup.py`` holds every value
below to the library's own (a new built-in acquisition, say, fails that test until
it is listed here too). The registries are live: :class:`Registered` checks a name
against the library's registry when it is parsed, so a plugin's names (entry points,
or registered at run time) are accepted without being listed here.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Iterator

from dempref.rewards import REWARDS  # noqa: F401 - the live registry of reward models

# Light modules (no NumPy): their one definition is imported, not written out.
from dempref.util.parallel import BACKENDS  # noqa: F401 - offered to the parsers

STRATEGY_NAMES = (
    "information",
    "volume",
    "maxmin",
    "disagreement",
    "regret",
    "max-regret",
    "thompson",
    "random",
)
"""``dempref.core.strategies.STRATEGY_NAMES``: the ways a query is chosen."""

CHOICE_MODELS = ("graded", "rank", "strict", "strict-hinge", "weak")
"""``dempref.core.choice.CHOICE_MODELS``, sorted: the human choice models."""

DEMO_LIKELIHOODS = ("inclusive", "normalized", "paper")
"""``dempref.core.belief.DEMO_LIKELIHOODS`` (the first is the default)."""

LEARNED = "learned"
"""``dempref.core.belief.LEARNED``: a β_D learned jointly with the weights."""

DEFAULT_BETA_DEMO: dict[str, float | str] = {"inclusive": LEARNED, "normalized": 5.0, "paper": 1.0}
"""``dempref.core.belief.DEFAULT_BETA_DEMO``: β_D by demonstration likelihood."""


def describe_beta_demo() -> str:
    """The defaults of :data:`DEFAULT_BETA_DEMO` in words, for help texts."""
    return ", ".join(
        f"{'learned' if v == LEARNED else f'{v:g}'} {k}" for k, v in DEFAULT_BETA_DEMO.items()
    )


LEARNABLE = ("delta", "beta", "beta_demo")
"""``dempref.core.belief.LEARNABLE``: parameters that can be sampled with the weights."""

COSTS = ("constant", "interpretability")
"""``dempref.core.stopping.COSTS``, sorted."""

BATCH_METHODS = ("boundary-medoids", "dpp", "greedy", "medoids", "successive-elimination")
"""``dempref.queries.batch.BATCH_METHODS``, sorted."""

DEFAULT_MAX_TUPLES = 20_000
"""``dempref.queries.tuples.DEFAULT_MAX_TUPLES``."""

DEFAULT_BETA = 1.0
"""``dempref.users.DEFAULT_BETA`` (also the experiments' default β)."""

FEATURE_MAPS = ("default", "paper")
"""``dempref.domains.base.FEATURE_MAPS``: ours, or the authors' code's."""

DEMO_SOURCES = ("optimize", "best-in-set", "authors")
"""``dempref.runs.DEMO_SOURCES``."""

PROTOCOLS = ("authors", "paper", "ours")
"""``dempref.experiments.spec.PROTOCOLS``."""

KERNELS = ("rbf", "matern32", "matern52")
"""``dempref.rewards.gp.kernels.KERNELS``."""

DEFAULT_CHUNK_SIZE = 10_000
"""``dempref.queries.generation.DEFAULT_CHUNK_SIZE``."""

DOMAINS = ("driver", "fetch", "fetch_test", "lds", "lunar_lander", "tosser")
"""``dempref.domains.names()``: the registered domains."""


class Registered:
    """An argparse ``choices`` of a live library registry (plugins included).

    ``--help`` lists the built-in names written out here and the names of the plugins'
    entry points, without importing the library. A value is checked when it is parsed,
    against the registry itself (importing it then: the command is about to run), so a
    name registered at run time, or by a plugin, is accepted as the library accepts it;
    once the registry is imported, the names listed (in a parse error, say) are its own.

    Args:
        builtin: the built-in names (a mirror the startup test holds to the registry).
        names: ``"module:attribute"`` of the library: the registry, or a function of
            nothing returning its names now.
        group: the entry-point group of the registry's plugins.
        sort: list the names sorted (else in registration order).
    """

    def __init__(self, builtin: tuple[str, ...], names: str, group: str, *, sort: bool) -> None:
        self.builtin = builtin
        self.module, _, self.attribute = names.partition(":")
        self.group = group
        self.sort = sort

    def _names(self, *, load: bool) -> tuple[str, ...]:
        if load or self.module in sys.modules:
            found = getattr(importlib.import_module(self.module), self.attribute)
            return tuple(found() if callable(found) else found)
        from importlib import metadata

        plugins = [p.name for p in metadata.entry_points(group=self.group)]
        return (*self.builtin, *(n for n in plugins if n not in self.builtin))

    def __contains__(self, value: object) -> bool:
        return value in self._names(load=True)

    def __iter__(self) -> Iterator[str]:
        names = self._names(load=False)
        return iter(sorted(names) if self.sort else names)


def acquisition_choices(*, sort: bool = True) -> Registered:
    """``--acquisition``: :data:`STRATEGY_NAMES` and acquisitions registered since."""
    return Registered(
        STRATEGY_NAMES, "dempref.core.strategies:strategy_names", "dempref.acquisitions", sort=sort
    )


def choice_model_choices() -> Registered:
    """``--choice``: :data:`CHOICE_MODELS` and choice models registered since."""
    return Registered(
        CHOICE_MODELS, "dempref.core.choice:CHOICE_MODELS", "dempref.choice_models", sort=True
    )


def batch_method_choices() -> Registered:
    """``--batch-method``: :data:`BATCH_METHODS` and batch methods registered since."""
    return Registered(
        BATCH_METHODS, "dempref.queries.batch:BATCH_METHODS", "dempref.batch_methods", sort=True
    )


def _choices() -> dict[str, Registered | tuple[str, ...] | object]:
    return {
        "rewards": REWARDS,
        "kernels": KERNELS,
        "choice_models": choice_model_choices(),
        "acquisitions": acquisition_choices(),
        "costs": COSTS,
        "demo_likelihoods": DEMO_LIKELIHOODS,
        "learnable": LEARNABLE,
        "batch_methods": batch_method_choices(),
    }


CHOICES = _choices()
"""The registries a field of :data:`dempref.learner_fields.FIELD_INFO` names (its
``choices``), as the parsers offer them: live where the library's registry is."""
