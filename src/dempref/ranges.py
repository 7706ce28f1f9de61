"""The declared range of every number a flag of ``dempref`` takes, in one place.

Each flag that takes a number names its entry of :data:`RANGES` and gets its
argparse type from :func:`ranged` (one number) or :func:`ranged_list`
(comma-separated numbers), so a value outside the range (or NaN, infinity, a
word) ends the command before it runs, with one line naming the flag and the
range:

    dempref simulate: error: argument --beta: must be a number in [0, 1e+06]
    (rationality; above it answers are certain and the arithmetic overflows); got 1e+308

Where the library bounds a value, the range is the library's own constant
(:data:`dempref.util._checks.MAX_RATIONALITY`, :data:`dempref.simulation.MAX_QUERIES`,
written out here and held equal by a test), so the command line and the library refuse
the same values. A new flag adds
its row here; ``tests/test_cli_hostile.py`` checks every numeric flag of every
subcommand uses a row, and the table of ranges in ``docs/reliability.md`` lists them all.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass

MAX_RATIONALITY = 1e6
"""``dempref.util._checks.MAX_RATIONALITY``, written out so that the parsers (and ``--help``)
import no NumPy; ``tests/test_cli_startup.py`` holds it to the library's."""

MAX_QUERIES = 10_000
"""``dempref.simulation.MAX_QUERIES``, written out for the same reason."""

MAX_SEED = 2**63 - 1
"""Largest seed: what SQLite and NumPy's ``SeedSequence`` both store exactly."""


@dataclass(frozen=True)
class Range:
    """What one kind of number may be.

    Attributes:
        low, high: the bounds (``high`` included; ``low`` too unless ``above``).
        what: what the number is, for the message.
        integer: whether it must be a whole number.
        above: whether ``low`` itself is excluded (``> low``).
    """

    low: float
    high: float
    what: str
    integer: bool = False
    above: bool = False

    def describe(self) -> str:
        """The range in words: ``an integer in [1, 10000]``, ``a number in (0, 240]``."""
        kind = "an integer" if self.integer else "a number"
        left = "(" if self.above else "["
        return f"{kind} in {left}{_shown(self.low)}, {_shown(self.high)}]"

    def parse(self, text: str) -> int | float:
        """``text`` as a number in the range.

        Raises:
            argparse.ArgumentTypeError: it is not a number, not whole (for an integer),
                not finite or outside the range.
        """
        expected = f"must be {self.describe()} ({self.what})"
        try:
            value: int | float = int(text) if self.integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{expected}; got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{expected}; got {text!r}")
        too_low = value <= self.low if self.above else value < self.low
        if too_low or value > self.high:
            raise argparse.ArgumentTypeError(f"{expected}; got {_shown(value)}")
        return value


def _shown(value: float) -> str:
    if isinstance(value, int) or float(value).is_integer() and abs(value) < 1e6:
        return f"{int(value)}"
    return f"{value:g}"


_RATIONALITY = "above it answers are certain and the arithmetic overflows"

RANGES: dict[str, Range] = {
    "beta": Range(0, MAX_RATIONALITY, f"the rationality beta; {_RATIONALITY}"),
    "beta_demo": Range(0, MAX_RATIONALITY, f"the demonstrations' rationality; {_RATIONALITY}"),
    "delta": Range(0, MAX_RATIONALITY, "the minimum perceivable difference of weak queries"),
    "cost": Range(0, 100, "the cost of a query in bits; a query is worth at most log2(K!) bits"),
    "cost_scale": Range(0, 1e6, "the interpretability cost's scale of feature gaps", above=True),
    "weight": Range(-1e6, 1e6, "a true weight; only their direction matters"),
    "seed": Range(0, MAX_SEED, "a seed", integer=True),
    "queries": Range(0, MAX_QUERIES, "queries asked, each a belief update", integer=True),
    "demos": Range(0, 1000, "demonstrations", integer=True),
    "samples": Range(1, 100_000, "belief samples", integer=True),
    "chains": Range(1, 100_000, "sampler chains", integer=True),
    "proposal": Range(0, 1e6, "the Metropolis-Hastings proposal's scale", above=True),
    "prior_max": Range(0, MAX_RATIONALITY, "the upper end of a uniform prior", above=True),
    "normalizer": Range(
        1, 10_000_000, "trajectories a demonstration is compared with", integer=True
    ),
    "burn_in": Range(0, 1_000_000, "sampler steps before the first kept sample", integer=True),
    "thin": Range(1, 100_000, "sampler steps between kept samples", integer=True),
    "query_set_size": Range(1, 10_000_000, "queries of a generated set", integer=True),
    "bench_queries": Range(1, 50_000_000, "candidate queries of the benchmark", integer=True),
    "options": Range(2, 20, "options per query", integer=True),
    "tuples": Range(1, 10_000_000, "K-tuples drawn", integer=True),
    "batch_size": Range(1, 1000, "queries per belief update", integer=True),
    "jobs": Range(1, 1024, "worker processes", integer=True),
    "chunk_size": Range(1, 10_000_000, "queries per chunk", integer=True),
    "runs": Range(1, 100_000, "simulated users per variant", integer=True),
    "fps": Range(0, 240, "frames per second", above=True),
    "param": Range(-1e6, 1e6, "a trajectory parameter"),
    "gp_features": Range(2, 100_000, "random Fourier features (even)", integer=True),
    "gp_scale": Range(0, 1e6, "a GP scale, in standardized feature units", above=True),
    "gp_linear": Range(0, 1e6, "the prior scale of the GP's linear part"),
    "port": Range(1, 65535, "a TCP port", integer=True),
    "threads": Range(1, 1024, "threads", integer=True),
    "workers": Range(1, 64, "server processes", integer=True),
    "app_queries": Range(1, 10_000_000, "candidate queries per domain", integer=True),
    "max_queries": Range(1, 500, "questions of a session at most, as the app", integer=True),
    "think": Range(0, 600, "seconds a simulated person watches a question"),
    "people": Range(1, 10_000, "simulated people at once", integer=True),
    "answers": Range(1, 500, "answers per simulated person", integer=True),
    "target": Range(0, 600, "seconds, the p95 of the next question", above=True),
}
"""Every kind of number a flag takes, by name."""


def ranged(name: str) -> Callable[[str], int | float]:
    """The argparse ``type`` of a flag taking one number of :data:`RANGES` ``[name]``."""
    entry = RANGES[name]

    def parse(text: str) -> int | float:
        return entry.parse(text)

    parse.__name__ = name  # argparse names the type in some messages
    parse.range_name = name  # type: ignore[attr-defined] - read by the tests
    return parse


def ranged_list(name: str) -> Callable[[str], tuple[float, ...]]:
    """The argparse ``type`` of comma-separated numbers, each in ``RANGES[name]``."""
    entry = RANGES[name]

    def parse(text: str) -> tuple[float, ...]:
        parts = [part.strip() for part in text.split(",")]
        if not text.strip() or any(not part for part in parts):
            raise argparse.ArgumentTypeError(
                f"expected comma-separated numbers such as 0.5,-0.2,0.1, each "
                f"{entry.describe()}; got {text!r}"
            )
        values = []
        for part in parts:
            try:
                values.append(float(entry.parse(part)))
            except argparse.ArgumentTypeError as exc:
                raise argparse.ArgumentTypeError(f"each value {exc}") from None
        return tuple(values)

    parse.__name__ = name
    parse.range_name = name  # type: ignore[attr-defined]
    return parse
